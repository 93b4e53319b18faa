"""The project's own J1939 database and per-vehicle bus profiles, read as package data.

``fume_j1939.dbc`` was written from the project's public J1939 fact sheet (never from the SAE Digital
Annex). A bus profile (``<vehicle>.toml``) says which ECUs are on the bus, what each sends and how
often, and how noisy each sensor is.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

import cantools

from fume_hil.errors import InputError

DBC_NAME = "fume_j1939.dbc"


def dbc_text() -> str:
    return resources.files(__name__).joinpath(DBC_NAME).read_text(encoding="utf-8")


@cache
def load_database() -> cantools.database.Database:
    return cantools.database.load_string(dbc_text(), database_format="dbc")


@dataclass(frozen=True)
class EcuProfile:
    name: str
    address: int
    function: int
    identity: int


@dataclass(frozen=True)
class MessageProfile:
    name: str
    ecu: str
    period_s: float
    priority: int


@dataclass(frozen=True)
class SensorProfile:
    noise_sigma: float = 0.0


@dataclass(frozen=True)
class BusProfile:
    source: str
    bitrate: int
    ecus: dict[str, EcuProfile]
    messages: dict[str, MessageProfile]
    sensors: dict[str, SensorProfile] = field(default_factory=dict)


def _read(name_or_path: str) -> tuple[str, dict[str, Any]]:
    path = Path(name_or_path)
    if path.suffix == ".toml":
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as err:
            raise InputError(str(path), f"cannot read bus profile ({err.strerror})") from None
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


def _require(table: dict[str, Any], key: str, kind: type, where: str) -> Any:
    if key not in table:
        raise InputError(where, f"missing field {key!r}")
    value = table[key]
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind) or isinstance(value, bool):
        raise InputError(f"{where}.{key}", f"expected {kind.__name__}, got {value!r}")
    return value


def load_bus_profile(name_or_path: str) -> BusProfile:
    """Load and check a bus profile; every problem is one :class:`InputError` line naming the field."""
    source, raw = _read(name_or_path)
    database = load_database()
    known_messages = {message.name for message in database.messages}
    bus = raw.get("bus", {})
    bitrate = _require(bus, "bitrate", int, f"{source}: bus")
    if bitrate not in (250_000, 500_000):
        raise InputError(f"{source}: bus.bitrate", f"{bitrate} is not a J1939 rate (250000 or 500000)")
    ecus = {}
    for name, table in raw.get("ecus", {}).items():
        where = f"{source}: ecus.{name}"
        address = _require(table, "address", int, where)
        if not 0 <= address <= 0xFD:
            raise InputError(f"{where}.address", f"{address} is not a claimable address (0..253)")
        ecus[name] = EcuProfile(
            name, address, _require(table, "function", int, where), _require(table, "identity", int, where)
        )
    messages = {}
    for name, table in raw.get("messages", {}).items():
        where = f"{source}: messages.{name}"
        if name not in known_messages:
            raise InputError(where, f"no message {name!r} in {DBC_NAME}")
        ecu = _require(table, "ecu", str, where)
        if ecu not in ecus:
            raise InputError(f"{where}.ecu", f"no ECU {ecu!r} in this profile")
        period_ms = _require(table, "period_ms", int, where)
        if period_ms <= 0 or period_ms % 10:
            raise InputError(f"{where}.period_ms", f"{period_ms} is not a positive multiple of 10 ms")
        priority = _require(table, "priority", int, where)
        if not 0 <= priority <= 7:
            raise InputError(f"{where}.priority", f"{priority} is outside 0..7")
        messages[name] = MessageProfile(name, ecu, period_ms / 1000.0, priority)
    signals = {signal.name for message in database.messages for signal in message.signals}
    sensors = {}
    for name, table in raw.get("sensors", {}).items():
        where = f"{source}: sensors.{name}"
        if name not in signals:
            raise InputError(where, f"no signal {name!r} in {DBC_NAME}")
        sigma = _require(table, "noise_sigma", float, where)
        if sigma < 0:
            raise InputError(f"{where}.noise_sigma", f"{sigma} is negative")
        sensors[name] = SensorProfile(sigma)
    if not messages:
        raise InputError(source, "no [messages] defined")
    return BusProfile(source, bitrate, ecus, messages, sensors)
