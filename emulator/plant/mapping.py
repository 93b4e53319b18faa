"""Mapping files: bind a third-party FMU (Simulink, Modelica, pythonfmu, ...) to the plant seam.

A TOML file names the FMU and says which of its variables play each part::

    fmu = "truck.fmu"              # relative to the mapping file
    [inputs]                       # every plant input: accel_pedal, brake_pedal, grade (0..1, 0..1, rise/run)
    accel_pedal = "throttle"
    [outputs]                      # every output the emulator needs: an FMU variable, or a number
    speed_mps = "v"                #   for what the model does not compute (e.g. lockup_engaged = 1.0)
    [parameters]                   # vehicle-profile parameters the FMU takes, by its own names
    mass_kg = "m"

An engine model for ``fume-engine`` maps one more input, ``load_torque_nm`` (the dynamometer's torque on
its crankshaft, N·m), and the engine outputs its ECU reports (engine_speed_rpm, engine_torque_nm,
indicated_torque_pct, friction_torque_pct, fuel_rate_lph, ...).

Errors name the file and the table or key, in one line.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

from emulator.plant.fmu import PLANT_INPUTS, VariableMapping
from fume_hil.errors import InputError, read_text

# What the emulation loop, the driver model and the virtual ECUs read from any plant. Thermal
# states and the like are optional: an ECU sends "not available" for what the plant lacks.
REQUIRED_OUTPUTS = (
    "speed_mps", "accel_mps2", "distance_m", "engine_speed_rpm", "turbine_speed_rpm", "engine_torque_nm",
    "indicated_torque_pct", "friction_torque_pct", "driver_demand_pct", "max_available_pct", "gear",
    "gear_ratio", "shift_in_progress", "lockup_engaged", "wheel_force_n", "c1_n", "c2_n_per_mps_out",
    "c3_n_per_mps2", "fuel_rate_lph", "fuel_used_l",
)  # fmt: skip


def load_mapping(path: Path) -> tuple[Path, VariableMapping]:
    """The FMU a mapping file names and the mapping itself, checked for completeness."""
    try:
        doc = tomllib.loads(read_text(path, "mapping file"))
    except tomllib.TOMLDecodeError as err:
        raise InputError(str(path), f"not valid TOML ({err})") from None
    unknown = set(doc) - {"fmu", "inputs", "outputs", "parameters"}
    if unknown:
        raise InputError(f"{path}", f"unknown key(s) {', '.join(sorted(unknown))}")
    if not isinstance(doc.get("fmu"), str):
        raise InputError(f"{path}: fmu", "missing, or not a path string")
    fmu = (path.parent / doc["fmu"]).resolve()
    if not fmu.is_file():
        raise InputError(f"{path}: fmu", f"{fmu} does not exist")
    inputs = _names(path, doc, "inputs")
    missing = [name for name in PLANT_INPUTS if name not in inputs]
    if missing:
        raise InputError(f"{path}: inputs", f"missing {', '.join(missing)}")
    outputs: dict[str, str | float] = {}
    for key, value in doc.get("outputs", {}).items():
        number = isinstance(value, int | float) and not isinstance(value, bool)
        if not (isinstance(value, str) or (number and math.isfinite(value))):
            raise InputError(
                f"{path}: outputs.{key}", f"expected an FMU variable name or a number, got {value!r}"
            )
        outputs[key] = value
    missing = [name for name in REQUIRED_OUTPUTS if name not in outputs]
    if missing:
        raise InputError(f"{path}: outputs", f"missing {', '.join(missing)}")
    return fmu, VariableMapping(inputs, outputs, _names(path, doc, "parameters"))


def _names(path: Path, doc: dict, table: str) -> dict[str, str]:
    entries = doc.get(table, {})
    if not isinstance(entries, dict):
        raise InputError(f"{path}: {table}", "must be a table")
    for key, value in entries.items():
        if not isinstance(value, str):
            raise InputError(f"{path}: {table}.{key}", f"expected an FMU variable name, got {value!r}")
    return dict(entries)
