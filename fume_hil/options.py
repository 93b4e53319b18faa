"""Command-line option values refused at parse time when they cannot do their job.

``type=`` callables for argparse: ``number(...)`` and ``integer(...)`` accept a finite value within the
given bounds, ``output_file`` a path a file can be written to; each raises argparse.ArgumentTypeError
otherwise, so that ``--prior-mass-kg nan``, ``--seed -1`` or ``--record missing/x.blf`` end in one line
naming the option (fume_hil.cli) instead of NaN estimates, a crash deep in the run (after it has run), or
an error that blames another option.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from pathlib import Path


def number(
    low: float | None = None, high: float | None = None, *, above: float | None = None
) -> Callable[[str], float]:
    """A finite float, at least ``low`` and at most ``high``, and greater than ``above`` (each optional)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text} is not a finite number")
        _check(value, text, low, high, above)
        return value

    return parse


def integer(low: int | None = None, high: int | None = None) -> Callable[[str], int]:
    """An integer (decimal, or 0x... hexadecimal) from ``low`` to ``high`` (each optional)."""

    def parse(text: str) -> int:
        try:
            value = int(text, 0)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
        _check(value, text, low, high, None)
        return value

    return parse


def _check(value: float, text: str, low: float | None, high: float | None, above: float | None) -> None:
    if above is not None and not value > above:
        raise argparse.ArgumentTypeError(f"{text} is not above {above:g}")
    if low is not None and high is not None and not low <= value <= high:
        raise argparse.ArgumentTypeError(f"{text} is outside {low:g}..{high:g}")
    if low is not None and value < low:
        raise argparse.ArgumentTypeError(f"{text} is below {low:g}")
    if high is not None and value > high:
        raise argparse.ArgumentTypeError(f"{text} is above {high:g}")


def output_file(text: str) -> Path:
    """A file to write: not a directory, in a folder that exists and may be written to (checked now, so
    a run does not find out at its end, when it renames its temporary file into place)."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a directory, not a file")
    folder = path.parent
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"no folder {str(folder)!r} to write {path.name} into")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"folder {str(folder)!r} is not writable")
    return path
