"""Fault scenarios: the TOML loader's one-line errors, the CLI, and each event's effect on a real FMU run."""

from __future__ import annotations

import itertools
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bus_profiles import load_bus_profile
from emulator.cycles import load_cycle, parse_cycle
from emulator.scenarios import builtin_scenarios, cycle_stops, load_scenario
from fume_hil.errors import InputError
from fume_hil.streams import read_jsonl

GOOD = """
[scenario]
name = "t"

[[events]]
kind = "payload_change"
at_s = 10
payload_kg = 500
"""


def _trace(*points: tuple[float, float]) -> str:
    """A drive cycle CSV through (time, km/h) points, linear between them, sampled at 1 Hz."""
    times, speeds = zip(*points, strict=True)
    t = np.arange(0.0, times[-1] + 0.5, 1.0)
    v = np.interp(t, times, speeds) / 3.6
    return "time_s,speed_mps,grade\n" + "".join(f"{a:g},{b:.4f},0\n" for a, b in zip(t, v, strict=True))


# Pull away, cruise, stop for 15 s, then the same again: the two halves are the same manoeuvre.
TWICE = _trace((0, 0), (3, 0), (18, 36), (28, 36), (38, 0), (53, 0), (68, 36), (78, 36), (88, 0), (95, 0))


def _load_text(tmp_path: Path, text: str):
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return load_scenario(str(path))


def test_shipped_scenarios_load_by_name() -> None:
    names = builtin_scenarios()
    assert "payload_drop" in names
    for name in names:
        scenario = load_scenario(name)
        assert scenario.events and scenario.source == f"emulator/scenarios/{name}.toml"


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("at_s = 10", "at_s = -1"), "scenario.toml: events[0].at_s: must be a number >= 0, got -1"),
        (("at_s = 10", 'at_s = "soon"'), "events[0].at_s: must be a number >= 0, got 'soon'"),
        (("at_s = 10", "at_s = 10\nat_m = 5"), "events[0]: needs exactly one trigger"),
        (("at_s = 10", ""), "events[0]: needs exactly one trigger"),
        (('kind = "payload_change"', 'kind = "gremlins"'), "events[0].kind: unknown kind 'gremlins'"),
        (("payload_kg = 500", "payload_kg = -5"), "events[0].payload_kg: must be a number >= 0"),
        (("payload_kg = 500", ""), "events[0].payload_kg: missing"),
        (("payload_kg = 500", "payload_kg = 500\nramp_s = 5"), "events[0].ramp_s: a payload_change event"),
        (("payload_kg = 500", "payload_kg = 500\ncolour = 1"), "events[0]: unknown field(s) colour"),
        (('kind = "payload_change"', 'kind = "payload_change"\nname = "Bad Name"'), "events[0].name:"),
        (("[[events]]", "[[events]"), "scenario.toml: not valid TOML"),
    ],
)
def test_loader_errors_name_file_and_field(tmp_path: Path, change: tuple[str, str], message: str) -> None:
    with pytest.raises(InputError) as err:
        _load_text(tmp_path, GOOD.replace(*change))
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_duplicate_names_and_no_events_are_refused(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"events\[1\].name: 'payload_change' is already used"):
        _load_text(tmp_path, GOOD + GOOD.split("\n", 3)[3])
    with pytest.raises(InputError, match="events: needs at least one"):
        _load_text(tmp_path, "[scenario]\nname = 'x'\n")


def test_payload_beyond_the_vehicle_is_refused(tmp_path: Path) -> None:
    scenario = _load_text(tmp_path, GOOD.replace("500", "5000"))
    with pytest.raises(InputError, match=r"events\[0\].payload_kg: 5000 kg exceeds .* 2268"):
        scenario.check(2268.0, load_bus_profile("lmtv"))


def test_cli_reports_a_bad_scenario_in_one_line_and_exits_2(tmp_path: Path) -> None:
    path = tmp_path / "scenario.toml"
    path.write_text(GOOD.replace("at_s = 10", "at_s = -3"))
    run = ["run", "--scenario", str(path), "--afap", "--record", str(tmp_path / "x.blf"), "--no-zenoh"]
    result = subprocess.run(
        [sys.executable, "-m", "emulator.cli", *run],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f"fume-emulator: error: {path}: events[0].at_s: must be a number >= 0, got -3"
    ]


def test_payload_change_waits_for_a_stop_and_changes_mass_and_dynamics(run_scenario) -> None:
    scenario = GOOD.replace("payload_kg = 500", "payload_kg = 0")  # unload at the first stop after 10 s
    truth, _, _ = run_scenario(TWICE, scenario, payload_kg=2268.0)
    mass = [(s.t_sim, s.value) for s in truth["mass_kg"]]
    changes = [(t, v) for (_, before), (t, v) in itertools.pairwise(mass) if v != before]
    speed = {round(s.t_sim, 1): s.value for s in truth["speed_mps"]}
    assert mass[0][1] == 7978.0 + 2268.0
    assert len(changes) == 1 and changes[0][1] == 7978.0
    t_change = changes[0][0]
    # The truck stops at 38 s; the load comes off once it has stood for 3 s, while it still stands.
    assert 38.0 < t_change < 45.0
    assert all(speed[round(t, 1)] < 0.05 for t in np.arange(t_change - 3.0, t_change + 0.05, 0.1))
    fault = truth["fault/payload_change"]
    assert fault[0].t_sim == pytest.approx(t_change) and fault[0].value == 0.0
    assert fault[0].extra == {"kind": "payload_change", "onset_s": pytest.approx(t_change, abs=0.1)}

    # The plant takes the new mass: rolling resistance with it, and less force for the same pull-away.
    def mean(name: str, t0: float, t1: float) -> float:
        return float(np.mean([s.value for s in truth[name] if t0 <= s.t_sim < t1]))

    assert mean("c1_n", 20, 28) / mean("c1_n", 70, 78) == pytest.approx(10246.0 / 7978.0, rel=1e-3)
    laden, empty = mean("wheel_force_n", 5, 18), mean("wheel_force_n", 55, 68)
    assert empty / laden == pytest.approx(7978.0 / 10246.0, abs=0.05)
    assert mean("fuel_rate_lph", 55, 68) < 0.95 * mean("fuel_rate_lph", 5, 18)


def test_a_payload_change_needs_its_whole_stop_within_the_run(run_scenario) -> None:
    # The truck stands from 88 s to the end at 95 s: armed at 90 s, the 3 s stop ends at 93 s ...
    truth, _, summary = run_scenario(TWICE, GOOD.replace("at_s = 10", "at_s = 90"))
    assert truth["mass_kg"][-1].value == 7978.0 + 500.0
    assert summary.pending_events == ()
    # ... armed at 93 s it would end at 96 s, after the run.
    truth, _, summary = run_scenario(TWICE, GOOD.replace("at_s = 10", "at_s = 93"))
    assert {s.value for s in truth["mass_kg"]} == {7978.0}
    assert "fault/payload_change" not in truth
    assert summary.pending_events == ("payload_change (payload_change)",)


# A 10 s stop at 38 s, a 30 s one at 83 s that 52 s of route follow, and a short one at the end.
STOPS = _trace(
    (0, 0), (3, 0), (18, 36), (28, 36), (38, 0), (48, 0), (63, 36), (73, 36), (83, 0), (113, 0), (128, 36),
    (150, 36), (160, 0), (165, 0)
)  # fmt: skip
PLACED = GOOD.replace("at_s = 10", "at_s = 10\nmin_stop_s = 25\ndrive_after_s = 40")


def test_a_payload_change_is_placed_at_a_long_stop_that_driving_follows(tmp_path: Path) -> None:
    cycle = parse_cycle(STOPS, "stops.csv", "stops")
    assert cycle_stops(cycle) == [(0.0, 3.0), (38.0, 48.0), (83.0, 113.0), (160.0, 165.0)]
    (event,) = _load_text(tmp_path, PLACED).placed_on(cycle, cycle.duration_s).events
    assert event.at_s == 83.0 and event.at_m is None
    # From a trigger inside the stop, what is left of it must be long enough.
    assert (
        _load_text(tmp_path, PLACED.replace("at_s = 10", "at_s = 85")).placed_on(cycle, 165).events[0].at_s
        == 85
    )
    # A distance trigger, and an event without the two fields, keep their trigger.
    by_distance = _load_text(tmp_path, PLACED.replace("at_s = 10", "at_m = 100"))
    assert by_distance.placed_on(cycle, 165).events[0].at_s == 83.0
    plain = _load_text(tmp_path, GOOD)
    assert plain.placed_on(cycle, 165) == plain


@pytest.mark.parametrize(
    ("change", "end_s"),
    [(("drive_after_s = 40", "drive_after_s = 60"), 165.0), (("at_s = 10", "at_s = 95"), 165.0), ((), 150.0)],
)
def test_a_route_without_such_a_stop_is_refused_in_one_line(tmp_path: Path, change, end_s: float) -> None:
    scenario = _load_text(tmp_path, PLACED.replace(*change) if change else PLACED)
    with pytest.raises(InputError) as err:
        scenario.placed_on(parse_cycle(STOPS, "stops.csv", "stops"), end_s)
    message = str(err.value)
    assert message.startswith(f"{tmp_path / 'scenario.toml'}: events[0]: route 'stops' ")
    assert (
        "no stop of at least 25 s" in message and "its stops: 0-3 s, 38-48 s, 83-113 s, 160-165 s" in message
    )
    assert "\n" not in message


def test_the_shipped_payload_drop_unloads_where_driving_follows() -> None:
    scenario = load_scenario("payload_drop")
    for route, start in (("hhddt_transient", 138.0), ("vecto_regional", 253.0), ("tactical:3", 553.0)):
        cycle = load_cycle(route)
        (event,) = scenario.placed_on(cycle, cycle.duration_s).events
        assert event.at_s == start, route
    for route in ("epa_55mph", "hhddt_cruise"):  # no stop at all; the only one ends the route
        cycle = load_cycle(route)
        with pytest.raises(InputError, match=f"route '{route}'"):
            scenario.placed_on(cycle, cycle.duration_s)


def test_cli_unloads_at_the_placed_stop_and_refuses_a_route_without_one(tmp_path: Path) -> None:
    cycle, scenario = tmp_path / "stops.csv", tmp_path / "placed.toml"
    cycle.write_text(STOPS)
    scenario.write_text(PLACED.replace("payload_kg = 500", "payload_kg = 0"))
    truth = tmp_path / "truth.jsonl"
    common = [sys.executable, "-m", "emulator.cli", "run", "--realism", "ideal", "--payload-kg", "2268"]
    common += ["--afap", "--record", str(tmp_path / "x.blf"), "--no-zenoh", "--quiet"]
    subprocess.run(
        [*common, "--cycle", str(cycle), "--scenario", str(scenario), "--truth", str(truth)], check=True
    )
    fault = [s for s in read_jsonl(truth) if s.name == "fault/payload_change"]
    assert 83.0 < fault[0].extra["onset_s"] < 90.0  # not at the 10 s stop from 38 s
    result = subprocess.run(
        [*common, "--cycle", "epa_55mph", "--scenario", "payload_drop"], capture_output=True, text=True
    )
    assert result.returncode == 2
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith(
        "fume-emulator: error: emulator/scenarios/payload_drop.toml: events[0]: route 'epa_55mph'"
    )
