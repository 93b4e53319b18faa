"""What the agent is told about the truck it is installed in: the few numbers no bus carries.

An installation is what an installer reads off spec sheets (``installations_data/<vehicle>.toml``, or a
user's file): the tyre size, the wheels' inertia, the driveline's class and its nominal efficiency, the
tyres' rolling-resistance range, the curb mass and the rated payload, each figure with its uncertainty
and source. The agent gets from it the driveline efficiency (tractive force from engine power), the
rotating mass of the wheels referred to the road (J_w / r², which the force balance sees as extra mass),
the tyres' C_rr and a prior for the mass. Engine inertia is not here: the engine publishes it in EC1
(SPN 1794). None of it comes from the emulator's vehicle files: an installer's figure is uncertain, and
the plant it describes is one unit of the type.

``[engine]`` is what the engine says about itself on the bus (its component identification's make and
model, its reference torque), which ``fume_agent.identify`` checks the bus against. ``[health]`` holds
the health monitor's settings that depend on the truck. Which of them a real installation must
calibrate on its truck rather than read off a sheet:

- ``standstill_kph``: the wheel-based speed below which the truck stands; the emulated CCVS1 has
  0.07 km/h of noise at a stop, a real ABS sensor reads 0 below its minimum frequency (1-2 km/h).
- ``idle_brake_pct``: the brake pedal position (EBC1) from which the transmission frees the engine at
  a stop (the engine-friction check idles on it); the emulated transmission's is about 5 %.
- ``thermostat_opens_c`` and ``fan_engages_c`` come from the engine's spec sheet (the thermostat's
  stated start-to-open temperature, the fan clutch's engagement); a replaced thermostat of another
  rating changes them.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

from fume_agent.shared_types import AgentConfig
from fume_hil.errors import InputError, read_text
from fume_hil.fields import no_unknown_keys, require

DATA = "installations_data"
# EEC1's actual percent torque is the engine ECU's estimate from its fuelling map, not a measurement:
# in-use checks against shaft torque meters find a few percent to about 10 % of reading [U].
TORQUE_REPORT_SIGMA = 0.05
# Fan, air compressor, alternator and A/C take engine power EEC3's nominal friction does not include:
# 0-6 % of the tractive force by duty and weather [U].
ACCESSORY_SIGMA = 0.02
INCH_M = 0.0254
# ETRTO/TRA metric designation: section width (mm) / aspect ratio (%) R rim diameter (in).
DESIGNATION = re.compile(r"(?P<width>\d{3})/(?P<aspect>\d{2})R(?P<rim>\d{2}(?:\.5)?)")


def free_radius_m(designation: str) -> float:
    """A metric tyre size's unloaded radius: rim radius plus section height (section width × aspect
    ratio)."""
    size = DESIGNATION.fullmatch(designation)
    if size is None:
        raise ValueError(f"{designation!r} is not a metric size like 395/85R20")
    rim_m = float(size["rim"]) * INCH_M
    return rim_m / 2.0 + int(size["width"]) * int(size["aspect"]) / 100.0 / 1000.0


@dataclass(frozen=True)
class Figure:
    """A spec-sheet figure: its value and one sigma, or a low..high range it lies in, and where it is from."""

    value: float
    source: str
    sigma: float | None = None
    low: float | None = None
    high: float | None = None

    def band(self) -> tuple[float, float]:
        """Where the true value lies for an installer: value ± 3 sigma, or the range."""
        if self.sigma is not None:
            return self.value - 3.0 * self.sigma, self.value + 3.0 * self.sigma
        assert self.low is not None and self.high is not None
        return self.low, self.high

    def one_sigma(self) -> float:
        """Sigma, or for a range its half-width (a conservative sigma for a value known only to lie in it)."""
        if self.sigma is not None:
            return self.sigma
        assert self.low is not None and self.high is not None
        return (self.high - self.low) / 2.0


@dataclass(frozen=True)
class EngineIdentity:
    """What the engine reports about itself: component identification (make, model; None: any) and the
    EC1 reference torque."""

    reference_torque_nm: Figure
    make: str | None = None
    model: str | None = None
    source: str = ""


@dataclass(frozen=True)
class HealthSettings:
    thermostat_opens_c: Figure
    fan_engages_c: Figure
    standstill_kph: Figure
    idle_brake_pct: Figure


ET1_STEP_C = 1.0  # ET1 reads the coolant in whole kelvin: the regulated band's top is a step above the fan's


@dataclass(frozen=True)
class Installation:
    vehicle: str  # the vehicle type's name (zenoh id and checkpoint default)
    description: str
    source: str  # the file it was read from
    tyre: str  # the designation, e.g. 395/85R20
    tyre_source: str
    wheels: int
    rolling_radius_factor: Figure
    wheel_inertia_kgm2: Figure  # per wheel position: tyre, rim, hub
    driveline: str
    driveline_efficiency: Figure
    crr: Figure
    curb_mass_kg: Figure
    payload_kg: Figure
    engine: EngineIdentity | None = None  # None: the file names no engine, the bus is not checked
    health: HealthSettings | None = None  # None: AgentConfig's defaults (the emulated trucks')
    vin: str | None = None  # a unit's installation: the VIN on its plate (vehicle identification)

    @property
    def free_radius_m(self) -> float:
        return free_radius_m(self.tyre)

    @property
    def rolling_radius_m(self) -> Figure:
        factor = self.rolling_radius_factor
        return Figure(
            self.free_radius_m * factor.value,
            f"{self.tyre} free radius {self.free_radius_m:.4f} m x rolling factor ({factor.source})",
            sigma=self.free_radius_m * factor.one_sigma(),
        )

    @property
    def rotating_mass_kg(self) -> Figure:
        """Σ J_w / r²; its sigma from the inertia's and the radius's, added in quadrature."""
        radius, inertia = self.rolling_radius_m, self.wheel_inertia_kgm2
        value = self.wheels * inertia.value / radius.value**2
        relative = math.hypot(inertia.one_sigma() / inertia.value, 2.0 * radius.one_sigma() / radius.value)
        return Figure(value, f"{self.wheels} x J_w / r^2 ({inertia.source})", sigma=value * relative)

    @property
    def prior_mass_kg(self) -> float:
        """Curb mass plus half the rated payload: the middle of what the truck can weigh, when the load is
        unknown (the estimator's prior is ±50 %, which spans empty to full)."""
        return self.curb_mass_kg.value + self.payload_kg.value / 2.0

    @property
    def tractive_gain_sigma(self) -> float:
        """How well the force computed from these figures is known, relative: the driveline efficiency's,
        the engine's torque report's, twice the rolling radius's (wheel speed scales both the speed the
        force is divided by and the acceleration it is set against) and the accessories' share, in
        quadrature."""
        efficiency = self.driveline_efficiency.one_sigma() / self.driveline_efficiency.value
        radius = self.rolling_radius_factor.one_sigma() / self.rolling_radius_factor.value
        return math.sqrt(efficiency**2 + TORQUE_REPORT_SIGMA**2 + (2 * radius) ** 2 + ACCESSORY_SIGMA**2)

    def agent_config(self) -> AgentConfig:
        config = AgentConfig(
            driveline_efficiency=self.driveline_efficiency.value,
            wheel_rotating_mass_kg=self.rotating_mass_kg.value,
            prior_mass_kg=self.prior_mass_kg,
            tyre_crr=self.crr.value,
            tyre_crr_sigma=self.crr.one_sigma(),
            tractive_gain_sigma=self.tractive_gain_sigma,
            # What the truck can weigh: empty, to half again over its rated payload (overloaded).
            mass_range_kg=(self.curb_mass_kg.value, self.curb_mass_kg.value + 1.5 * self.payload_kg.value),
        )
        if self.health is None:
            return config
        health = self.health
        return replace(
            config,
            coolant_regulated_min_c=health.thermostat_opens_c.value,
            coolant_regulated_max_c=health.fan_engages_c.value + ET1_STEP_C,
            standstill_kph=health.standstill_kph.value,
            idle_brake_pct=health.idle_brake_pct.value,
        )


def shipped() -> list[str]:
    """The vehicle types with an installation in the package."""
    folder = resources.files(__package__ or "fume_agent").joinpath(DATA)
    return sorted(e.name.removesuffix(".toml") for e in folder.iterdir() if e.name.endswith(".toml"))


def _read(name_or_path: str | Path) -> tuple[str, dict[str, Any]]:
    if isinstance(name_or_path, Path) or name_or_path.endswith(".toml"):
        path = Path(name_or_path)
        text, source = read_text(path, "installation"), str(path)
    else:
        entry = resources.files(__package__ or "fume_agent").joinpath(DATA, f"{name_or_path}.toml")
        if not entry.is_file():
            known = ", ".join(shipped())
            raise InputError("--vehicle", f"no installation {name_or_path!r} (known: {known})")
        text, source = entry.read_text(encoding="utf-8"), f"fume_agent/{DATA}/{name_or_path}.toml"
    try:
        return source, tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(source, f"not valid TOML ({err})") from None


def _table(raw: dict[str, Any], key: str, where: str) -> dict[str, Any]:
    value = raw.get(key)
    if value is None:
        raise InputError(where, f"missing table [{key}]")
    if not isinstance(value, dict):
        raise InputError(f"{where}.{key}", f"expected a table, got {value!r}")
    return value


def _field(table: dict[str, Any], key: str, kind: type, where: str) -> Any:
    """A required field, as :func:`fume_hil.fields.require` reads it; a string must not be blank."""
    value = require(table, key, kind, where)
    if kind is str and not value.strip():
        raise InputError(f"{where}.{key}", "is empty")
    return value


def _figure(table: dict[str, Any], key: str, where: str, low: float, high: float) -> Figure:
    """A figure whose value must lie in [low, high] (what is physically plausible for it)."""
    raw = table.get(key)
    here = f"{where}.{key}"
    if raw is None:
        raise InputError(where, f"missing field {key!r}")
    if not isinstance(raw, dict):
        raise InputError(here, f"expected {{ value, sigma or low and high, source }}, got {raw!r}")
    no_unknown_keys(raw, {"value", "sigma", "low", "high", "source"}, here)
    value = _field(raw, "value", float, here)
    source = _field(raw, "source", str, here)
    if not low <= value <= high:
        raise InputError(f"{here}.value", f"{value:g} is outside the plausible {low:g}..{high:g}")
    if "sigma" in raw:
        if "low" in raw or "high" in raw:
            raise InputError(here, "give sigma or low/high, not both")
        sigma = _field(raw, "sigma", float, here)
        if not 0.0 <= sigma <= abs(value):
            raise InputError(f"{here}.sigma", f"{sigma:g} is not in 0..|value|")
        return Figure(value, source, sigma=sigma)
    if "low" not in raw and "high" not in raw:
        raise InputError(here, "missing its uncertainty: sigma, or low and high")
    lower, upper = _field(raw, "low", float, here), _field(raw, "high", float, here)
    if not lower <= value <= upper:
        raise InputError(here, f"value {value:g} is not within low..high {lower:g}..{upper:g}")
    return Figure(value, source, low=lower, high=upper)


def load_installation(name_or_path: str | Path) -> Installation:
    """A shipped installation by vehicle name, or a file (a Path, or a name ending in ``.toml``); every
    problem is one InputError line naming the file and field."""
    source, raw = _read(name_or_path)
    top = {
        "vehicle",
        "description",
        "vin",
        "tyre",
        "driveline",
        "rolling_resistance",
        "mass",
        "engine",
        "health",
    }
    no_unknown_keys(raw, top, source)
    vehicle = _field(raw, "vehicle", str, source)
    description = _field(raw, "description", str, source)

    where = f"{source}: tyre"
    tyre = _table(raw, "tyre", source)
    no_unknown_keys(
        tyre, {"designation", "source", "wheels", "rolling_radius_factor", "wheel_inertia_kgm2"}, where
    )
    designation = _field(tyre, "designation", str, where)
    if DESIGNATION.fullmatch(designation) is None:
        raise InputError(f"{where}.designation", f"{designation!r} is not a metric size like 395/85R20")
    wheels = _field(tyre, "wheels", int, where)
    if not 2 <= wheels <= 26:
        raise InputError(f"{where}.wheels", f"{wheels} is outside 2..26")

    driveline = _table(raw, "driveline", source)
    no_unknown_keys(driveline, {"class", "efficiency"}, f"{source}: driveline")
    resistance = _table(raw, "rolling_resistance", source)
    no_unknown_keys(resistance, {"crr"}, f"{source}: rolling_resistance")
    mass = _table(raw, "mass", source)
    no_unknown_keys(mass, {"curb_kg", "payload_kg"}, f"{source}: mass")
    vin = raw.get("vin")
    if vin is not None and (not isinstance(vin, str) or not vin.strip() or len(vin) > 200):
        raise InputError(f"{source}: vin", f"expected the VIN as text, got {vin!r}")
    return Installation(
        vehicle=vehicle,
        description=description,
        source=source,
        tyre=designation,
        tyre_source=_field(tyre, "source", str, where),
        wheels=wheels,
        rolling_radius_factor=_figure(tyre, "rolling_radius_factor", where, 0.85, 1.0),
        wheel_inertia_kgm2=_figure(tyre, "wheel_inertia_kgm2", where, 0.5, 200.0),
        driveline=_field(driveline, "class", str, f"{source}: driveline"),
        driveline_efficiency=_figure(driveline, "efficiency", f"{source}: driveline", 0.5, 1.0),
        crr=_figure(resistance, "crr", f"{source}: rolling_resistance", 0.001, 0.05),
        curb_mass_kg=_figure(mass, "curb_kg", f"{source}: mass", 500.0, 60_000.0),
        payload_kg=_figure(mass, "payload_kg", f"{source}: mass", 0.0, 60_000.0),
        engine=_engine(raw, source),
        health=_health(raw, source),
        vin=vin.strip() if vin is not None else None,
    )


def _engine(raw: dict[str, Any], source: str) -> EngineIdentity | None:
    if "engine" not in raw:
        return None
    where = f"{source}: engine"
    engine = _table(raw, "engine", source)
    no_unknown_keys(engine, {"make", "model", "make_source", "reference_torque_nm"}, where)
    make = _field(engine, "make", str, where) if "make" in engine else None
    model = _field(engine, "model", str, where) if "model" in engine else None
    if make is not None and len(make.strip()) > 5:
        raise InputError(f"{where}.make", f"{make!r} is longer than CI's 5-character make (SPN 586)")
    if model is not None and make is None:
        raise InputError(where, "a model without its make")
    return EngineIdentity(
        _figure(engine, "reference_torque_nm", where, 50.0, 64_255.0),
        make.strip() if make else None,
        model.strip() if model else None,
        _field(engine, "make_source", str, where) if make is not None else "",
    )


def _health(raw: dict[str, Any], source: str) -> HealthSettings | None:
    if "health" not in raw:
        return None
    where = f"{source}: health"
    health = _table(raw, "health", source)
    no_unknown_keys(
        health, {"thermostat_opens_c", "fan_engages_c", "standstill_kph", "idle_brake_pct"}, where
    )
    settings = HealthSettings(
        _figure(health, "thermostat_opens_c", where, 60.0, 100.0),
        _figure(health, "fan_engages_c", where, 70.0, 115.0),
        _figure(health, "standstill_kph", where, 0.05, 5.0),
        _figure(health, "idle_brake_pct", where, 0.0, 100.0),
    )
    if settings.fan_engages_c.value <= settings.thermostat_opens_c.value:
        raise InputError(f"{where}.fan_engages_c", "is not above thermostat_opens_c")
    return settings


def installation(name_or_path: str | Path) -> AgentConfig:
    """The agent's configuration for a shipped vehicle type's installation, or for a ``.toml`` file."""
    return load_installation(name_or_path).agent_config()
