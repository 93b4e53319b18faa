"""Calibration files: what a drive at known mass learned about one truck (``fume-agent run|replay
--calibration-mass-kg KG --calibration-out FILE``), read back by later drives (``--calibration FILE``).

From driving alone the force balance identifies only k/m, k the gain between the tractive force the
agent computes from spec sheets and the true one (the engine's torque report, the driveline's losses,
the tyres' rolling radius). A drive at known mass measures k, and the rolling resistance with it; later
drives of the same truck then read their mass from k/m with k's uncertainty instead of the installation's.
The file is JSON (numbers only), written atomically like a checkpoint.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from fume_agent.shared_types import Calibration
from fume_hil.atomic import write_text
from fume_hil.errors import InputError, read_json

FORMAT = "fume-agent-calibration"
VERSION = 1
# What a calibration may say and still describe a truck (outside: a drive that learned nothing sensible).
PLAUSIBLE = {
    "tractive_gain": (0.5, 2.0),
    "tractive_gain_sigma": (0.0, 0.5),
    "crr": (0.0, 0.05),
    "crr_sigma": (0.0, 0.05),
    "mass_kg": (500.0, 100_000.0),
    "valid_excitation_s": (0.0, math.inf),
}


def to_json(calibration: Calibration, vehicle: str) -> dict[str, Any]:
    return {
        "format": FORMAT,
        "version": VERSION,
        "vehicle": vehicle,
        **{name: getattr(calibration, name) for name in PLAUSIBLE},
    }


def from_json(body: Any, vehicle: str, where: str) -> Calibration:
    """The calibration in ``body``; InputError naming ``where`` and the field when it is not one for this
    vehicle."""
    if not isinstance(body, dict) or body.get("format") != FORMAT:
        raise InputError(where, f"not a {FORMAT} file")
    if body.get("version") != VERSION:
        raise InputError(where, f"version {body.get('version')!r}, this agent reads version {VERSION}")
    if body.get("vehicle") != vehicle:
        raise InputError(where, f"vehicle: calibration is for {body.get('vehicle')!r}, not {vehicle!r}")
    values = {}
    for name, (low, high) in PLAUSIBLE.items():
        value = body.get(name)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise InputError(f"{where}: {name}", f"expected a finite number, got {value!r}")
        if not low <= value <= high:
            raise InputError(f"{where}: {name}", f"{value:g} is outside the plausible {low:g}..{high:g}")
        values[name] = float(value)
    return Calibration(**values)


def load(path: Path, vehicle: str) -> Calibration:
    return from_json(read_json(path, "calibration"), vehicle, str(path))


def save(path: Path, calibration: Calibration, vehicle: str) -> None:
    write_text(path, json.dumps(to_json(calibration, vehicle), indent=1) + "\n")
