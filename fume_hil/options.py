"""Numeric command-line options that are refused at parse time when they are no number for their job.

``type=`` callables for argparse: ``number(...)`` and ``integer(...)`` accept a finite value within the
given bounds and raise argparse.ArgumentTypeError otherwise, so that ``--prior-mass-kg nan`` or
``--seed -1`` end in one line naming the option (fume_hil.cli) instead of NaN estimates, a crash deep in
the run, or an error that blames another option.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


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
