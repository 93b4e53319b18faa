"""Checks for learned state read back from a checkpoint's JSON: plain finite numbers of the right shape.

Each raises ValueError saying what was expected; the checkpoint loader adds the file and the field.
:func:`optional_list` writes what :func:`optional_array` reads.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def finite_array(values: Any, shape: tuple[int | None, ...]) -> np.ndarray:
    """``values`` as a float array of ``shape`` (None: any length on that axis), every entry finite."""
    array = np.asarray(values, dtype=float)
    if array.size == 0 and shape[0] is None and None not in shape[1:]:
        return array.reshape((0, *shape[1:]))  # an empty list of rows
    wrong_shape = array.ndim != len(shape) or any(
        n is not None and n != m for n, m in zip(shape, array.shape, strict=True)
    )
    if wrong_shape or not np.all(np.isfinite(array)):
        raise ValueError(f"expected {_describe(shape)} finite numbers")
    return array


def optional_list(array: np.ndarray | None) -> list[Any] | None:
    return None if array is None else array.tolist()


def optional_array(values: Any, shape: tuple[int | None, ...]) -> np.ndarray | None:
    return None if values is None else finite_array(values, shape)


def finite_number(value: Any) -> float:
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"expected a finite number, not {value!r}")
    return number


def optional_number(value: Any) -> float | None:
    return None if value is None else finite_number(value)


def _describe(shape: tuple[int | None, ...]) -> str:
    return "(" + ", ".join("n" if n is None else str(n) for n in shape) + (",)" if len(shape) == 1 else ")")
