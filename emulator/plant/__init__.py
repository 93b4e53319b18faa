"""Vehicle plants behind one seam (Plant), opened from a spec string like python-can opens buses.

Specs: "builtin" (the project's FumeTruck FMU, built and cached on first use),
"fmu:/path/to/model.fmu" (any FMI 2.0 co-simulation FMU, bound by identical variable names) and
"mapping:/path/to/model.toml" (a third-party FMU bound by a mapping file, see emulator.plant.mapping).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from emulator.plant.base import Plant
from emulator.plant.fmu import PLANT_INPUTS, FmuPlant, VariableMapping

__all__ = ["BACKENDS", "PLANT_INPUTS", "FmuPlant", "Plant", "VariableMapping", "open_plant"]


def _open_builtin(arg: str) -> Plant:
    if arg:
        raise ValueError(f"plant spec 'builtin' takes no argument, got 'builtin:{arg}'")
    from emulator.plant.builtin.build import build_fmu  # builds only when the builtin plant is asked for

    return FmuPlant(build_fmu())


def _open_fmu(arg: str) -> Plant:
    if not arg:
        raise ValueError("plant spec 'fmu:' needs a path, e.g. 'fmu:/path/to/model.fmu'")
    path = Path(arg).expanduser()
    if not path.is_file():
        raise ValueError(f"plant spec 'fmu:{arg}': no such file")
    return FmuPlant(path)


def _open_mapped(arg: str) -> Plant:
    if not arg:
        raise ValueError("plant spec 'mapping:' needs a mapping file, e.g. 'mapping:/path/to/truck.toml'")
    from emulator.plant.mapping import load_mapping

    fmu, mapping = load_mapping(Path(arg).expanduser())
    return FmuPlant(fmu, mapping)


BACKENDS: dict[str, Callable[[str], Plant]] = {
    "builtin": _open_builtin,
    "fmu": _open_fmu,
    "mapping": _open_mapped,
}
"""Spec scheme -> opener taking the text after the first ':'."""


def open_plant(spec: str = "builtin") -> Plant:
    scheme, _, arg = spec.partition(":")
    opener = BACKENDS.get(scheme)
    if opener is None:
        raise ValueError(f"unknown plant spec {spec!r}: expected 'builtin', 'fmu:<path>' or 'mapping:<path>'")
    return opener(arg)
