"""Vehicle profiles: TOML files naming a vehicle and every plant parameter, with the source of each."""

from __future__ import annotations

import itertools
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from emulator.plant.builtin.variables import BY_NAME, PARAMETER_NAMES
from fume_hil.errors import InputError, read_text


class ProfileError(ValueError):
    """A bad vehicle profile; the message is one line: `<file>: <field>: <what is wrong>`."""

    def __init__(self, file: str, field: str, problem: str) -> None:
        super().__init__(f"{file}: {field}: {problem}")


@dataclass(frozen=True)
class VehicleProfile:
    id: str
    name: str
    curb_mass_kg: float
    payload_max_kg: float
    plant_parameters: dict[str, float]
    """Every FumeTruck parameter; mass_kg is the curb mass until parameters_for() adds a payload."""
    sources: dict[str, str]
    """Plant parameter -> where its number came from."""
    bus_profile: str = ""
    """The bus profile its network has by default ("" means the one named like the vehicle)."""

    def __post_init__(self) -> None:
        if not self.bus_profile:
            object.__setattr__(self, "bus_profile", self.id)

    def parameters_for(self, payload_kg: float = 0.0) -> dict[str, float]:
        """Plant parameters with mass_kg = curb mass + `payload_kg`."""
        if not 0.0 <= payload_kg <= self.payload_max_kg:
            raise ValueError(
                f"{self.id}: payload {payload_kg:g} kg is outside [0, {self.payload_max_kg:g}] kg"
            )
        return {**self.plant_parameters, "mass_kg": self.curb_mass_kg + payload_kg}


def _number(file: str, field: str, value: Any) -> float:
    # bool is an int in Python, but `true` is not a number in a profile
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ProfileError(file, field, f"expected a finite number, got {value!r}")
    return float(value)


def _table(file: str, doc: dict[str, Any], key: str) -> dict[str, Any]:
    table = doc.get(key)
    if not isinstance(table, dict):
        raise ProfileError(file, f"[{key}]", "missing table")
    return table


def _text(file: str, field: str, value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ProfileError(file, field, f"expected a non-empty string, got {value!r}")
    return value


def _read(name_or_path: str) -> tuple[str, str]:
    """(file label for messages, TOML text) of a bare profile name or a path to a .toml file."""
    if "/" in name_or_path or name_or_path.endswith(".toml"):
        path = Path(name_or_path)
        try:
            return str(path), read_text(path, "vehicle profile")
        except InputError as err:
            raise ProfileError(str(path), "file", err.problem) from None
    resource = resources.files(__name__) / f"{name_or_path}.toml"
    if not resource.is_file():
        known = sorted(f.name[:-5] for f in resources.files(__name__).iterdir() if f.name.endswith(".toml"))
        raise ProfileError(
            f"{name_or_path}.toml",
            "file",
            f"no built-in vehicle profile {name_or_path!r} (known: {', '.join(known)})",
        )
    return f"{name_or_path}.toml", resource.read_text(encoding="utf-8")


def _ascending(parameters: dict[str, float], prefix: str) -> list[str]:
    return sorted((key for key in parameters if key.startswith(prefix)), key=lambda k: int(k[len(prefix) :]))


def _check_order(file: str, parameters: dict[str, float]) -> None:
    """What each field's own range cannot say: idle below governed speed (the other way round, the
    governor fuelled without bound), the full-load curve's speeds rising, the gears in use getting
    taller."""
    pairs = [("idle_rpm", "governed_rpm")]
    wot = _ascending(parameters, "wot_rpm_")
    pairs += list(itertools.pairwise(wot))
    for low, high in pairs:
        if not parameters[low] < parameters[high]:
            raise ProfileError(
                file, f"plant.{high}", f"{parameters[high]:g} is not above plant.{low} ({parameters[low]:g})"
            )
    gears = _ascending(parameters, "gear_ratio_")[: int(parameters["n_gears"])]  # the rest are unused
    for lower, higher in itertools.pairwise(gears):
        if not parameters[higher] < parameters[lower]:
            raise ProfileError(
                file,
                f"plant.{higher}",
                f"{parameters[higher]:g} is not below plant.{lower} ({parameters[lower]:g})",
            )


def load_vehicle(name_or_path: str) -> VehicleProfile:
    """Load a built-in profile by name (e.g. "lmtv") or any profile by path; raises ProfileError."""
    file, text = _read(name_or_path)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ProfileError(file, "toml", str(e)) from None

    vehicle = _table(file, doc, "vehicle")
    for key in ("id", "name", "curb_mass_kg", "payload_max_kg"):
        if key not in vehicle:
            raise ProfileError(file, f"vehicle.{key}", "missing")
    curb = _number(file, "vehicle.curb_mass_kg", vehicle["curb_mass_kg"])
    payload = _number(file, "vehicle.payload_max_kg", vehicle["payload_max_kg"])
    if curb <= 0:
        raise ProfileError(file, "vehicle.curb_mass_kg", f"must be positive, got {curb:g}")
    if payload < 0:
        raise ProfileError(file, "vehicle.payload_max_kg", f"must not be negative, got {payload:g}")

    plant = _table(file, doc, "plant")
    parameters: dict[str, float] = {}
    for key, value in plant.items():
        field = f"plant.{key}"
        if key not in PARAMETER_NAMES:
            raise ProfileError(file, field, "unknown plant parameter")
        x = _number(file, field, value)
        var = BY_NAME[key]
        if not var.min <= x <= var.max:
            raise ProfileError(file, field, f"{x:g} is outside [{var.min:g}, {var.max:g}]")
        parameters[key] = x
    for key in PARAMETER_NAMES:
        if key not in parameters:
            raise ProfileError(file, f"plant.{key}", "missing")
    _check_order(file, parameters)

    sources_table = _table(file, doc, "sources")
    sources = {key: _text(file, f"sources.{key}", value) for key, value in sources_table.items()}
    for key in sources:
        if key not in parameters:
            raise ProfileError(file, f"sources.{key}", "names no plant parameter")
    for key in PARAMETER_NAMES:
        if key not in sources:
            raise ProfileError(file, f"sources.{key}", "missing: say where the number came from")

    return VehicleProfile(
        id=_text(file, "vehicle.id", vehicle["id"]),
        name=_text(file, "vehicle.name", vehicle["name"]),
        curb_mass_kg=curb,
        payload_max_kg=payload,
        plant_parameters=parameters,
        sources=sources,
        bus_profile=_text(file, "vehicle.bus_profile", vehicle.get("bus_profile", vehicle["id"])),
    )
