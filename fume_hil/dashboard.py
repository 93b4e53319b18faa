"""The dashboard every program that opens Rerun sends: one tab per topic, one plot per quantity.

The paths are the ones the programs log: ``truth/<name>`` (the emulator), ``estimate/<name>`` with its
95 % band as ``estimate/<name>/ci95/low`` and ``.../high`` (the agent), ``health/<name>``,
``advice/<kind>``, and from ``fume dashboard`` the decoded bus as ``bus/<group>/<signal>``, the bus's own
figures under ``bus/stats/`` and the engine's operating points as ``engine/operating_point``. A plot whose
entities a recording lacks stays empty, so the emulator's, the agent's and a recording's dashboards are
one layout and their ``.rrd`` files open side by side.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun as rr
import rerun.blueprint as rrb

from fume_hil.viz import TIMELINE

OPERATING_POINT = "engine/operating_point"
BUS_STATS = "bus/stats"
ECONOMY = "economy"
# The agent's advice kinds (fume_agent/economy/advisors.py): drawn as points, one per piece of advice.
ADVICE_KINDS = ("cruise_speed", "gear", "idle", "harsh_acceleration", "harsh_braking")


def _plot(name: str, *series: str | tuple[str, str], without: Sequence[str] = ()) -> rrb.TimeSeriesView:
    """A time series plot of entity paths (``/**`` globs allowed), each optionally with its legend label,
    less the paths ``without`` names."""
    paths = [entry if isinstance(entry, str) else entry[0] for entry in series]
    labels = {
        f"/{entry[0]}": rr.SeriesLines(names=entry[1]) for entry in series if not isinstance(entry, str)
    }
    contents = [f"+ /{path}" for path in paths] + [f"- /{path}" for path in without]
    return rrb.TimeSeriesView(name=name, origin="/", contents=contents, overrides=labels or None)


def _estimated(name: str, title: str) -> rrb.TimeSeriesView:
    """An estimate with its 95 % band (and any variant below it, such as ``mass_kg/rls``) against truth."""
    return _plot(
        title,
        (f"truth/{name}", "true"),
        (f"estimate/{name}", "estimated"),
        (f"estimate/{name}/ci95/low", "95 % low"),
        (f"estimate/{name}/ci95/high", "95 % high"),
        f"estimate/{name}/**",
    )


def _whole_history() -> rrb.VisibleTimeRange:
    return rrb.VisibleTimeRange(
        TIMELINE, start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.cursor_relative()
    )


def blueprint(bus_groups: Sequence[str] = ()) -> rrb.Blueprint:
    """The layout; ``bus_groups`` adds a plot per decoded group (``fume dashboard`` passes the DBC's)."""
    driving = rrb.Grid(
        _plot("speed (m/s)", ("truth/speed_mps", "true"), ("estimate/speed_mps", "estimated (TVR)")),
        _plot(
            "acceleration (m/s²): measured, TVR, true",
            ("bus/VDC2/LongitudinalAcceleration", "measured (VDC2)"),
            ("estimate/accel_mps2", "TVR"),
            ("truth/accel_mps2", "true"),
        ),
        _estimated("grade", "grade: estimated vs true"),
        _plot(
            "gear",
            ("truth/gear", "true"),
            ("bus/ETC2/TransCurrentGear", "current (ETC2)"),
            ("bus/ETC2/TransSelectedGear", "selected (ETC2)"),
        ),
        name="driving",
    )
    road_load = rrb.Grid(
        _estimated("mass_kg", "mass (kg) with 95 % band"),
        _estimated("c1_n", "C1 (N)"),
        _estimated("c2_n_per_mps", "C2 (N/(m/s))"),
        _estimated("c3_n_per_mps2", "C3 (N/(m/s)²)"),
        _plot("tractive force (N)", "truth/wheel_force_n"),
        _plot(
            "accelerometer: g, offset",
            "estimate/g_mps2/**",
            "estimate/accelerometer_offset_mps2/**",
            "estimate/accelerometer_misoriented",
        ),
        name="mass & resistance",
    )
    fuel = rrb.Grid(
        _plot("fuel rate (L/h)", ("truth/fuel_rate_lph", "true"), ("bus/LFE1/EngineFuelRate", "LFE1")),
        _plot("fuel economy (L/100 km)", f"{ECONOMY}/**"),
        _plot("fuel used (L)", "truth/fuel_used_l"),
        rrb.Spatial2DView(
            name="operating points (rpm, N·m), coloured by BSFC",
            origin=f"/{OPERATING_POINT}",
            time_ranges=_whole_history(),
        ),
        rrb.TimeSeriesView(
            name="advice (estimated saving, %)",
            origin="/advice",
            overrides={f"/advice/{kind}": rr.SeriesPoints() for kind in ADVICE_KINDS},
        ),
        name="fuel & advice",
    )
    # The agent's health samples (fume_agent/health/): per residual its block z-scores, its CUSUM's
    # evidence against the threshold, and the alarm itself; the ECUs' trouble codes and lamps.
    health = rrb.Grid(
        _plot("CUSUM evidence against its alarm threshold", "health/cusum/**"),
        _plot("residual blocks (z-score; healthy about 0 ± 1)", "health/residual/**"),
        _plot(
            "alarms (1: raised)",
            "health/**",
            without=[f"health/{kind}/**" for kind in ("cusum", "residual", "calibration", "dtc", "lamp")],
        ),
        _plot("trouble codes and lamps (DM1)", "health/dtc/**", "health/lamp/**"),
        _plot("faults (true)", "truth/fault/**"),
        _plot("coolant (°C)", "bus/ET1/EngineCoolantTemperature"),
        _plot("oil pressure (kPa)", "bus/EFL_P1/EngineOilPressure1"),
        name="health",
    )
    bus = rrb.Grid(
        _plot(
            "bus load (%)",
            ("truth/bus_load_pct", "as the emulator counts it"),
            (f"{BUS_STATS}/load_pct", "from the recorded frames"),
        ),
        _plot("schedule lateness p99 (ms)", "truth/schedule_lateness_p99_ms"),
        _plot("frames/s", f"{BUS_STATS}/frames_per_s/**"),
        name="bus",
    )
    tabs = [driving, road_load, fuel, health, bus]
    if bus_groups:
        tabs.append(rrb.Grid(*(_plot(group, f"bus/{group}/**") for group in bus_groups), name="signals"))
    return rrb.Blueprint(rrb.Tabs(*tabs), collapse_panels=True)
