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
from typing import Any

import numpy as np

from fume_agent.state_json import finite_array, optional_array, optional_list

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

    def to_json(self) -> dict[str, Any]:
        return {
            "normal": self._ata.tolist(),
            "moment": self._aty.tolist(),
            "samples": self.samples,
            "beta": optional_list(self._beta),
            "bins": [
                [rpm_bin, torque_bin, *learned] for (rpm_bin, torque_bin), learned in self._bins.items()
            ],
        }

    @classmethod
    def from_json(cls, body: dict[str, Any]) -> FuelMap:
        """The map :meth:`to_json` wrote; ValueError when it is not one."""
        fuel_map = cls()
        fuel_map._ata = finite_array(body["normal"], (7, 7))
        fuel_map._aty = finite_array(body["moment"], (7,))
        fuel_map.samples = int(body["samples"])
        fuel_map._beta = optional_array(body["beta"], (7,))
        for rpm_bin, torque_bin, count, total in finite_array(body["bins"], (None, 4)).tolist():
            if count < 0 or count > BIN_SAMPLES or (count == BIN_SAMPLES and total <= 0):
                raise ValueError("a bin's factor is out of range")
            fuel_map._bins[(int(rpm_bin), int(torque_bin))] = [count, total]
        return fuel_map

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
