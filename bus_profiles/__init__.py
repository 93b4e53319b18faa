"""The project's own J1939 database and per-vehicle bus profiles, read as package data.

``fume_j1939.dbc`` was written from the project's public J1939 fact sheet (never from the SAE Digital
Annex). A bus profile (``<vehicle>.toml``) says which ECUs are on the bus, what each sends and how
often, and how noisy each sensor is.
"""

from __future__ import annotations

import dataclasses
import itertools
import tomllib
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

import cantools

from fume_hil.errors import InputError, read_text
from fume_hil.fields import no_unknown_keys, optional, require, typed

DBC_NAME = "fume_j1939.dbc"


def dbc_text() -> str:
    return resources.files(__name__).joinpath(DBC_NAME).read_text(encoding="utf-8")


@cache
def load_database() -> cantools.database.Database:
    return cantools.database.load_string(dbc_text(), database_format="dbc")


LAMPS = ("amber_warning", "red_stop", "protect", "mil")  # DM1 lamps a monitor's DTC can light


@dataclass(frozen=True)
class MonitorProfile:
    """A diagnostic an ECU runs on one of its own measurements, raising a DTC in its DM1 (J1939-73).

    The DTC becomes active once ``signal`` has been beyond ``threshold`` (above it, or below it) for
    ``debounce_s``, and inactive once it has been back by ``hysteresis`` for as long. ``threshold`` is
    ((engine rpm, value), ...), linear between the points and held beyond them; one point is a constant.
    """

    spn: int
    fmi: int
    signal: str  # the DBC signal, e.g. EngineCoolantTemperature (its physical unit)
    above: bool  # True: a fault when above the threshold; False: when below
    threshold: tuple[tuple[float, float], ...]
    hysteresis: float = 0.0
    debounce_s: float = 1.0
    lamp: str = "amber_warning"


@dataclass(frozen=True)
class EcuProfile:
    name: str
    address: int
    function: int
    identity: int
    arbitrary_address_capable: bool = False
    dtcs: tuple[tuple[int, int, int], ...] = ()  # (SPN, FMI, occurrence count) active from the start
    monitors: tuple[MonitorProfile, ...] = ()
    oscillator_ppm: float | None = None  # its clock's error; None: drawn within ±100 ppm from the seed
    dm1: bool = True  # whether it sends DM1 every second


WHEN = ("always", "shifting")  # when a periodic group goes out


@dataclass(frozen=True)
class MessageProfile:
    """One sender's copy of a DBC group. ``name`` is unique in the profile: the DBC name for a group's
    first sender, ``NAME@ecu`` for the others (real trucks send CCVS1, EBC1, EEC2 from several ECUs)."""

    name: str
    ecu: str
    period_s: float  # 0: sent only on request
    priority: int
    drop_rate: float = 0.0  # share of this group's frames that never reach the bus
    jitter_s: float = 0.0  # p95 of |period - median period|, as measured from a log
    not_available: tuple[str, ...] = ()  # signals this truck's ECU does not have: sent as all ones
    message: str = ""  # the DBC message; "" means ``name``
    length: int | None = None  # the revision's length when shorter than the DBC's (EC1: 34 of 40 bytes)
    destination: int | None = None  # PDU1 groups (TSC1): the address they go to
    when: str = "always"

    def __post_init__(self) -> None:
        if not self.message:
            object.__setattr__(self, "message", self.name)


@dataclass(frozen=True)
class RawGroupProfile:
    """A group the DBC does not define (aftertreatment, proprietary): its bytes as a truck sends them."""

    name: str
    pgn: int
    ecu: str
    period_s: float  # 0: sent only on request
    priority: int
    data: bytes
    jitter_s: float = 0.0
    destination: int | None = None
    varying: tuple[tuple[int, int, int], ...] = ()  # (byte index, min, max): bytes that drift slowly


@dataclass(frozen=True)
class RequestProfile:
    """An ECU asking others for groups (J1939-21 Request, PGN 59904) in turn, one every period."""

    ecu: str
    period_s: float
    destination: int
    pgns: tuple[int, ...]


@dataclass(frozen=True)
class SensorProfile:
    """How one measured signal departs from the truth, in the signal's physical unit."""

    noise_sigma: float = 0.0
    bias: float = 0.0
    scale_error: float = 0.0  # relative: 0.02 reads 2 % high
    quantization: float = 0.0  # a step coarser than the SPN resolution (0 = the SPN's own)
    latency_s: float = 0.0  # the value sent is this old
    stuck_per_hour: float = 0.0  # how often the value freezes
    stuck_s: float = 0.0  # and for how long
    vibration_amplitude: float = 0.0  # structural vibration (accelerometers): a sine plus its noise
    vibration_hz: float = 0.0
    mount_pitch_deg: float = 0.0  # accelerometers: mounting pitch error


@dataclass(frozen=True)
class StressProfile:
    """Filler traffic from other ECUs (proprietary-B groups) up to a target bus load."""

    target_load: float
    sources: tuple[int, ...]


@dataclass(frozen=True)
class BusProfile:
    source: str
    bitrate: int
    ecus: dict[str, EcuProfile]
    messages: dict[str, MessageProfile]
    sensors: dict[str, SensorProfile] = field(default_factory=dict)
    stress: StressProfile | None = None
    raw: tuple[RawGroupProfile, ...] = ()
    requests: tuple[RequestProfile, ...] = ()


def _read(name_or_path: str) -> tuple[str, dict[str, Any]]:
    path = Path(name_or_path)
    if path.suffix == ".toml":
        text = read_text(path, "bus profile")
        source = str(path)
    else:
        entry = resources.files(__name__).joinpath(f"{name_or_path}.toml")
        if not entry.is_file():
            raise InputError(f"bus profile {name_or_path!r}", "no such profile in bus_profiles/")
        text, source = entry.read_text(encoding="utf-8"), f"bus_profiles/{name_or_path}.toml"
    try:
        return source, tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(source, f"not valid TOML ({err})") from None


def _share(value: float, where: str) -> float:
    if not 0.0 <= value < 1.0:
        raise InputError(where, f"{value} is not a share in [0, 1)")
    return value


def load_bus_profile(name_or_path: str) -> BusProfile:
    """Load and check a bus profile; every problem is one :class:`InputError` line naming the field."""
    source, raw = _read(name_or_path)
    no_unknown_keys(raw, {"bus", "ecus", "messages", "sensors", "stress", "raw", "requests"}, source)
    database = load_database()
    known_messages = {message.name: message for message in database.messages}
    bus = raw.get("bus", {})
    bitrate = require(bus, "bitrate", int, f"{source}: bus")
    if bitrate not in (250_000, 500_000):
        raise InputError(f"{source}: bus.bitrate", f"{bitrate} is not a J1939 rate (250000 or 500000)")
    ecus = {name: _ecu(name, table, f"{source}: ecus.{name}") for name, table in raw.get("ecus", {}).items()}
    addresses = [ecu.address for ecu in ecus.values()]
    if len(set(addresses)) != len(addresses):
        raise InputError(f"{source}: ecus", "two ECUs share a source address")
    messages: dict[str, MessageProfile] = {}
    for name, tables in raw.get("messages", {}).items():
        where = f"{source}: messages.{name}"
        if name not in known_messages:
            raise InputError(where, f"no message {name!r} in {DBC_NAME}")
        # One table for one sender; an array of tables for the same group from several senders.
        senders = tables if isinstance(tables, list) else [tables]
        seen: set[str] = set()
        for index, table in enumerate(senders):
            entry_where = f"{where}[{index}]" if isinstance(tables, list) else where
            entry = _message(name, table, known_messages[name], ecus, entry_where)
            if entry.ecu in seen:
                raise InputError(f"{entry_where}.ecu", f"{entry.ecu!r} sends {name} twice")
            label = name if not seen else f"{name}@{entry.ecu}"
            seen.add(entry.ecu)
            messages[label] = dataclasses.replace(entry, name=label, message=name)
    signals = {signal.name for message in database.messages for signal in message.signals}
    sensors = {}
    for name, table in raw.get("sensors", {}).items():
        where = f"{source}: sensors.{name}"
        if name not in signals:
            raise InputError(where, f"no signal {name!r} in {DBC_NAME}")
        sensors[name] = _sensor(table, where)
    raw_groups = tuple(
        _raw_group(table, ecus, f"{source}: raw[{index}]")
        for index, table in enumerate(optional(raw, "raw", list, source, []))
    )
    if not messages and not raw_groups:
        raise InputError(source, "no [messages] defined")
    requests = tuple(
        _request(table, ecus, f"{source}: requests[{index}]")
        for index, table in enumerate(optional(raw, "requests", list, source, []))
    )
    stress = _stress(raw["stress"], f"{source}: stress") if "stress" in raw else None
    return BusProfile(source, bitrate, ecus, messages, sensors, stress, raw_groups, requests)


_MESSAGE_FIELDS = {
    "ecu",
    "period_ms",
    "priority",
    "drop_rate",
    "jitter_ms",
    "not_available",
    "all_not_available",
    "length",
    "destination",
    "when",
}


def _table(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise InputError(where, f"must be a table, got {value!r}")
    return value


def _sender(table: dict[str, Any], ecus: dict[str, EcuProfile], where: str) -> str:
    ecu = require(table, "ecu", str, where)
    if ecu not in ecus:
        raise InputError(f"{where}.ecu", f"no ECU {ecu!r} in this profile")
    return ecu


def _period_s(table: dict[str, Any], where: str, on_request: bool = True) -> float:
    period_ms = require(table, "period_ms", int, where)
    if period_ms < 0 or (period_ms == 0 and not on_request) or 0 < period_ms < 5:
        allowed = "0 (on request) or at least 5 ms" if on_request else "at least 5 ms"
        raise InputError(f"{where}.period_ms", f"{period_ms} is not {allowed}")
    return period_ms / 1000.0


def _priority(table: dict[str, Any], where: str) -> int:
    priority = require(table, "priority", int, where)
    if not 0 <= priority <= 7:
        raise InputError(f"{where}.priority", f"{priority} is outside 0..7")
    return priority


def _jitter_s(table: dict[str, Any], period_s: float, where: str) -> float:
    jitter_ms = optional(table, "jitter_ms", float, where, 0.0)
    limit_ms = 50.0 if period_s == 0 else min(50.0, 500.0 * period_s)
    if not 0.0 <= jitter_ms <= limit_ms:
        raise InputError(f"{where}.jitter_ms", f"{jitter_ms} is outside 0..{limit_ms:g} ms (half the period)")
    return jitter_ms / 1000.0


def _destination(table: dict[str, Any], pgn: int, where: str) -> int | None:
    destination = optional(table, "destination", int, where, None)
    pdu1 = (pgn >> 8) & 0xFF < 0xF0
    if destination is None:
        return None
    if not pdu1:
        raise InputError(f"{where}.destination", f"PGN {pgn:#06x} is PDU2 (broadcast): it has no destination")
    if not 0 <= destination <= 0xFF:
        raise InputError(f"{where}.destination", f"{destination} is not an address (0..255)")
    return destination


def _message(
    name: str,
    table: Any,
    message: cantools.database.Message,
    ecus: dict[str, EcuProfile],
    where: str,
) -> MessageProfile:
    table = _table(table, where)
    no_unknown_keys(table, _MESSAGE_FIELDS, where)
    period_s = _period_s(table, where)
    signal_names = [signal.name for signal in message.signals]
    missing = tuple(optional(table, "not_available", list, where, []))
    for signal in missing:
        if signal not in signal_names:
            raise InputError(f"{where}.not_available", f"{name} has no signal {signal!r}")
    if optional(table, "all_not_available", bool, where, False):
        missing = tuple(signal_names)
    length = optional(table, "length", int, where, None)
    if length is not None and not 1 <= length <= message.length:
        raise InputError(f"{where}.length", f"{length} is outside 1..{message.length} (the DBC's {name})")
    when = optional(table, "when", str, where, "always")
    if when not in WHEN:
        raise InputError(f"{where}.when", f"{when!r} is not one of {', '.join(WHEN)}")
    return MessageProfile(
        name,
        _sender(table, ecus, where),
        period_s,
        _priority(table, where),
        drop_rate=_share(optional(table, "drop_rate", float, where, 0.0), f"{where}.drop_rate"),
        jitter_s=_jitter_s(table, period_s, where),
        not_available=missing,
        length=None if length == message.length else length,
        destination=_destination(table, message.frame_id >> 8 & 0x3FFFF, where),
        when=when,
    )


def _raw_group(table: Any, ecus: dict[str, EcuProfile], where: str) -> RawGroupProfile:
    table = _table(table, where)
    no_unknown_keys(
        table,
        {"name", "pgn", "ecu", "period_ms", "priority", "jitter_ms", "destination", "data", "text"}
        | {"varying"},
        where,
    )
    pgn = require(table, "pgn", int, where)
    if not 0 <= pgn < 1 << 18 or ((pgn >> 8) & 0xFF < 0xF0 and pgn & 0xFF):
        raise InputError(f"{where}.pgn", f"{pgn:#x} is not a PGN (18 bits; a PDU1 PGN ends in 00)")
    data = _raw_bytes(table, where)
    if not 1 <= len(data) <= 1785:
        raise InputError(f"{where}.data", f"{len(data)} bytes is outside 1..1785 (the transport's limit)")
    varying = []
    for index, entry in enumerate(optional(table, "varying", list, where, [])):
        entry_where = f"{where}.varying[{index}]"
        entry = _table(entry, entry_where)
        no_unknown_keys(entry, {"byte", "min", "max"}, entry_where)
        byte, low, high = (require(entry, key, int, entry_where) for key in ("byte", "min", "max"))
        if not 0 <= byte < len(data):
            raise InputError(f"{entry_where}.byte", f"{byte} is outside the {len(data)} data bytes")
        if not 0 <= low <= high <= 0xFF:
            raise InputError(entry_where, f"needs 0 <= min <= max <= 255, got {low}..{high}")
        varying.append((byte, low, high))
    period_s = _period_s(table, where)
    return RawGroupProfile(
        optional(table, "name", str, where, f"PGN{pgn:05X}"),
        pgn,
        _sender(table, ecus, where),
        period_s,
        _priority(table, where),
        data,
        jitter_s=_jitter_s(table, period_s, where),
        destination=_destination(table, pgn, where),
        varying=tuple(varying),
    )


def _raw_bytes(table: dict[str, Any], where: str) -> bytes:
    """``data`` as hex bytes, or ``text`` as ASCII (the identification groups' make*model*serial*unit*)."""
    if ("data" in table) == ("text" in table):
        raise InputError(where, "give data (hex bytes) or text (ASCII), one of them")
    if "text" in table:
        text = require(table, "text", str, where)
        if not text.isascii():
            raise InputError(f"{where}.text", f"{text!r} is not ASCII")
        return text.encode("ascii")
    text = require(table, "data", str, where)
    try:
        return bytes.fromhex(text)
    except ValueError:
        raise InputError(f"{where}.data", f"{text!r} is not hex bytes") from None


def _request(table: Any, ecus: dict[str, EcuProfile], where: str) -> RequestProfile:
    table = _table(table, where)
    no_unknown_keys(table, {"ecu", "period_ms", "destination", "pgns"}, where)
    destination = require(table, "destination", int, where)
    if not 0 <= destination <= 0xFF:
        raise InputError(f"{where}.destination", f"{destination} is not an address (0..255)")
    pgns = require(table, "pgns", list, where)
    if not pgns or not all(isinstance(p, int) and not isinstance(p, bool) and 0 <= p < 1 << 18 for p in pgns):
        raise InputError(f"{where}.pgns", f"expected a list of PGNs, got {pgns!r}")
    return RequestProfile(
        _sender(table, ecus, where), _period_s(table, where, on_request=False), destination, tuple(pgns)
    )


def _ecu(name: str, table: Any, where: str) -> EcuProfile:
    table = _table(table, where)
    no_unknown_keys(
        table,
        {
            "address",
            "function",
            "identity",
            "arbitrary_address_capable",
            "dtcs",
            "monitors",
            "oscillator_ppm",
            "dm1",
        },
        where,
    )
    address = require(table, "address", int, where)
    if not 0 <= address <= 0xFD:
        raise InputError(f"{where}.address", f"{address} is not a claimable address (0..253)")
    dtcs = []
    for index, entry in enumerate(optional(table, "dtcs", list, where, [])):
        if not (isinstance(entry, list) and len(entry) == 3 and all(isinstance(x, int) for x in entry)):
            raise InputError(f"{where}.dtcs[{index}]", f"expected [SPN, FMI, count], got {entry!r}")
        spn, fmi, count = entry
        if not (0 <= spn < 1 << 19 and 0 <= fmi <= 31 and 0 <= count <= 126):
            raise InputError(
                f"{where}.dtcs[{index}]", f"{entry} is out of range (SPN < 2^19, FMI 0..31, count 0..126)"
            )
        dtcs.append((spn, fmi, count))
    return EcuProfile(
        name,
        address,
        require(table, "function", int, where),
        require(table, "identity", int, where),
        optional(table, "arbitrary_address_capable", bool, where, False),
        tuple(dtcs),
        tuple(
            _monitor(entry, f"{where}.monitors[{index}]")
            for index, entry in enumerate(optional(table, "monitors", list, where, []))
        ),
        _oscillator_ppm(table, where),
        optional(table, "dm1", bool, where, True),
    )


def _oscillator_ppm(table: dict[str, Any], where: str) -> float | None:
    ppm = optional(table, "oscillator_ppm", float, where, None)
    if ppm is not None and not -1000.0 <= ppm <= 1000.0:
        raise InputError(f"{where}.oscillator_ppm", f"{ppm} is outside ±1000 ppm (a crystal is within ±100)")
    return ppm


def _monitor(table: Any, where: str) -> MonitorProfile:
    if not isinstance(table, dict):
        raise InputError(where, "must be a table")
    no_unknown_keys(
        table, {"spn", "fmi", "signal", "above", "below", "hysteresis", "debounce_s", "lamp"}, where
    )
    spn, fmi = require(table, "spn", int, where), require(table, "fmi", int, where)
    if not 0 <= spn < 1 << 19:
        raise InputError(f"{where}.spn", f"{spn} is outside 0..{(1 << 19) - 1}")
    if not 0 <= fmi <= 31:
        raise InputError(f"{where}.fmi", f"{fmi} is outside 0..31")
    signal = require(table, "signal", str, where)
    if signal not in {s.name for message in load_database().messages for s in message.signals}:
        raise InputError(f"{where}.signal", f"no signal {signal!r} in {DBC_NAME}")
    sides = [key for key in ("above", "below") if key in table]
    if len(sides) != 1:
        raise InputError(where, "needs exactly one of above or below (a number, or [[rpm, value], ...])")
    threshold = _threshold(table[sides[0]], f"{where}.{sides[0]}")
    hysteresis = optional(table, "hysteresis", float, where, 0.0)
    debounce_s = optional(table, "debounce_s", float, where, 1.0)
    for key, value in (("hysteresis", hysteresis), ("debounce_s", debounce_s)):
        if value < 0:
            raise InputError(f"{where}.{key}", f"{value} is negative")
    lamp = optional(table, "lamp", str, where, "amber_warning")
    if lamp not in LAMPS:
        raise InputError(f"{where}.lamp", f"{lamp!r} is not a DM1 lamp ({', '.join(LAMPS)})")
    return MonitorProfile(spn, fmi, signal, sides[0] == "above", threshold, hysteresis, debounce_s, lamp)


def _threshold(value: Any, where: str) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, list):
        return ((0.0, typed(value, float, where)),)
    points = []
    for index, point in enumerate(value):
        if not (isinstance(point, list) and len(point) == 2):
            raise InputError(f"{where}[{index}]", f"expected [rpm, value], got {point!r}")
        points.append(tuple(typed(x, float, f"{where}[{index}]") for x in point))
    if not points or any(b[0] <= a[0] for a, b in itertools.pairwise(points)):
        raise InputError(where, "needs [rpm, value] points in increasing rpm")
    return tuple(points)


_SENSOR_FIELDS = {
    "noise_sigma",
    "bias",
    "scale_error",
    "quantization",
    "latency_ms",
    "stuck_per_hour",
    "stuck_s",
    "vibration_amplitude",
    "vibration_hz",
    "mount_pitch_deg",
}


def _sensor(table: dict[str, Any], where: str) -> SensorProfile:
    no_unknown_keys(table, _SENSOR_FIELDS, where)
    values = {key: typed(value, float, f"{where}.{key}") for key, value in table.items()}
    for key in (
        "noise_sigma",
        "quantization",
        "latency_ms",
        "stuck_per_hour",
        "stuck_s",
        "vibration_amplitude",
    ):
        if values.get(key, 0.0) < 0:
            raise InputError(f"{where}.{key}", f"{values[key]} is negative")
    if values.get("latency_ms", 0.0) > 1000.0:
        raise InputError(f"{where}.latency_ms", f"{values['latency_ms']} is over one second")
    latency = values.pop("latency_ms", 0.0) / 1000.0
    return SensorProfile(latency_s=latency, **values)


def _stress(table: dict[str, Any], where: str) -> StressProfile:
    no_unknown_keys(table, {"target_load", "sources"}, where)
    target = require(table, "target_load", float, where)
    if not 0.0 < target <= 0.95:
        raise InputError(f"{where}.target_load", f"{target} is outside (0, 0.95]")
    sources = require(table, "sources", list, where)
    if not sources or not all(isinstance(x, int) and 0 <= x <= 0xFD for x in sources):
        raise InputError(f"{where}.sources", f"expected a list of source addresses, got {sources!r}")
    return StressProfile(target, tuple(sources))
