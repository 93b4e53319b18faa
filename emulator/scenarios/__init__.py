"""Fault scenarios: a timeline of events at a simulation time or a distance, read from TOML.

A scenario file is a ``[scenario]`` table (name, description) and an array of ``[[events]]``. Every event
has a ``kind``, a trigger (``at_s``, simulation seconds, or ``at_m``, metres driven) and a ``name`` that
names its truth stream ``fault/<name>`` (default: the kind). The kinds, with the field that carries each
one's severity, are in :data:`KINDS`; ``emulator/scenarios/README.md`` describes them. The shipped
scenarios (``*.toml`` beside this module) load by name, any other by path.

The model here is format-neutral (:class:`Scenario`, :class:`Event`); only :func:`load_scenario` knows TOML.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from bus_profiles import BusProfile, load_database
from fume_hil.errors import InputError, read_text

if TYPE_CHECKING:
    from emulator.cycles import DriveCycle

STOP_S = 3.0  # payload_change: how long the truck must stand still before the load changes
STOPPED_MPS = 0.05  # below this the truck (or the cycle's trace) stands still
G = 9.80665


@dataclass(frozen=True)
class Kind:
    """One kind of event: which field holds its severity, the range it must lie in, whether it ramps."""

    field: str
    unit: str
    low: float
    high: float
    rampable: bool
    description: str
    parameter: str | None = None  # the plant parameter it acts through
    sensor: tuple[str, str] | None = None  # or the signal and the SensorFault field
    choices: tuple[str, ...] = ()  # a text severity: these words, taking the values 1, 2, ...


KINDS: dict[str, Kind] = {
    "payload_change": Kind(
        "payload_kg",
        "kg",
        0.0,
        math.inf,
        False,
        "new payload, applied at the first stop from the trigger on",
        parameter="mass_kg",
    ),
    # Accelerated wear of accessories, wheel bearings or hub: more drag torque on the engine.
    "friction": Kind(
        "multiplier", "1", 0.0, 10.0, True, "factor on engine friction", parameter="friction_multiplier"
    ),
    "bsfc": Kind("multiplier", "1", 0.0, 10.0, True, "factor on the BSFC map", parameter="bsfc_multiplier"),
    "rolling_resistance": Kind(
        "multiplier", "1", 0.0, 10.0, True, "factor on rolling resistance C1", parameter="rolling_multiplier"
    ),
    "thermostat": Kind(
        "state",
        "1",
        1.0,
        2.0,
        False,
        "thermostat failure",
        parameter="thermostat_state",
        choices=("stuck_open", "stuck_closed"),
    ),
    "oil_pump_wear": Kind(
        "health", "1", 0.0, 1.0, True, "oil pump health, 1 new .. 0 no delivery", parameter="oil_pump_health"
    ),
    # A chassis accelerometer that reads off by a constant (VDC2 longitudinal acceleration).
    "accel_offset": Kind(
        "offset_mps2",
        "m/s2",
        -G,
        G,
        True,
        "offset on the longitudinal accelerometer",
        sensor=("LongitudinalAcceleration", "offset"),
    ),
    # A wheel-speed sensor that reads high or low, as with the wrong tyre size programmed (CCVS1).
    "speed_scale": Kind(
        "scale_error",
        "1",
        -0.5,
        0.5,
        True,
        "relative error of the wheel-based speed (0.05 reads 5 % high)",
        sensor=("WheelBasedVehicleSpeed", "scale_error"),
    ),
    # Parameter groups that stop reaching the bus for a while (a connector, a failing ECU output).
    "dropout": Kind("duration_s", "s", 0.0, math.inf, False, "how long the groups stay off the bus"),
}


@dataclass(frozen=True)
class Event:
    kind: str
    name: str
    severity: float
    """The value of the kind's field (a choice is its 1-based index); the truth value, except that a
    dropout is published as 1 while it lasts and 0 after."""
    at_s: float | None = None
    at_m: float | None = None
    ramp_s: float = 0.0
    stop_s: float = STOP_S
    min_stop_s: float = 0.0
    """payload_change: only at a stop of the route's trace at least this long (from the trigger on)."""
    drive_after_s: float = 0.0
    """payload_change: only at a stop the route goes on from for at least this long."""
    groups: tuple[str, ...] = ()  # dropout: the parameter groups (bus profile message names)
    where: str = ""
    """Where the event was defined, ``<file>: events[<i>]``, for errors found when it meets a vehicle."""


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    events: tuple[Event, ...]
    source: str

    def check(self, payload_max_kg: float, bus: BusProfile) -> None:
        """Checks that need the vehicle and its bus: raises InputError naming the event's field."""
        sent = {
            signal.name
            for entry in bus.messages.values()
            for signal in load_database().get_message_by_name(entry.message).signals
        }
        for event in self.events:
            kind = KINDS[event.kind]
            if event.kind == "payload_change" and event.severity > payload_max_kg:
                raise InputError(
                    f"{event.where}.payload_kg",
                    f"{event.severity:g} kg exceeds the vehicle's payload_max_kg {payload_max_kg:g}",
                )
            if kind.sensor is not None and kind.sensor[0] not in sent:
                raise InputError(
                    f"{event.where}.kind",
                    f"{event.kind} acts on {kind.sensor[0]}, which {bus.source} does not send",
                )
            for group in event.groups:
                if group not in bus.messages:
                    raise InputError(f"{event.where}.groups", f"{bus.source} sends no group {group!r}")

    def placed_on(self, cycle: DriveCycle, end_s: float) -> Scenario:
        """The scenario with each payload change that asks for a long stop followed by driving
        (``min_stop_s``, ``drive_after_s``) triggered at the start of that stop of ``cycle``'s trace, the
        run ending at ``end_s``; InputError naming the event if the route has no such stop."""
        stops = cycle_stops(cycle)
        events = []
        for event in self.events:
            if event.kind == "payload_change" and (event.min_stop_s or event.drive_after_s):
                event = replace(event, at_s=self._stop_for(event, cycle, stops, end_s), at_m=None)
            events.append(event)
        return replace(self, events=tuple(events))

    @staticmethod
    def _stop_for(event: Event, cycle: DriveCycle, stops: list[tuple[float, float]], end_s: float) -> float:
        if event.at_s is not None:
            trigger, said = event.at_s, f"{event.at_s:g} s"
        else:
            reached = np.flatnonzero(cycle.distance_m >= event.at_m)
            trigger = float(cycle.time_s[reached[0]]) if reached.size else math.inf
            said = f"{event.at_m:g} m"
        for start, stop_end in stops:
            start = max(start, trigger)
            if stop_end - start >= event.min_stop_s and end_s - stop_end >= event.drive_after_s:
                return start
        listed = ", ".join(f"{a:.0f}-{b:.0f} s" for a, b in stops) or "none"
        raise InputError(
            f"{event.where}",
            f"route {cycle.name!r} ({end_s:.0f} s) has no stop of at least {event.min_stop_s:g} s from "
            f"{said} on with {event.drive_after_s:g} s of route after it (its stops: {listed})",
        )

    def check_plant(self, parameters: frozenset[str]) -> None:
        """Every event that acts through a plant parameter needs a plant that has it."""
        for event in self.events:
            parameter = KINDS[event.kind].parameter
            if parameter is not None and parameter not in parameters:
                raise InputError(
                    f"{event.where}.kind",
                    f"{event.kind} needs plant parameter {parameter!r}, which this plant lacks",
                )


_NAME = re.compile(r"[a-z][a-z0-9_]*")
_COMMON = {"kind", "name", "at_s", "at_m", "ramp_s"}


def cycle_stops(cycle: DriveCycle) -> list[tuple[float, float]]:
    """(start, end) in s of every stretch where the cycle's speed trace stands still, in order."""
    still = np.concatenate([[False], cycle.speed_mps < STOPPED_MPS, [False]])
    edges = np.flatnonzero(np.diff(still.astype(np.int8)))
    starts, ends = edges[::2], edges[1::2]
    return [(float(cycle.time_s[a]), float(cycle.time_s[b - 1])) for a, b in zip(starts, ends, strict=True)]


def builtin_scenarios() -> list[str]:
    return sorted(f.name[:-5] for f in resources.files(__name__).iterdir() if f.name.endswith(".toml"))


def load_scenario(name_or_path: str) -> Scenario:
    """A shipped scenario by name (``payload_drop``) or a TOML file by path; errors are InputError lines."""
    path = Path(name_or_path)
    if path.suffix == ".toml":
        source = str(path)
        text = read_text(path, "scenario")
    else:
        entry = resources.files(__name__).joinpath(f"{name_or_path}.toml")
        if not entry.is_file():
            known = ", ".join(builtin_scenarios())
            raise InputError(
                f"scenario {name_or_path!r}", f"no such scenario (shipped: {known}; or a .toml path)"
            )
        source, text = f"emulator/scenarios/{name_or_path}.toml", entry.read_text(encoding="utf-8")
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(source, f"not valid TOML ({err})") from None
    return parse_scenario(doc, source, path.stem)


def parse_scenario(doc: dict[str, Any], source: str, default_name: str) -> Scenario:
    _known(doc, {"scenario", "events"}, source)
    head = doc.get("scenario", {})
    if not isinstance(head, dict):
        raise InputError(f"{source}: scenario", "must be a table")
    _known(head, {"name", "description"}, f"{source}: scenario")
    name = _text(head.get("name", default_name), f"{source}: scenario.name")
    description = _text(head.get("description", ""), f"{source}: scenario.description", empty=True)
    raw_events = doc.get("events")
    if not isinstance(raw_events, list) or not raw_events:
        raise InputError(f"{source}: events", "needs at least one [[events]] table")
    events = tuple(_event(table, f"{source}: events[{i}]") for i, table in enumerate(raw_events))
    names = [event.name for event in events]
    for i, event in enumerate(events):
        if event.name in names[:i]:
            raise InputError(f"{event.where}.name", f"{event.name!r} is already used by an earlier event")
    return Scenario(name, description, events, source)


def _event(table: Any, where: str) -> Event:
    if not isinstance(table, dict):
        raise InputError(where, "must be a table")
    kind_name = _text(table.get("kind"), f"{where}.kind")
    kind = KINDS.get(kind_name)
    if kind is None:
        raise InputError(f"{where}.kind", f"unknown kind {kind_name!r} (known: {', '.join(KINDS)})")
    extra = {"payload_change": {"stop_s", "min_stop_s", "drive_after_s"}, "dropout": {"groups"}}.get(
        kind_name, set()
    )
    _known(table, _COMMON | {kind.field} | extra, where)
    name = _text(table.get("name", kind_name), f"{where}.name")
    if not _NAME.fullmatch(name):
        raise InputError(f"{where}.name", f"{name!r} must be lower case letters, digits and _ (a zenoh key)")
    triggers = [key for key in ("at_s", "at_m") if key in table]
    if len(triggers) != 1:
        raise InputError(where, "needs exactly one trigger: at_s (simulation time) or at_m (distance)")
    at = _number(table[triggers[0]], f"{where}.{triggers[0]}", 0.0)
    ramp_s = _number(table.get("ramp_s", 0.0), f"{where}.ramp_s", 0.0)
    if ramp_s and not kind.rampable:
        raise InputError(f"{where}.ramp_s", f"a {kind_name} event happens at once: it cannot ramp")
    if kind.field not in table:
        raise InputError(f"{where}.{kind.field}", f"missing: the {kind.description} ({kind.unit})")
    severity = _severity(table[kind.field], kind, f"{where}.{kind.field}")
    groups = table.get("groups", [])
    if kind_name == "dropout" and (
        not isinstance(groups, list) or not groups or not all(isinstance(g, str) for g in groups)
    ):
        raise InputError(f"{where}.groups", f"must be a list of parameter group names, got {groups!r}")
    return Event(
        kind_name,
        name,
        severity,
        at_s=at if triggers[0] == "at_s" else None,
        at_m=at if triggers[0] == "at_m" else None,
        ramp_s=ramp_s,
        stop_s=_number(table.get("stop_s", STOP_S), f"{where}.stop_s", 0.0),
        min_stop_s=_number(table.get("min_stop_s", 0.0), f"{where}.min_stop_s", 0.0),
        drive_after_s=_number(table.get("drive_after_s", 0.0), f"{where}.drive_after_s", 0.0),
        groups=tuple(groups),
        where=where,
    )


def _severity(value: Any, kind: Kind, where: str) -> float:
    if kind.choices:
        if value not in kind.choices:
            raise InputError(where, f"must be one of {', '.join(map(repr, kind.choices))}, got {value!r}")
        return float(kind.choices.index(value) + 1)
    x = _number(value, where)
    if not kind.low <= x <= kind.high:
        hi = "" if math.isinf(kind.high) else f" and <= {kind.high:g}"
        raise InputError(where, f"must be a number >= {kind.low:g}{hi}, got {x:g}")
    return x


def _number(value: Any, where: str, minimum: float = -math.inf) -> float:
    # bool is an int in Python, but `true` is not a number in a scenario
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < minimum:
        bound = "" if math.isinf(minimum) else f" >= {minimum:g}"
        raise InputError(where, f"must be a number{bound}, got {value!r}")
    return float(value)


def _text(value: Any, where: str, empty: bool = False) -> str:
    if not isinstance(value, str) or not (empty or value.strip()):
        raise InputError(where, f"must be a {'' if empty else 'non-empty '}string, got {value!r}")
    return value


def _known(table: dict[str, Any], known: set[str], where: str) -> None:
    unknown = sorted(set(table) - known)
    if unknown:
        raise InputError(where, f"unknown field(s) {', '.join(unknown)} (known: {', '.join(sorted(known))})")
