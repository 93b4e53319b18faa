"""Grade and mass together, from CAN alone (no accelerometer): a Kalman filter that learns each parameter
only from the samples that can teach it.

The last parameter of the mass filter's θ (see estimators/mass.py) is then w = g·sin α, a random walk
with regressor −1. Learning everything from every sample diverged: where the driver holds speed the
force follows the grade (F − R = m·w with a ≈ 0), so "a heavier truck" explains the force as well as the
road does, and on a nearly flat cruise nothing tells the two apart; 1/m wandered to zero (713 t on EPA
65 mph, then a null). So each sample has a :data:`Level`:

- ``GRADE``: the force is known (not braking or shifting, driveline locked): only w is corrected, with
  mass and road load held at their estimates;
- ``ROAD_LOAD``: a sample the mass filter accepts: w and the road-load terms;
- ``MASS``: an accepted sample at a force step, |F(t) − F(t − 0.5 s)| above :data:`EXCITATION_MPS2`
  times the prior mass (a pedal step; within half a second the grade barely changes, so the step's
  acceleration is the mass's): everything, 1/m included.

1/m is kept inside the installation's plausible range (curb mass to curb plus 1.5 rated payloads) and
its variance inside that range too, so a filter that cannot learn holds its last estimate, its interval
widens with the random walk up to the range, and mass is never null or infinite. Held updates use
Joseph's form, which keeps P the true covariance for any gain, the zeroed ones included.
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike

from fume_agent.estimators.mass import MEASUREMENT_VAR, SCALE, ParameterState


class Level(IntEnum):
    NONE = 0
    GRADE = 1
    ROAD_LOAD = 2
    MASS = 3


# Random-walk standard deviations per 0.1 s sample, scaled units: g·sin α wanders about 0.05 m/s² per √s
# (≈ 0.5 % grade per √s). 0.02 left the grade lagging on the hilly routes (ideal world, known mass: grade
# RMS 1.9 % on VECTO regional against 1.5 %); faster only adds noise on the flat ones.
JOINT_GRADE_DRIFT = np.array([2e-6, 0.0, 2e-6, 2e-6, 0.05 * math.sqrt(0.1)])
EXCITATION_LAG_SAMPLES = 5  # 0.5 s at 10 Hz
EXCITATION_MPS2 = 0.1  # force step per prior mass
# The 95 % interval of 1/m may reach this share of the smallest plausible 1/m: the mass's upper bound
# stays finite (at most twice the heaviest plausible mass).
MAX_INV_MASS_HALF_WIDTH = 0.5


def excited(
    t: ArrayLike,
    force_n: ArrayLike,
    valid: ArrayLike,
    prior_mass_kg: float,
    lag: int = EXCITATION_LAG_SAMPLES,
    period_s: float = 0.1,
) -> np.ndarray:
    """Per sample, whether it ends a force step: it and the sample ``lag`` before it both valid and
    ``lag`` periods apart, and the force changed by more than :data:`EXCITATION_MPS2` · ``prior_mass_kg``
    between them. A caller carries the previous batch's last ``lag`` samples over."""
    times = np.asarray(t, float)
    force = np.asarray(force_n, float)
    ok = np.asarray(valid, bool)
    step = np.zeros(force.shape, bool)
    if force.size > lag:
        change = np.abs(force[lag:] - force[:-lag])
        apart = np.abs(times[lag:] - times[:-lag] - lag * period_s) < 0.5 * period_s
        step[lag:] = ok[lag:] & ok[:-lag] & apart & (change > EXCITATION_MPS2 * prior_mass_kg)
    return step


def inv_mass_bounds(lightest_kg: float, heaviest_kg: float, gain: float = 1.0) -> tuple[float, float]:
    """The filter's first parameter (k/m, of the inertial mass) for the plausible mass range, scaled."""
    return gain / heaviest_kg / SCALE[0], gain / lightest_kg / SCALE[0]


def joint_grade_update(
    phi: ArrayLike,
    accel: ArrayLike,
    level: ArrayLike,
    state: ParameterState,
    drift: np.ndarray,
    bounds: tuple[float, float],
) -> tuple[np.ndarray, ParameterState]:
    """Run samples through the filter, each teaching the parameters its :class:`Level` allows; 1/m stays
    within ``bounds`` (scaled, from :func:`inv_mass_bounds`). Returns the physical θ track and the state."""
    phi_scaled = np.atleast_2d(np.asarray(phi, float)) * SCALE
    accel = np.atleast_1d(np.asarray(accel, float))
    level = np.atleast_1d(np.asarray(level, int))
    theta = state.theta.copy()
    theta[0] = min(max(theta[0], bounds[0]), bounds[1])
    p = state.covariance.copy()
    q = np.diag(np.asarray(drift, float) ** 2)
    noise_var, accepted, log_likelihood = state.noise_var, state.accepted, state.log_likelihood
    n = theta.size
    free_by_level = {
        Level.GRADE: np.arange(n) == n - 1,
        Level.ROAD_LOAD: np.arange(n) > 0,
        Level.MASS: np.ones(n, bool),
    }
    track = np.empty((len(accel), n))
    for i in range(len(accel)):
        p += q
        if level[i] > Level.NONE:
            free = free_by_level[Level(level[i])]
            x = np.where(free, phi_scaled[i], 0.0)
            # Held parameters enter at their estimates (their part of the prediction is x_held·θ_held).
            error = accel[i] - phi_scaled[i] @ theta
            px = p @ x
            innovation_var = MEASUREMENT_VAR + x @ px
            gain = np.where(free, px / innovation_var, 0.0)
            theta += gain * error
            keep = np.eye(n) - np.outer(gain, x)
            p = keep @ p @ keep.T + MEASUREMENT_VAR * np.outer(gain, gain)
            if level[i] >= Level.ROAD_LOAD:
                spread = innovation_var * max(noise_var / MEASUREMENT_VAR, 1.0)
                log_likelihood -= 0.5 * (error * error / spread + math.log(2 * math.pi * spread))
                noise_var += 0.01 * (error * error - noise_var)
                accepted += 1
        theta[0] = min(max(theta[0], bounds[0]), bounds[1])
        _bound_mass_variance(p, bounds[0], noise_var)
        track[i] = theta * SCALE
    return track, ParameterState(theta, p, noise_var, accepted, log_likelihood)


def _bound_mass_variance(p: np.ndarray, smallest_inv: float, noise_var: float) -> None:
    """Shrink 1/m's row and column of P so its 95 % interval (as physical() scales it) stays within
    :data:`MAX_INV_MASS_HALF_WIDTH` of the smallest plausible 1/m; scaling a row and its column keeps P
    positive definite."""
    noise_ratio = max(noise_var / MEASUREMENT_VAR, 1.0)
    limit = (MAX_INV_MASS_HALF_WIDTH * smallest_inv / 1.96) ** 2 / noise_ratio
    if p[0, 0] > limit:
        shrink = math.sqrt(limit / p[0, 0])
        p[0, :] *= shrink
        p[:, 0] *= shrink
