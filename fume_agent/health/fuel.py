"""Fuel-efficiency residual: the fuel rate (LFE1) against a fuel map learned while the engine was healthy.

The map is the fuel rate as a function of engine speed and indicated torque (EEC1), piecewise bilinear
on a fixed grid and fitted by least squares: a bilinear cell holds the product n·T (power) exactly, so
with a brake-specific consumption that varies slowly over the map the fit is good to a fraction of a
percent, without assuming any engine's map. Worn injectors burn more fuel for the same indicated
work; the residual is the relative excess, in percent. Friction wear does not show here (more
indicated torque, and fuel for it, at the same map), which is what tells the two apart.
"""

from __future__ import annotations

import numpy as np

RPM_KNOTS = np.arange(400.0, 3001.0, 200.0)
TORQUE_KNOTS = np.arange(0.0, 126.0, 10.0)  # percent of reference torque
MIN_KNOT_WEIGHT = 10.0  # samples' worth of weight a knot needs before the map is trusted there
RIDGE = 1e-6  # relative to the normal matrix's mean diagonal: keeps unvisited knots solvable at 0


def _tents(knots: np.ndarray, x: float) -> tuple[int, float]:
    """Lower knot index and the weight of the upper knot (0..1), clamped to the grid."""
    i = int(np.clip(np.searchsorted(knots, x) - 1, 0, len(knots) - 2))
    w = float(np.clip((x - knots[i]) / (knots[i + 1] - knots[i]), 0.0, 1.0))
    return i, w


class FuelMap:
    def __init__(self) -> None:
        n = len(RPM_KNOTS) * len(TORQUE_KNOTS)
        self._ata = np.zeros((n, n))
        self._aty = np.zeros(n)
        self._weight = np.zeros(n)
        self.samples = 0
        self._beta: np.ndarray | None = None
        self._trusted: np.ndarray | None = None

    def _basis(self, rpm: float, torque_pct: float) -> tuple[np.ndarray, np.ndarray]:
        i, wi = _tents(RPM_KNOTS, rpm)
        j, wj = _tents(TORQUE_KNOTS, torque_pct)
        m = len(TORQUE_KNOTS)
        index = np.array([i * m + j, i * m + j + 1, (i + 1) * m + j, (i + 1) * m + j + 1])
        weight = np.array([(1 - wi) * (1 - wj), (1 - wi) * wj, wi * (1 - wj), wi * wj])
        return index, weight

    @property
    def fitted(self) -> bool:
        return self._beta is not None

    def learn(self, rpm: float, torque_pct: float, fuel_lph: float) -> None:
        index, weight = self._basis(rpm, torque_pct)
        self._ata[np.ix_(index, index)] += np.outer(weight, weight)
        self._aty[index] += weight * fuel_lph
        self._weight[index] += weight
        self.samples += 1

    def fit(self) -> None:
        ridge = RIDGE * max(float(np.mean(np.diag(self._ata))), 1e-12)
        self._beta = np.linalg.solve(self._ata + ridge * np.eye(len(self._aty)), self._aty)
        self._trusted = self._weight >= MIN_KNOT_WEIGHT

    def predict(self, rpm: float, torque_pct: float) -> float | None:
        """The healthy engine's fuel rate here, or None where the map was not learned."""
        assert self._beta is not None and self._trusted is not None
        index, weight = self._basis(rpm, torque_pct)
        if not all(self._trusted[i] for i, w in zip(index, weight, strict=True) if w > 1e-3):
            return None
        return float(weight @ self._beta[index])


def fuel_residual_pct(measured_lph: float, predicted_lph: float) -> float:
    return 100.0 * (measured_lph / predicted_lph - 1.0)
