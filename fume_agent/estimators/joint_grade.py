"""Grade and mass together, from CAN alone (no accelerometer): a Kalman filter that learns each parameter
only from the samples that can teach it.

The last parameter of the mass filter's θ (see estimators/mass.py) is then w = g·sin α, a random walk
with regressor −1. Learning everything from every sample diverged: where the driver holds speed the
force follows the grade (F − R = m·w with a ≈ 0), so "a heavier truck" explains the force as well as the
road does, and on a nearly flat cruise nothing tells the two apart; 1/m wandered to zero (713 t on EPA
65 mph, then a null). So each sample has a :data:`Level`, and mass is learned apart from them:

- ``GRADE``: the force is known (not braking or shifting, driveline locked): only w is corrected, with
  mass and road load held at their estimates;
- ``ROAD_LOAD``: a sample the mass filter accepts: w and the road-load terms;
- a force step (:func:`force_steps`): between two samples :data:`STEP_LAG_SAMPLES` apart, the force known
  throughout and changed by more than :data:`EXCITATION_MPS2` times the prior mass, the difference of
  the two balances, Δa = (k/m)·ΔF − (C2/m)·Δv − (C3/m)·Δv² − Δw, corrects 1/m alone. C1 and a grade that
  barely changes in a second cancel, and so does any constant error in the force (accessories, a torque
  offset). Letting every parameter learn at a step sample instead barely moved the mass: the grade
  samples before it had already put the step's acceleration into w.

1/m is kept inside the installation's plausible range (curb mass to curb plus 1.5 rated payloads) and
its variance inside that range too, so a filter that cannot learn holds its last estimate, its interval
widens with the random walk up to the range, and mass is never null or infinite. Updates use Joseph's
form with the whole regressor, which keeps P the covariance of these partial gains: the error of a held
mass, passed on to w, stays in P (with the zeroed regressor it left the previous filter's mass interval
at ±10 % where it had learned nothing, 18 % off the truth).

Known bias [U]: the response gate prefers steps whose derivative error raised Δa; with the LMTV's
noisier derivative (0.06 m/s² RMS on lmtv_legacy, 0.02 on the tractor) its mass came out 2-11 % light.
A calibration drive, biased the same way, takes it into k.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from fume_agent.estimators.mass import MEASUREMENT_VAR, SCALE, ParameterState


class Level(IntEnum):
    NONE = 0
    GRADE = 1
    ROAD_LOAD = 2


# Random-walk standard deviations per 0.1 s sample, scaled units: g·sin α wanders about 0.05 m/s² per √s
# (≈ 0.5 % grade per √s). 0.02 left the grade lagging on the hilly routes (ideal world, known mass: grade
# RMS 1.9 % on VECTO regional against 1.5 %); faster only adds noise on the flat ones.
JOINT_GRADE_DRIFT = np.array([2e-6, 0.0, 2e-6, 2e-6, 0.05 * math.sqrt(0.1)])
STEP_LAG_SAMPLES = 10  # 1 s at 10 Hz: longer than the speed derivative's smoothing, short for a road
EXCITATION_MPS2 = 0.1  # force step per prior mass
# A driver holding speed on a rolling road changes the force with the grade and the truck hardly
# accelerates: such a step would read as a far heavier truck (VECTO regional, true force and
# acceleration: 0.4 of the true 1/m over 500-600 s). A step counts only where the acceleration answers
# the force with at least this share of what the prior mass predicts.
MIN_STEP_RESPONSE = 0.3
# A step's Δa: two derivative errors (~0.02 m/s² each), the grade's change over the step and the torque
# report's lag behind the wheel force. Steps a sample apart share most of their data, so each counts
# as 1/STEP_LAG_SAMPLES of an independent one.
STEP_SIGMA_MPS2 = 0.05


def step_variance(grade_change_rms_mps2: float = 0.0) -> float:
    """A force step's noise variance, given how much g·sin α has been changing within a step's length
    lately (RMS): on a steep rolling course (tactical) that change, which the response gate only partly
    keeps out, is as large as the steps' own signal, and without it the mass went 20-30 % off with an
    interval that no longer held it."""
    return (STEP_SIGMA_MPS2**2 + grade_change_rms_mps2**2) * STEP_LAG_SAMPLES


STEP_VAR = step_variance()
# The 95 % interval of 1/m reaches down to this share of the smallest plausible 1/m at most: the mass's
# upper bound stays finite (at most twice the heaviest plausible mass). Capping its half-width at a fixed
# share instead cut the interval of a light prior short of a heavier truth.
MIN_INV_MASS_LOW_END = 0.5


class JointSamples(NamedTuple):
    """What the joint filter needs beside φ and a: each sample's :class:`Level`, 1/m's bounds (scaled,
    from :func:`inv_mass_bounds`), and per sample the force step ending there (:func:`force_steps`)."""

    level: np.ndarray
    bounds: tuple[float, float]
    step_phi: np.ndarray  # Δφ rows (unscaled), NaN where no step ends
    step_accel: np.ndarray  # Δa
    step_var: float = STEP_VAR  # see step_variance


def force_steps(
    t: ArrayLike,
    phi: ArrayLike,
    accel: ArrayLike,
    known: ArrayLike,
    prior_mass_kg: float,
    lag: int = STEP_LAG_SAMPLES,
    period_s: float = 0.1,
) -> tuple[np.ndarray, np.ndarray]:
    """Per sample, the force step ending there: Δφ and Δa against the sample ``lag`` before it, where
    every sample between them has its force known (``known``), they are ``lag`` periods apart and the
    force changed by more than :data:`EXCITATION_MPS2` · ``prior_mass_kg``; NaN rows elsewhere. A caller
    carries the previous batch's last ``lag`` samples over."""
    times = np.asarray(t, float)
    rows = np.atleast_2d(np.asarray(phi, float))
    a = np.asarray(accel, float)
    ok = np.asarray(known, bool)
    step_phi = np.full(rows.shape, np.nan)
    step_accel = np.full(a.shape, np.nan)
    if a.size > lag:
        # Samples in each window [i − lag, i] with the force unknown, by a running count.
        unknown = np.concatenate([[0], np.cumsum(~ok)])
        clean = unknown[lag + 1 :] - unknown[: -lag - 1] == 0
        apart = np.abs(times[lag:] - times[:-lag] - lag * period_s) < 0.5 * period_s
        d_phi = rows[lag:] - rows[:-lag]
        d_a = a[lag:] - a[:-lag]
        response = d_a * d_phi[:, 0] * prior_mass_kg / np.maximum(d_phi[:, 0] ** 2, 1e-9)
        step = (
            clean
            & apart
            & (np.abs(d_phi[:, 0]) > EXCITATION_MPS2 * prior_mass_kg)
            & (response >= MIN_STEP_RESPONSE)
        )
        step_phi[lag:][step] = d_phi[step]
        step_accel[lag:][step] = d_a[step]
    return step_phi, step_accel


def inv_mass_bounds(lightest_kg: float, heaviest_kg: float, gain: float = 1.0) -> tuple[float, float]:
    """The filter's first parameter (k/m, of the inertial mass) for the plausible mass range, scaled."""
    return gain / heaviest_kg / SCALE[0], gain / lightest_kg / SCALE[0]


def joint_grade_update(
    phi: ArrayLike,
    accel: ArrayLike,
    joint: JointSamples,
    state: ParameterState,
    drift: np.ndarray,
) -> tuple[np.ndarray, ParameterState]:
    """Run samples through the filter, each teaching the parameters its :class:`Level` allows, and each
    force step 1/m alone; 1/m stays within ``joint.bounds``. Returns the physical θ track and the state."""
    phi_scaled = np.atleast_2d(np.asarray(phi, float)) * SCALE
    accel = np.atleast_1d(np.asarray(accel, float))
    level = np.atleast_1d(np.asarray(joint.level, int))
    step_phi = np.atleast_2d(np.asarray(joint.step_phi, float)) * SCALE
    step_accel = np.atleast_1d(np.asarray(joint.step_accel, float))
    bounds = joint.bounds
    theta = state.theta.copy()
    theta[0] = min(max(theta[0], bounds[0]), bounds[1])
    p = state.covariance.copy()
    q = np.diag(np.asarray(drift, float) ** 2)
    noise_var, accepted, log_likelihood = state.noise_var, state.accepted, state.log_likelihood
    n = theta.size
    free_by_level = {Level.GRADE: np.arange(n) == n - 1, Level.ROAD_LOAD: np.arange(n) > 0}
    mass_only = np.arange(n) == 0
    track = np.empty((len(accel), n))
    for i in range(len(accel)):
        p += q
        if level[i] > Level.NONE:
            error, innovation_var = _correct(
                theta, p, phi_scaled[i], accel[i], free_by_level[Level(level[i])], MEASUREMENT_VAR
            )
            if level[i] >= Level.ROAD_LOAD:
                spread = innovation_var * max(noise_var / MEASUREMENT_VAR, 1.0)
                log_likelihood -= 0.5 * (error * error / spread + math.log(2 * math.pi * spread))
                noise_var += 0.01 * (error * error - noise_var)
                accepted += 1
        if math.isfinite(step_accel[i]):
            _correct(theta, p, step_phi[i], step_accel[i], mass_only, joint.step_var)
        theta[0] = min(max(theta[0], bounds[0]), bounds[1])
        _bound_mass_variance(p, theta[0], bounds[0], noise_var)
        track[i] = theta * SCALE
    return track, ParameterState(theta, p, noise_var, accepted, log_likelihood)


def _correct(
    theta: np.ndarray, p: np.ndarray, x_full: np.ndarray, y: float, free: np.ndarray, noise: float
) -> tuple[float, float]:
    """One measurement y = x·θ + noise correcting only the ``free`` parameters, in place; held ones enter
    at their estimates. Joseph's form with the whole x keeps P the covariance of this suboptimal gain:
    a held parameter's error, passed on to the free ones, stays in their variance and correlation.
    Returns the a-priori error and its variance."""
    x = np.where(free, x_full, 0.0)
    error = y - x_full @ theta
    px = p @ x
    innovation_var = noise + x @ px
    gain = np.where(free, px / innovation_var, 0.0)
    theta += gain * error
    keep = np.eye(theta.size) - np.outer(gain, x_full)
    p[:] = keep @ p @ keep.T + noise * np.outer(gain, gain)
    return float(error), float(innovation_var)


def _bound_mass_variance(p: np.ndarray, inv_mass: float, smallest_inv: float, noise_var: float) -> None:
    """Shrink 1/m's row and column of P so its 95 % interval (as physical() scales it) reaches no lower
    than :data:`MIN_INV_MASS_LOW_END` of the smallest plausible 1/m; scaling a row and its column keeps P
    positive definite."""
    noise_ratio = max(noise_var / MEASUREMENT_VAR, 1.0)
    limit = ((inv_mass - MIN_INV_MASS_LOW_END * smallest_inv) / 1.96) ** 2 / noise_ratio
    if p[0, 0] > limit:
        shrink = math.sqrt(limit / p[0, 0])
        p[0, :] *= shrink
        p[:, 0] *= shrink
