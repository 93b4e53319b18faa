"""Mass and road-load estimation: the paper's recursive least squares, and a Kalman filter beside it.

The acceleration balance a = F/m − (C1 + C2·v + C3·v²)/m − g·sin(α) is linear in
θ = [1/m, C1/m, C2/m, C3/m, g] with regressor φ = [F, −1, −v, −v², −sin α]. This is the paper's
θ = [1/m, k_r/m, k_d/m, g] with the rolling-resistance constant C1 added: without it a truck's
~1 kN of tyre drag would be absorbed into the other terms and bias the mass. The identified g should
come out near 9.81 m/s²; far from it, the accelerometer is mounted wrongly.

Without an accelerometer there is no grade to put in φ. The last parameter then becomes
w = g·sin(α) itself, with regressor −1 and a random walk fast enough to follow the road: grade and
mass are estimated jointly, each sample teaching only what it can (estimators/joint_grade.py).

Two filters share one measurement update and differ in how they forget:

- :func:`rls_update`, the baseline: one exponential forgetting factor for all parameters, applied
  per accepted sample;
- :func:`kalman_update`: each parameter its own random walk per sample (multiple forgetting), so
  mass keeps a long memory while a joint grade can wander.

Regressors are scaled to order one (F in 10 kN, v in 10 m/s) so that one forgetting factor and one
initial covariance suit all parameters. Every filter keeps the log-likelihood of its a-priori errors,
so two filters run on the same samples can be compared (the payload-change test in the pipeline).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike

G = 9.80665
PARAMETERS = ("inv_mass", "c1_per_mass", "c2_per_mass", "c3_per_mass", "g")
SCALE = np.array([1e-4, 1.0, 0.1, 0.01, 1.0])
DEFAULT_FORGETTING = 0.9995  # per accepted sample; at 10 Hz a memory of ~200 s of valid driving
MEASUREMENT_VAR = 0.01  # (0.1 m/s²)²: the acceleration residual the covariance is scaled to
MAX_COVARIANCE_TRACE = 1.0  # a few times the prior: forgetting must not wind P up where data are silent
# Random-walk standard deviations per 0.1 s sample, in scaled units. Mass and resistance drift only
# with fuel burn and tyre temperature; g does not drift.
DEFAULT_DRIFT = np.array([2e-6, 2e-6, 2e-6, 2e-6, 0.0])


@dataclass(frozen=True)
class ParameterState:
    theta: np.ndarray  # scaled parameters θ / SCALE
    covariance: np.ndarray
    noise_var: float  # running variance of the a-priori error, m²/s⁴
    accepted: int
    log_likelihood: float  # Σ over accepted samples of log N(error; 0, innovation variance)


def parameter_prior(
    prior_mass_kg: float = 10_000.0,
    prior_crr: float = 0.008,
    prior_c3: float = 3.0,
    mass_uncertainty: float = 0.5,
    joint_grade: bool = False,
    offset_sigma_mps2: float = 0.0,
) -> ParameterState:
    """A prior: mass known to ±``mass_uncertainty`` (relative, one sigma), g known to about 1 %.

    With ``joint_grade`` the last parameter is g·sin(α), a priori flat road ± 5 % grade. An
    accelerometer offset b (``offset_sigma_mps2``, one sigma) lands in C1/m, which then is C_rr·g − b
    (see estimators/offset.py): its prior widens accordingly.
    """
    theta = np.array([1 / prior_mass_kg, prior_crr * G, 0.0, prior_c3 / prior_mass_kg, G]) / SCALE
    sigma = np.abs(theta) * np.array([mass_uncertainty, 0.5, 0.0, 1.0, 0.01])
    sigma[1] = math.hypot(sigma[1], offset_sigma_mps2 / SCALE[1])
    sigma[2] = 0.05  # C2/m: prior 0 ± 5e-3 (N/(m/s))/kg
    if joint_grade:
        theta[4], sigma[4] = 0.0, 0.05 * G
        sigma[1] *= 0.4  # C1 and a constant grade look alike: lean on the tyre's known rolling resistance
    return ParameterState(theta, np.diag(sigma**2), MEASUREMENT_VAR, accepted=0, log_likelihood=0.0)


def regressor(force_n: ArrayLike, speed_mps: ArrayLike, sin_grade: ArrayLike | None) -> np.ndarray:
    """φ for each sample, as rows: [F, −1, −v, −v², −sin α] (unscaled).

    ``sin_grade`` None means no grade is measured: the last column is −1, for a joint g·sin(α).
    """
    force = np.asarray(force_n, float)
    speed = np.asarray(speed_mps, float)
    last = -np.ones_like(force) if sin_grade is None else -np.asarray(sin_grade, float)
    return np.column_stack([force, -np.ones_like(force), -speed, -speed * speed, last])


def rls_update(
    phi: ArrayLike,
    accel: ArrayLike,
    valid: ArrayLike,
    state: ParameterState,
    forgetting: float = DEFAULT_FORGETTING,
) -> tuple[np.ndarray, ParameterState]:
    """The baseline: RLS with exponential forgetting. Invalid samples (braking, shifting, ...) leave
    the filter unchanged. Returns the physical parameter track θ (one row per sample) and the new state."""

    def time_update(p: np.ndarray, accepted: bool) -> None:
        # Forgetting as a time update of the covariance (so P stays the parameter covariance).
        if accepted and np.trace(p) < MAX_COVARIANCE_TRACE:
            p /= forgetting

    return _run(phi, accel, valid, state, time_update)


def kalman_update(
    phi: ArrayLike,
    accel: ArrayLike,
    valid: ArrayLike,
    state: ParameterState,
    drift: np.ndarray = DEFAULT_DRIFT,
) -> tuple[np.ndarray, ParameterState]:
    """A Kalman filter on θ as independent random walks: every sample, valid or not, adds ``drift``²
    to the variances (time passes for a wandering grade either way); valid samples then correct."""
    q = np.diag(np.asarray(drift, float) ** 2)

    def time_update(p: np.ndarray, accepted: bool) -> None:
        p += q

    return _run(phi, accel, valid, state, time_update)


def _run(phi, accel, valid, state: ParameterState, time_update) -> tuple[np.ndarray, ParameterState]:
    phi_scaled = np.atleast_2d(np.asarray(phi, float)) * SCALE
    accel = np.atleast_1d(np.asarray(accel, float))
    valid = np.atleast_1d(np.asarray(valid, bool))
    theta = state.theta.copy()
    p = state.covariance.copy()
    noise_var, accepted, log_likelihood = state.noise_var, state.accepted, state.log_likelihood
    track = np.empty((len(accel), theta.size))
    for i in range(len(accel)):
        time_update(p, bool(valid[i]))
        if valid[i]:
            x = phi_scaled[i]
            px = p @ x
            error = accel[i] - x @ theta
            innovation_var = MEASUREMENT_VAR + x @ px
            gain = px / innovation_var
            theta += gain * error
            # Joseph's form of P − K·xᵀP: the same in exact arithmetic, but it keeps P positive
            # definite in floating point, where the short form let RLS's P go indefinite after hours
            # (a negative innovation variance, found by the 4-hour soak).
            keep = np.eye(theta.size) - np.outer(gain, x)
            p = keep @ p @ keep.T + MEASUREMENT_VAR * np.outer(gain, gain)
            # Scored against the residual level actually seen, so that a noisier truck than
            # MEASUREMENT_VAR assumes does not make small differences between filters look decisive.
            spread = innovation_var * max(noise_var / MEASUREMENT_VAR, 1.0)
            log_likelihood -= 0.5 * (error * error / spread + math.log(2 * math.pi * spread))
            noise_var += 0.01 * (error * error - noise_var)
            accepted += 1
        track[i] = theta * SCALE
    return track, ParameterState(theta, p, noise_var, accepted, log_likelihood)


def reopen_mass(state: ParameterState, mass_uncertainty: float = 0.5) -> ParameterState:
    """The same filter with its mass (and C3/m, which scales with 1/m) as uncertain as a prior: for
    after a stop long enough to load or unload. C1/m = C_rr·g and g do not depend on payload."""
    p = state.covariance.copy()
    for index, relative in ((0, mass_uncertainty), (3, 1.0)):
        p[index, :] = 0.0
        p[:, index] = 0.0
        p[index, index] = (relative * state.theta[index]) ** 2
    return replace(state, covariance=p, log_likelihood=0.0)


@dataclass(frozen=True)
class PhysicalEstimate:
    mass_kg: float
    mass_ci95: tuple[float, float]
    c1_n: float
    c2_n_per_mps: float
    c3_n_per_mps2: float
    g_mps2: float
    # 95 % half-widths of C1, C2, C3 (per-mass terms times the mass) and of g (or g·sin α)
    c1_half_width: float
    c2_half_width: float
    c3_half_width: float
    g_half_width: float


def physical(
    state: ParameterState, rotating_mass_kg: float = 0.0, gain: float = 1.0, gain_sigma: float = 0.0
) -> PhysicalEstimate:
    """Physical parameters with 95 % intervals, from the filter state.

    The filter identifies the mass the force balance sees; ``rotating_mass_kg`` (wheels and axles,
    J_w / r²) is part of it but not of the vehicle's mass, so it is taken off the reported mass. With a
    tractive gain k (the true wheel force over the computed one, ``gain`` ± ``gain_sigma`` relative) the
    filter's first parameter is k/m: the mass is k over it, as uncertain as both together.
    """
    theta = state.theta * SCALE
    inv_mass = theta[0]
    inertial = gain / inv_mass if inv_mass > 0 else math.inf
    # P assumes MEASUREMENT_VAR; rescale by the residual variance actually seen.
    noise_ratio = max(state.noise_var / MEASUREMENT_VAR, 1.0)
    sigma = np.sqrt(np.maximum(np.diag(state.covariance) * noise_ratio, 0.0)) * SCALE
    ci = (0.0, math.inf)
    if inv_mass > 0:
        relative = math.hypot(sigma[0] / inv_mass, gain_sigma)
        ci = (
            inertial / (1.0 + 1.96 * relative) - rotating_mass_kg,
            inertial / (1.0 - 1.96 * relative) - rotating_mass_kg if 1.96 * relative < 1.0 else math.inf,
        )
    # Road-load coefficients were identified per unit of inertial mass.
    return PhysicalEstimate(
        inertial - rotating_mass_kg,
        ci,
        theta[1] * inertial,
        theta[2] * inertial,
        theta[3] * inertial,
        theta[4],
        1.96 * sigma[1] * inertial,
        1.96 * sigma[2] * inertial,
        1.96 * sigma[3] * inertial,
        1.96 * sigma[4],
    )
