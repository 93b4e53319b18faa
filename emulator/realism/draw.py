"""Unit-to-unit variation: what one truck of a vehicle profile is, drawn once per run from (level, profile,
seed), with the table of magnitudes each level draws from.

``ideal`` draws nothing and changes nothing: the vehicle profile's truck, exactly as before realism existed.
``typical`` is a truck off the line with ordinary wear and weather; ``harsh`` a worn one on a bad day. The
figures are engineering estimates [U] unless a source is named; each row says where it comes from.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from bus_profiles import BusProfile, SensorProfile
from emulator.vehicles import VehicleProfile
from fume_hil.errors import InputError

IDEAL, TYPICAL, HARSH = "ideal", "typical", "harsh"
LEVELS = (IDEAL, TYPICAL, HARSH)
ACCELEROMETER = "LongitudinalAcceleration"
UNIT_STREAM = 0x5245_414C  # "REAL": the draws' own generator, so the bus noise stream stays as it was


def check_level(level: str, where: str = "--realism") -> str:
    if level not in LEVELS:
        raise InputError(where, f"{level!r} is not one of {', '.join(LEVELS)}")
    return level


@dataclass(frozen=True)
class Normal:
    mean: float
    sigma: float
    low: float = -math.inf
    high: float = math.inf

    def draw(self, rng: np.random.Generator) -> float:
        return min(max(self.mean + self.sigma * float(rng.standard_normal()), self.low), self.high)

    def nominal(self) -> float:
        return self.mean

    def __str__(self) -> str:
        clip = f", clipped to [{self.low:g}, {self.high:g}]" if math.isfinite(self.low + self.high) else ""
        return f"N({self.mean:g}, σ {self.sigma:g}){clip}"


@dataclass(frozen=True)
class Uniform:
    low: float
    high: float

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.low, self.high))

    def nominal(self) -> float:
        return (self.low + self.high) / 2

    def __str__(self) -> str:
        return f"U({self.low:g}, {self.high:g})"


@dataclass(frozen=True)
class Chance:
    """``value`` with probability ``p``, else 0 (an accessory in use on this run or not)."""

    p: float
    value: float

    def draw(self, rng: np.random.Generator) -> float:
        return self.value if float(rng.random()) < self.p else 0.0

    def nominal(self) -> float:
        # the expected value, so that a nominal unit's mean load is that of its level's runs
        return self.p * self.value

    def __str__(self) -> str:
        return f"{self.value:g} with p {self.p:g}"


@dataclass(frozen=True)
class Fixed:
    value: float

    def draw(self, rng: np.random.Generator) -> float:
        return self.value

    def nominal(self) -> float:
        return self.value

    def __str__(self) -> str:
        return f"{self.value:g}"


Spread = Normal | Uniform | Chance | Fixed


@dataclass(frozen=True)
class Effect:
    name: str
    unit: str
    typical: Spread
    harsh: Spread
    source: str
    # Weather and use of this run rather than a property of the truck: drawn from the run's seed, so one
    # unit (``--unit``) driven on several runs keeps its losses and meets other winds.
    per_run: bool = False


# Drawn in this order (a new row goes at the end, so that the earlier draws of a seed stay put).
TABLE: tuple[Effect, ...] = (
    Effect(
        "torque_gain_error",
        "1 (of reading)",
        Normal(0.0, 0.03, -0.09, 0.09),
        Normal(0.0, 0.06, -0.15, 0.15),
        "issue 19 (typical σ 3 % of reading): EEC1 percent torque is the ECU's fueling-map estimate, not a "
        "measurement; in-use checks against shaft torque meters find errors of a few % to ~10 % [U]",
    ),
    Effect(
        "torque_offset_pct",
        "% of reference torque",
        Normal(0.0, 1.0, -3.0, 3.0),
        Normal(0.0, 2.0, -6.0, 6.0),
        "issue 19 (typical σ 1 % of reference torque) [U]",
    ),
    Effect(
        "friction_map_error_idle",
        "1 (of friction)",
        Normal(0.0, 0.05, -0.15, 0.15),
        Normal(0.0, 0.10, -0.30, 0.30),
        "issue 19 (typical σ 5 % of friction): SPN 514 is the calibration's map of a new engine [U]",
    ),
    Effect(
        "friction_map_error_governed",
        "1 (of friction)",
        Normal(0.0, 0.05, -0.15, 0.15),
        Normal(0.0, 0.10, -0.30, 0.30),
        "as at idle, drawn apart so that the error changes with speed (linear in rpm in between) [U]",
    ),
    Effect(
        "tyre_radius_error",
        "1 (of the spec's radius)",
        Normal(-0.004, 0.007, -0.02, 0.02),
        Normal(-0.006, 0.012, -0.03, 0.03),
        "tread wear (~20 mm of a 22.5 in drive tyre's ~500 mm radius: new +2 %, worn −2 %) and pressure "
        "around the published revs/km; issue 19: wheel speed off by up to ±2 % [U]",
    ),
    Effect(
        "tyre_load_sensitivity",
        "1 (radius change empty to full)",
        Fixed(-0.005),
        Fixed(-0.008),
        "a radial tyre's rolling radius falls ~1/3 as much as its static loaded radius under load [U]",
    ),
    Effect(
        "driveline_spin_loss_share",
        "1 (of reference torque, at 1000 rpm)",
        Normal(0.012, 0.003, 0.004, 0.03),
        Normal(0.020, 0.005, 0.008, 0.04),
        "automatic transmission pump and clutch drag plus axle churning: 2-5 kW at 1000 rpm on a Class 8; "
        "VECTO's pessimistic fallback for the transmission alone (EU 2017/2400 Annex VI App. 8) is 0.01 of "
        "its maximum input torque at 1000 rpm with tooth clutches, 0.03 with friction clutches [U]",
    ),
    Effect(
        "driveline_mesh_loss_direct",
        "1 (of transmitted torque)",
        Normal(0.035, 0.005, 0.015, 0.06),
        Normal(0.050, 0.008, 0.025, 0.08),
        "hypoid axle 2-4 % plus transmission direct drive ~0.5 % (spur mesh ~1 % per mesh, Naunheimer "
        "et al., Automotive Transmissions, 2011) [U]",
    ),
    Effect(
        "driveline_mesh_loss_indirect",
        "1 (extra, of transmitted torque)",
        Normal(0.015, 0.004, 0.005, 0.03),
        Normal(0.025, 0.006, 0.01, 0.045),
        "two more gear meshes in an indirect gear (~1 % each); VECTO's pessimistic fallback loses 1 % of "
        "input torque in direct drive, 4 % in indirect gears (EU 2017/2400 Annex VI App. 8) [U]",
    ),
    Effect(
        "driveline_oil_cold_factor",
        "1",
        Normal(1.0, 0.2, 0.3, 2.0),
        Normal(2.0, 0.4, 1.0, 3.5),
        "gear-oil viscosity at 20 °C is ~5x that at 80 °C; churning loss rises roughly with its square "
        "root [U]",
    ),
    Effect(
        "driveline_oil_warmup_s",
        "s",
        Normal(1500.0, 300.0, 600.0, 3000.0),
        Normal(2400.0, 400.0, 1200.0, 4000.0),
        "axle and transmission sumps take most of an hour to settle [U]",
    ),
    Effect(
        "tyre_cold_crr_factor",
        "1",
        Normal(0.25, 0.05, 0.1, 0.4),
        Normal(0.40, 0.08, 0.2, 0.6),
        "issue 19 (warm-up over the first 20-40 minutes); a cold truck tyre rolls 20-40 % harder, so "
        "ISO 28580 runs a truck (C3) tyre in for up to 3 h before measuring [U]",
    ),
    Effect(
        "tyre_warmup_s",
        "s",
        Normal(600.0, 120.0, 360.0, 900.0),
        Normal(900.0, 150.0, 600.0, 1300.0),
        "time constant of 6-15 min: 95 % warm after 20-40 min (issue 19) [U]",
    ),
    Effect(
        "crr_speed_per_mps",
        "1/(m/s)",
        Normal(0.005, 0.0015, 0.001, 0.01),
        Normal(0.010, 0.002, 0.005, 0.016),
        "SAE J2452-style speed term; Wong (Theory of Ground Vehicles) gives 0.0041 + 0.000041 V(km/h) "
        "for radial truck tyres (0.036/(m/s)) and, from other data, 0.006 + 0.23e-6 V(km/h)^2 (+10-25 % "
        "over 0-80 km/h); modern low-RR tyres far less [U]",
    ),
    Effect(
        "gravel_crr_low",
        "1 (crr multiplier)",
        Fixed(1.3),
        Fixed(1.6),
        "packed gravel rolls 1.3-2x harder than pavement, loose gravel more (Gillespie, Fundamentals of "
        "Vehicle Dynamics, rolling-resistance table) [U]",
    ),
    Effect("gravel_crr_high", "1 (crr multiplier)", Fixed(1.8), Fixed(2.5), "as gravel_crr_low [U]"),
    Effect(
        "gravel_share",
        "1 (of a tactical course)",
        Fixed(0.6),
        Fixed(0.8),
        "tactical courses are gravel roads with paved or chip-sealed stretches [U]",
    ),
    Effect(
        "wind_mean_mps",
        "m/s (head wind positive)",
        Normal(0.0, 2.5, -7.0, 7.0),
        Normal(0.0, 5.0, -12.0, 12.0),
        "mean surface wind over the US ~3-5 m/s at 10 m, less at 2-3 m; a random direction's along-road "
        "component has RMS speed/√2 [U]",
        per_run=True,
    ),
    Effect(
        "gust_sigma_mps",
        "m/s",
        Fixed(1.0),
        Fixed(2.0),
        "turbulence intensity ~20-30 % near the ground [U]",
    ),
    Effect("gust_tau_s", "s", Fixed(10.0), Fixed(6.0), "gust length ~100-300 m at road speed [U]"),
    Effect(
        "fan_power_share",
        "1 (of rated engine power, engaged at governed speed)",
        Normal(0.06, 0.01, 0.03, 0.09),
        Normal(0.08, 0.01, 0.05, 0.11),
        "Class 8 on/off fan clutches take ~15-25 kW engaged (331 kW engine: 20 kW) (issue 19) [U]",
    ),
    Effect(
        "fan_on_above_thermostat_c",
        "°C above the thermostat's full-open point",
        Normal(3.0, 1.0, 0.5, 6.0),
        Normal(1.0, 0.8, -1.0, 3.0),
        "fan engaged a few degrees above the thermostat's full-open point, off 4 °C lower [U]",
    ),
    Effect(
        "compressor_power_share",
        "1 (of rated engine power, loaded at rated speed)",
        Normal(0.012, 0.002, 0.006, 0.02),
        Normal(0.016, 0.002, 0.01, 0.024),
        "a 16-19 cfm single-cylinder truck compressor takes ~3-5 kW loaded, ~1/5 of it unloaded [U]",
    ),
    Effect(
        "compressor_leak_bar_per_s",
        "bar/s",
        Normal(0.003, 0.001, 0.001, 0.006),
        Normal(0.006, 0.0015, 0.003, 0.01),
        "system leakage and air use: compressor duty 10-25 % in line haul, more with leaks [U]",
    ),
    Effect(
        "alternator_electrical_kw",
        "kW (electrical)",
        Normal(1.0, 0.3, 0.3, 2.0),
        Normal(2.5, 0.5, 1.2, 4.0),
        "lights, ECUs, blower, sleeper hotel loads; alternator efficiency ~55 % [U]",
    ),
    Effect(
        "ac_compressor_kw",
        "kW (mechanical, clutch engaged)",
        Chance(0.5, 3.0),
        Chance(1.0, 5.0),
        "truck A/C compressors take 3-6 kW engaged; in use on about half the runs of a year [U]",
        per_run=True,
    ),
    Effect(
        "accel_bias_mps2",
        "m/s2",
        Normal(0.0, 0.05, -0.15, 0.15),
        Normal(0.0, 0.15, -0.4, 0.4),
        "automotive MEMS accelerometers' zero-g offset over temperature, after the ECU's trim [U]",
    ),
    Effect(
        "accel_scale_error",
        "1",
        Normal(0.0, 0.01, -0.03, 0.03),
        Normal(0.0, 0.03, -0.08, 0.08),
        "sensitivity tolerance of automotive MEMS accelerometers [U]",
    ),
    Effect(
        "accel_mount_pitch_deg",
        "deg",
        Normal(0.0, 0.5, -1.5, 1.5),
        Normal(0.0, 1.5, -4.0, 4.0),
        "bracket and frame-rail tolerance (±1°), frame rake with load [U]",
    ),
    Effect(
        "wheel_sensor_teeth",
        "teeth",
        Fixed(100.0),
        Fixed(80.0),
        "heavy-truck ABS tone rings have 80-120 teeth, 100 the most common [U]",
    ),
)
BY_NAME = {effect.name: effect for effect in TABLE}


def rated_power_kw(params: dict[str, float]) -> float:
    """The full-load curve's peak power."""
    return max(params[f"wot_nm_{k}"] * params[f"wot_rpm_{k}"] for k in range(1, 7)) * math.pi / 30 / 1000


def _draw_table(level: str, seed: int) -> dict[str, float]:
    """Every effect drawn in TABLE order from one seed's stream."""
    rng = np.random.default_rng((seed, UNIT_STREAM))
    return {effect.name: getattr(effect, level).draw(rng) for effect in TABLE}


@dataclass(frozen=True)
class Realism:
    """One truck's drawn values (``ideal``: none), and what they make of the vehicle profile."""

    level: str
    seed: int
    values: dict[str, float]
    reference_torque_nm: float  # the spec figure EC1 publishes
    spec_radius_m: float  # the calibrated radius the wheel-speed sensors assume
    load_share: float  # payload / maximum payload, for the loaded radius

    @classmethod
    def draw(
        cls, level: str, vehicle: VehicleProfile, payload_kg: float, seed: int, unit: int | None = None
    ) -> Realism:
        """``unit``: which truck of the profile (default: the run's ``seed``); the per-run effects and the
        world's weather come from ``seed``."""
        check_level(level)
        values: dict[str, float] = {}
        if level != IDEAL:
            truck = _draw_table(level, seed if unit is None else unit)
            run = truck if unit is None or unit == seed else _draw_table(level, seed)
            values = {effect.name: (run if effect.per_run else truck)[effect.name] for effect in TABLE}
        return cls._unit(level, seed, values, vehicle, payload_kg)

    @classmethod
    def nominal(cls, level: str, vehicle: VehicleProfile, payload_kg: float) -> Realism:
        """The level's central unit: every effect at its spread's central value, not drawn (the seed, 0,
        only feeds a RealismWorld's weather and duty-cycle phases)."""
        check_level(level)
        values = {} if level == IDEAL else {effect.name: getattr(effect, level).nominal() for effect in TABLE}
        return cls._unit(level, 0, values, vehicle, payload_kg)

    @classmethod
    def _unit(
        cls, level: str, seed: int, values: dict[str, float], vehicle: VehicleProfile, payload_kg: float
    ) -> Realism:
        params = vehicle.plant_parameters
        return cls(
            level,
            seed,
            values,
            params["ref_torque_nm"],
            params["wheel_radius_m"],
            payload_kg / vehicle.payload_max_kg if vehicle.payload_max_kg > 0 else 0.0,
        )

    @property
    def active(self) -> bool:
        return self.level != IDEAL

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    @property
    def torque_gain(self) -> float:
        return 1.0 + self.values["torque_gain_error"]

    @property
    def radius_ratio(self) -> float:
        """Actual rolling radius over the spec's, within the level's clip of the unit error."""
        v = self.values
        limit = getattr(BY_NAME["tyre_radius_error"], self.level).high
        error = v["tyre_radius_error"] + v["tyre_load_sensitivity"] * (self.load_share - 0.5)
        return 1.0 + min(max(error, -limit), limit)

    def ecu_state(self) -> dict[str, float]:
        """State keys the engine ECU's groups read: its torque report and its friction map."""
        if not self.active:
            return {}
        return {
            "reported_torque_gain": self.torque_gain,
            "reported_torque_offset_pct": self.values["torque_offset_pct"],
            "friction_map_error_idle": self.values["friction_map_error_idle"],
            "friction_map_error_governed": self.values["friction_map_error_governed"],
        }

    def plant_parameters(self) -> dict[str, float]:
        """Plant parameters of this unit: the loaded radius and the loss models (ideal: none)."""
        if not self.active:
            return {}
        v = self.values
        return {
            "wheel_radius_m": self.spec_radius_m * self.radius_ratio,
            "driveline_spin_loss_nm": v["driveline_spin_loss_share"] * self.reference_torque_nm,
            "driveline_mesh_loss_direct": v["driveline_mesh_loss_direct"],
            "driveline_mesh_loss_indirect": v["driveline_mesh_loss_indirect"],
            "driveline_oil_cold_factor": v["driveline_oil_cold_factor"],
            "driveline_oil_warmup_s": v["driveline_oil_warmup_s"],
            "tyre_cold_crr_factor": v["tyre_cold_crr_factor"],
            "tyre_warmup_s": v["tyre_warmup_s"],
            "crr_speed_per_mps": v["crr_speed_per_mps"],
        }

    def bus_profile(self, profile: BusProfile) -> BusProfile:
        """The bus profile with this unit's accelerometer: its bias, scale and mounting pitch on top of the
        profile's (ideal: the profile itself)."""
        if not self.active:
            return profile
        v = self.values
        base = profile.sensors.get(ACCELEROMETER, SensorProfile())
        sensor = dataclasses.replace(
            base,
            bias=base.bias + v["accel_bias_mps2"],
            scale_error=base.scale_error + v["accel_scale_error"],
            mount_pitch_deg=base.mount_pitch_deg + v["accel_mount_pitch_deg"],
        )
        return dataclasses.replace(profile, sensors={**profile.sensors, ACCELEROMETER: sensor})


def magnitude_table() -> str:
    """The table of magnitudes as Markdown (for the docs and the closing note)."""
    lines = ["| effect | unit | typical | harsh | source |", "|---|---|---|---|---|"]
    lines += [f"| {e.name} | {e.unit} | {e.typical} | {e.harsh} | {e.source} |" for e in TABLE]
    return "\n".join(lines)
