"""Mass and road-load estimation by recursive least squares with forgetting.

The acceleration balance a = F/m − (C1 + C2·v + C3·v²)/m − g·sin(α) is linear in
θ = [1/m, C1/m, C2/m, C3/m, g] with regressor φ = [F, −1, −v, −v², −sin α]. This is the paper's
θ = [1/m, k_r/m, k_d/m, g] with the rolling-resistance constant C1 added: without it a truck's
~1 kN of tyre drag would be absorbed into the other terms and bias the mass. The identified g should
come out near 9.81 m/s²; far from it, the accelerometer is mounted wrongly.

Regressors are scaled to order one (F in 10 kN, v in 10 m/s) so that one forgetting factor and one
initial covariance suit all parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

G = 9.80665
SCALE = np.array([1e-4, 1.0, 0.1, 0.01, 1.0])
DEFAULT_FORGETTING = 0.9995  # per accepted sample; at 10 Hz a memory of ~200 s of valid driving
MEASUREMENT_VAR = 0.01  # (0.1 m/s²)²: the acceleration residual the covariance is scaled to
MAX_COVARIANCE_TRACE = 1.0  # a few times the prior: forgetting must not wind P up where data are silent


@dataclass(frozen=True)
class RlsState:
    theta: np.ndarray  # scaled parameters θ / SCALE
    covariance: np.ndarray
    noise_var: float  # running variance of the a-priori error, m²/s⁴
    accepted: int


def rls_init(
    prior_mass_kg: float = 10_000.0,
    prior_crr: float = 0.008,
    prior_c3: float = 3.0,
    mass_uncertainty: float = 0.5,
) -> RlsState:
    """A prior: mass known to ±``mass_uncertainty`` (relative, one sigma), g known to about 1 %."""
    theta = np.array([1 / prior_mass_kg, prior_crr * G, 0.0, prior_c3 / prior_mass_kg, G]) / SCALE
    sigma = np.abs(theta) * np.array([mass_uncertainty, 0.5, 0.0, 1.0, 0.01])
    sigma[2] = 0.05  # C2/m: prior 0 ± 5e-3 (N/(m/s))/kg
    return RlsState(theta, np.diag(sigma**2), noise_var=MEASUREMENT_VAR, accepted=0)


def regressor(force_n: ArrayLike, speed_mps: ArrayLike, sin_grade: ArrayLike) -> np.ndarray:
    """φ for each sample, as rows: [F, −1, −v, −v², −sin α] (unscaled)."""
    force = np.asarray(force_n, float)
    speed = np.asarray(speed_mps, float)
    return np.column_stack(
        [force, -np.ones_like(force), -speed, -speed * speed, -np.asarray(sin_grade, float)]
    )


def rls_update(
    phi: ArrayLike,
    accel: ArrayLike,
    valid: ArrayLike,
    state: RlsState,
    forgetting: float = DEFAULT_FORGETTING,
) -> tuple[np.ndarray, RlsState]:
    """Run the samples through the filter; invalid samples (braking, shifting, ...) leave it unchanged.

    Returns the physical parameter track θ (one row per sample) and the new state.
    """
    phi_scaled = np.atleast_2d(np.asarray(phi, float)) * SCALE
    accel = np.atleast_1d(np.asarray(accel, float))
    valid = np.atleast_1d(np.asarray(valid, bool))
    theta = state.theta.copy()
    p = state.covariance.copy()
    noise_var = state.noise_var
    accepted = state.accepted
    track = np.empty((len(accel), theta.size))
    for i in range(len(accel)):
        if valid[i]:
            # Forgetting as a time update of the covariance (so P stays the parameter covariance).
            if np.trace(p) < MAX_COVARIANCE_TRACE:
                p /= forgetting
            x = phi_scaled[i]
            px = p @ x
            error = accel[i] - x @ theta
            gain = px / (MEASUREMENT_VAR + x @ px)
            theta += gain * error
            p -= np.outer(gain, px)
            noise_var += 0.01 * (error * error - noise_var)
            accepted += 1
        track[i] = theta * SCALE
    return track, RlsState(theta, p, noise_var, accepted)


@dataclass(frozen=True)
class PhysicalEstimate:
    mass_kg: float
    mass_ci95: tuple[float, float]
    c1_n: float
    c2_n_per_mps: float
    c3_n_per_mps2: float
    g_mps2: float


def physical(state: RlsState, rotating_mass_kg: float = 0.0) -> PhysicalEstimate:
    """Physical parameters and a 95 % interval on mass, from the filter state.

    The filter identifies the mass the force balance sees; ``rotating_mass_kg`` (wheels and axles,
    J_w / r²) is part of it but not of the vehicle's mass, so it is taken off the reported mass.
    """
    theta = state.theta * SCALE
    inv_mass = theta[0]
    inertial = 1.0 / inv_mass if inv_mass > 0 else math.inf
    # P assumes MEASUREMENT_VAR; rescale by the residual variance actually seen.
    noise_ratio = max(state.noise_var / MEASUREMENT_VAR, 1.0)
    sigma = math.sqrt(max(state.covariance[0, 0] * noise_ratio, 0.0)) * SCALE[0]
    low_inv, high_inv = inv_mass + 1.96 * sigma, inv_mass - 1.96 * sigma
    ci = (
        1.0 / low_inv - rotating_mass_kg if low_inv > 0 else 0.0,
        1.0 / high_inv - rotating_mass_kg if high_inv > 0 else math.inf,
    )
    # Road-load coefficients were identified per unit of inertial mass.
    return PhysicalEstimate(
        inertial - rotating_mass_kg,
        ci,
        theta[1] * inertial,
        theta[2] * inertial,
        theta[3] * inertial,
        theta[4],
    )
