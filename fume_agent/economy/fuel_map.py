"""A fuel map learned from the bus: fuel rate (LFE1) against engine speed and net torque.

The map is a Willans-type surface, fuel = a(n) + b(n)·P + c(n)·P², with a, b quadratic and c linear
in engine speed n and P the net brake power: at a fixed speed a diesel's fuel rate is close to a line
in power whose offset (friction, idle) and slope (inverse efficiency) drift with speed. It is fitted by
least squares on accumulated normal equations, with a weak prior toward a generic diesel so the map is
usable before the data span the engine's range. Functions take and return arrays and an explicit state,
in the scipy.signal style, so a caller batches samples as it likes and the fit is reproducible.

A coarse count of samples per (speed, torque) cell says where the map has seen data: a map is only as
good as its coverage, and advice must not rest on an extrapolated corner.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

RPM_SCALE = 1000.0
POWER_SCALE_KW = 100.0
N_FEATURES = 8
# Prior: 1 L/h at zero power and 0.25 L/kWh (about 210 g/kWh of diesel), as if seen PRIOR_WEIGHT times.
PRIOR_THETA = np.array([1.0, 0.0, 0.0, 0.25 * POWER_SCALE_KW, 0.0, 0.0, 0.0, 0.0])
PRIOR_WEIGHT = 5.0
RPM_BIN = 100.0
RPM_BINS = 40  # 0..4000 rpm
TORQUE_BIN_PCT = 10.0
TORQUE_BINS = 13  # 0..130 % of reference torque
MIN_CELL_SAMPLES = 20  # in a cell and its neighbours, for the map to count as seen there


class FuelMapState(NamedTuple):
    information: np.ndarray  # Σ φφᵀ plus the prior
    moment: np.ndarray  # Σ φ·fuel plus the prior
    theta: np.ndarray  # the fit, L/h on the features
    counts: np.ndarray  # samples per (rpm bin, torque bin)
    nearby: np.ndarray  # samples in each cell and its eight neighbours
    reference_torque_nm: float
    samples: int


def fuel_map_init(reference_torque_nm: float) -> FuelMapState:
    information = PRIOR_WEIGHT * np.eye(N_FEATURES)
    moment = information @ PRIOR_THETA
    counts = np.zeros((RPM_BINS, TORQUE_BINS), dtype=np.int64)
    return FuelMapState(information, moment, PRIOR_THETA.copy(), counts, counts, reference_torque_nm, 0)


def _features(rpm: np.ndarray, torque_nm: np.ndarray) -> np.ndarray:
    x = rpm / RPM_SCALE
    p = torque_nm * rpm * (np.pi / 30.0) / 1000.0 / POWER_SCALE_KW
    one = np.ones_like(x)
    return np.stack([one, x, x * x, p, p * x, p * x * x, p * p, p * p * x], axis=-1)


def _cells(state: FuelMapState, rpm: np.ndarray, torque_nm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    i = np.clip((rpm / RPM_BIN).astype(int), 0, RPM_BINS - 1)
    pct = 100.0 * torque_nm / state.reference_torque_nm
    j = np.clip((pct / TORQUE_BIN_PCT).astype(int), 0, TORQUE_BINS - 1)
    return i, j


def fuel_map_update(
    state: FuelMapState, rpm: np.ndarray, torque_nm: np.ndarray, fuel_lph: np.ndarray
) -> FuelMapState:
    """Fold in samples of (engine speed, net brake torque, fuel rate); only fuelled ones (positive
    torque: on overrun the injectors are off and the map has nothing to say) with finite values."""
    rpm, torque_nm, fuel_lph = (np.asarray(a, dtype=float) for a in (rpm, torque_nm, fuel_lph))
    keep = np.isfinite(rpm) & np.isfinite(torque_nm) & np.isfinite(fuel_lph) & (torque_nm > 0) & (rpm > 0)
    if not keep.any():
        return state
    rpm, torque_nm, fuel_lph = rpm[keep], torque_nm[keep], fuel_lph[keep]
    phi = _features(rpm, torque_nm)
    information = state.information + phi.T @ phi
    moment = state.moment + phi.T @ fuel_lph
    counts = state.counts.copy()
    np.add.at(counts, _cells(state, rpm, torque_nm), 1)
    theta = np.linalg.solve(information, moment)
    padded = np.pad(counts, 1)
    nearby = sum(
        padded[1 + di : 1 + di + RPM_BINS, 1 + dj : 1 + dj + TORQUE_BINS]
        for di in (-1, 0, 1)
        for dj in (-1, 0, 1)
    )
    return FuelMapState(
        information, moment, theta, counts, nearby, state.reference_torque_nm, state.samples + len(rpm)
    )


def fuel_map_rate(state: FuelMapState, rpm: np.ndarray, torque_nm: np.ndarray) -> np.ndarray:
    """Fuel rate (L/h) the map predicts; never below zero."""
    rpm, torque_nm = np.broadcast_arrays(np.asarray(rpm, dtype=float), np.asarray(torque_nm, dtype=float))
    return np.maximum(_features(rpm, torque_nm) @ state.theta, 0.0)


def fuel_map_seen(state: FuelMapState, rpm: np.ndarray, torque_nm: np.ndarray) -> np.ndarray:
    """Whether the map has seen enough samples around each point to be trusted there."""
    rpm, torque_nm = np.broadcast_arrays(np.asarray(rpm, dtype=float), np.asarray(torque_nm, dtype=float))
    i, j = _cells(state, rpm, torque_nm)
    return state.nearby[i, j] >= MIN_CELL_SAMPLES


def specific_consumption(state: FuelMapState, rpm: np.ndarray, torque_nm: np.ndarray) -> np.ndarray:
    """Volume-specific fuel consumption, L/kWh (a BSFC divided by the fuel's density); NaN at no power."""
    rpm, torque_nm = np.broadcast_arrays(np.asarray(rpm, dtype=float), np.asarray(torque_nm, dtype=float))
    power_kw = torque_nm * rpm * (np.pi / 30.0) / 1000.0
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(power_kw > 0, fuel_map_rate(state, rpm, torque_nm) / power_kw, np.nan)
