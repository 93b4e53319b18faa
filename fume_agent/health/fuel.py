"""Fuel-efficiency residual: the fuel rate (LFE1) against a fuel map learned while the engine was healthy.

The map is the fuel rate as a smooth function of engine speed n and the indicated torque's work share
T (EEC1 less EEC3 friction): fuel = a + b·ω + P·(c0 + c1·u + c2·u² + c3·l + c4·l²), P = T·ω the work
power, u the speed about mid-range and l = T in percent / 100, i.e. a brake-specific consumption
quadratic in speed and load times the power, fitted by least squares over the first minutes of work.
That fit only holds where it was learned, so each bin of speed × torque then learns its own factor on
it from the first samples that land in it, and is judged from then on: a bin first reached on the
motorway an hour later is learned then. Worn injectors burn more fuel for the same indicated work; the
residual is the relative excess, in percent. Friction wear does not show here (more indicated torque,
and fuel for it, at the same map), which is what tells the two apart.
"""

from __future__ import annotations

import math

import numpy as np

BIN_RPM = 200.0
BIN_TORQUE_PCT = 10.0
BIN_SAMPLES = 100  # LFE1 at 10 Hz: ten seconds in a bin teach its factor


class FuelMap:
    def __init__(self) -> None:
        self._ata = np.zeros((7, 7))
        self._aty = np.zeros(7)
        self.samples = 0
        self._beta: np.ndarray | None = None
        self._bins: dict[tuple[int, int], list[float]] = {}  # bin -> [samples, sum of measured/fitted]

    @staticmethod
    def _features(rpm: float, work_pct: float) -> np.ndarray:
        omega = rpm * (2 * math.pi / 60) / 100.0
        load = work_pct / 100.0
        u = (rpm - 1500.0) / 1000.0
        power = omega * load
        return np.array([1.0, omega, power, power * u, power * u * u, power * load, power * load * load])

    @property
    def fitted(self) -> bool:
        return self._beta is not None

    def learn(self, rpm: float, work_pct: float, fuel_lph: float) -> None:
        phi = self._features(rpm, work_pct)
        self._ata += np.outer(phi, phi)
        self._aty += phi * fuel_lph
        self.samples += 1

    def fit(self) -> None:
        self._beta = np.linalg.lstsq(self._ata, self._aty, rcond=None)[0]

    def predict(self, rpm: float, work_pct: float) -> float:
        """The fitted map, before any bin's factor."""
        assert self._beta is not None
        return float(self._features(rpm, work_pct) @ self._beta)

    def residual_pct(self, rpm: float, work_pct: float, fuel_lph: float) -> float | None:
        """Relative excess over the learned map, or None while this bin is still learning its factor."""
        fitted = self.predict(rpm, work_pct)
        if fitted <= 0:
            return None
        ratio = fuel_lph / fitted
        learned = self._bins.setdefault((int(rpm // BIN_RPM), int(work_pct // BIN_TORQUE_PCT)), [0, 0.0])
        if learned[0] < BIN_SAMPLES:
            learned[0] += 1
            learned[1] += ratio
            return None
        return 100.0 * (ratio * learned[0] / learned[1] - 1.0)
