"""Coolant and oil residuals: oil pressure against a learned pump law, coolant against its regulated level.

Oil pressure: a gear pump's delivery pressure rises as a power of engine speed and with the oil's
viscosity, which falls exponentially with temperature, so log p is close to linear in log n and in
the oil temperature: fitted by least squares while the engine
is healthy, away from the relief valve (the highest pressures seen are left out). A worn pump leaks
internally and delivers a share of that; the residual is the relative shortfall, in percent.

Coolant: once warm, the thermostat and then the fan clutch hold the coolant in a band: a wax
thermostat regulates proportionally, so the coolant sits near its opening temperature at light load
and climbs toward full opening (and the fan's engagement) as the load rises. The residual is the
coolant temperature in kelvin, judged upward from the top of that band (a thermostat stuck closed or a
clogged radiator runs past it) and downward from its bottom, the thermostat's start-to-open (stuck
open, it falls below that at speed; a healthy one only dips toward it on a long unfuelled descent).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fume_agent.state_json import finite_array, optional_array, optional_list, optional_number

OIL_FIT_SAMPLES = 600  # EFL/P1 comes at 2 Hz: five minutes of running
# The law is trusted this far beyond the oil temperatures it was fitted on (linear in temperature, so
# it extrapolates gently; a stuck thermostat heats the oil as well as the coolant).
OIL_EXTRAPOLATION_K = 15.0
# The coolant is watched from the first time it reaches this (a thermostat stuck open may keep it below
# from then on); before, the thermostat is closed by design (warm-up).
WARM_COOLANT_C = 75.0


class OilPressureLaw:
    def __init__(self) -> None:
        self._rows: list[tuple[float, float, float]] = []
        self._beta: np.ndarray | None = None
        self._oil_range: tuple[float, float] = (0.0, 0.0)
        self._relief_kpa = math.inf

    @property
    def fitted(self) -> bool:
        return self._beta is not None

    def to_json(self) -> dict[str, Any]:
        return {
            "rows": [list(row) for row in self._rows],
            "beta": optional_list(self._beta),
            "oil_range_c": list(self._oil_range),
            "relief_kpa": None if math.isinf(self._relief_kpa) else self._relief_kpa,
        }

    @classmethod
    def from_json(cls, body: dict[str, Any]) -> OilPressureLaw:
        """The law :meth:`to_json` wrote; ValueError when it is not one."""
        law = cls()
        rows = finite_array(body["rows"], (None, 3))
        if np.any(rows[:, 0] <= 0) or np.any(rows[:, 2] <= 0):
            raise ValueError("rows need a positive engine speed and pressure")
        law._rows = [(rpm, oil, pressure) for rpm, oil, pressure in rows.tolist()]
        law._beta = optional_array(body["beta"], (3,))
        low, high = finite_array(body["oil_range_c"], (2,)).tolist()
        law._oil_range = (low, high)
        relief = optional_number(body["relief_kpa"])
        law._relief_kpa = math.inf if relief is None else relief
        return law

    @staticmethod
    def _features(rpm: float, oil_c: float) -> np.ndarray:
        return np.array([1.0, math.log(rpm), (oil_c - 90.0) / 10.0])

    def learn(self, rpm: float, oil_c: float, pressure_kpa: float) -> None:
        self._rows.append((rpm, oil_c, pressure_kpa))
        if len(self._rows) >= OIL_FIT_SAMPLES:
            self._fit()

    def _fit(self) -> None:
        rpm, oil, pressure = (np.array(column) for column in zip(*self._rows, strict=True))
        # The relief valve caps the top: fit below the highest pressures seen.
        self._relief_kpa = float(np.percentile(pressure, 98))
        keep = pressure < self._relief_kpa
        a = np.array([self._features(r, o) for r, o in zip(rpm[keep], oil[keep], strict=True)])
        self._beta = np.linalg.lstsq(a, np.log(pressure[keep]), rcond=None)[0]
        self._oil_range = (float(oil.min()) - OIL_EXTRAPOLATION_K, float(oil.max()) + OIL_EXTRAPOLATION_K)
        self._rows.clear()

    def residual_pct(self, rpm: float, oil_c: float, pressure_kpa: float) -> float | None:
        """Relative excess of the measured pressure over the learned law, or None outside its range."""
        assert self._beta is not None
        if not self._oil_range[0] <= oil_c <= self._oil_range[1]:
            return None
        predicted = math.exp(float(self._features(rpm, oil_c) @ self._beta))
        if predicted >= self._relief_kpa:
            return None
        return 100.0 * (pressure_kpa / predicted - 1.0)
