"""Road grade from a longitudinal accelerometer and vehicle speed.

A chassis accelerometer measures specific force, a_s = dv/dt + g·sin(α). A two-state Kalman filter
integrates it into speed, v̇ = a_s − b, and corrects with the wheel-based speed; the correction
lands in b = g·sin(α), modelled as a random walk because the road changes slowly. Transients
(shifts, pedal steps) are in both the accelerometer and the speed, so they cancel instead of
leaking into the grade as they would with any differentiator.

The filter's b lags the road by a time constant set by the noise levels; read at ``t + lag`` it
approximates a fixed-lag smoother's estimate at ``t`` (see :data:`SMOOTHING_LAG_S`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

G = 9.80665
ACCEL_NOISE = 0.1  # m/s², accelerometer noise + vibration + 0.1 m/s² quantization (per sample, 100 Hz)
SPEED_NOISE = 0.03  # m/s, wheel speed noise and quantization
GRADE_RATE = 0.02  # m/s² per √s: how fast g·sin(α) wanders (≈ 0.2 % grade per √s)
SMOOTHING_LAG_S = 1.0


@dataclass(frozen=True)
class GradeFilterState:
    x: np.ndarray  # [v (m/s), b = g·sin α (m/s²)]
    p: np.ndarray  # 2×2 covariance
    t: float  # time of x
    started: bool


def grade_filter_init() -> GradeFilterState:
    return GradeFilterState(np.zeros(2), np.diag([1.0, 1.0]), -math.inf, False)


def grade_filter_update(
    t: ArrayLike,
    value: ArrayLike,
    is_speed: ArrayLike,
    state: GradeFilterState,
    grade_rate: float = GRADE_RATE,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, GradeFilterState]:
    """Run time-ordered samples, each an accelerometer reading (m/s²) or a speed (m/s).

    Accelerometer samples propagate the state to their time; speed samples correct it. Returns
    the sample times, the grade (rise over run) after each sample with its standard deviation, and
    the new state. Samples older than the state are skipped. ``grade_rate`` (m/s² per √s): a faster road
    follows it with less lag and more noise.
    """
    times = np.atleast_1d(np.asarray(t, float))
    values = np.atleast_1d(np.asarray(value, float))
    speeds = np.atleast_1d(np.asarray(is_speed, bool))
    x0, x1 = float(state.x[0]), float(state.x[1])
    p00, p01, p11 = float(state.p[0, 0]), float(state.p[0, 1]), float(state.p[1, 1])
    t_state, started = state.t, state.started
    last_accel = 0.0
    out = [math.nan] * times.size
    out_sigma = [math.nan] * times.size
    q_accel, q_grade, r_speed = ACCEL_NOISE**2, grade_rate**2, SPEED_NOISE**2
    # Plain floats in the loop: it runs once per accelerometer sample (100 Hz).
    for i, (ti, vi, speed) in enumerate(zip(times.tolist(), values.tolist(), speeds.tolist(), strict=True)):
        if ti < t_state:
            continue
        if speed:
            if not started:
                x0, t_state, started = vi, ti, True
            else:
                # Propagate to the speed sample's time with the last accelerometer reading, then correct.
                x0, p00, p01, p11 = _predict(
                    x0, x1, p00, p01, p11, last_accel, ti - t_state, q_accel, q_grade
                )
                t_state = ti
                s = p00 + r_speed
                k0, k1 = p00 / s, p01 / s
                innovation = vi - x0
                x0 += k0 * innovation
                x1 += k1 * innovation
                p00, p01, p11 = (1 - k0) * p00, (1 - k0) * p01, p11 - k1 * p01
        else:
            last_accel = vi
            if started:
                x0, p00, p01, p11 = _predict(x0, x1, p00, p01, p11, vi, ti - t_state, q_accel, q_grade)
                t_state = ti
        if started:
            out[i] = math.tan(math.asin(max(-0.95, min(0.95, x1 / G))))
            out_sigma[i] = math.sqrt(p11) / G
    new_state = GradeFilterState(np.array([x0, x1]), np.array([[p00, p01], [p01, p11]]), t_state, started)
    return times, np.array(out), np.array(out_sigma), new_state


def _predict(
    v: float,
    b: float,
    p00: float,
    p01: float,
    p11: float,
    accel: float,
    dt: float,
    q_accel: float,
    q_grade: float,
) -> tuple[float, float, float, float]:
    """x ← F x + B a with F = [[1, −dt], [0, 1]]; P ← F P Fᵀ + Q. Returns v and the new P entries."""
    # Accelerometer noise enters speed as a per-sample variance scaled by dt² (samples are 10 ms apart).
    v += (accel - b) * dt
    p00_new = p00 - 2 * dt * p01 + dt * dt * p11 + q_accel * dt * dt
    p01_new = p01 - dt * p11
    p11_new = p11 + q_grade * dt
    return v, p00_new, p01_new, p11_new


# --- the published grade: a filter that also follows the grade's rate of change ----------------------
#
# Read as it runs, the filter above lags a grade that ramps (into and out of every hill) by its time
# constant. With b's rate of change c as a third state (c a random walk, b = ∫c), a ramp is followed
# without that lag; what is left is the lag of a change in c. The mass filter keeps the two-state filter
# read a second late (a smoother), which is better for a sample's instant; this one is for the instant
# the estimate is published.
GRADE_TREND_RATE = 0.02  # m/s³ per √s: how fast the grade's rate of change wanders


@dataclass(frozen=True)
class GradeTrendState:
    x: tuple[float, float, float]  # v (m/s), b = g·sin α (m/s²), c = db/dt (m/s³)
    p: tuple[float, float, float, float, float, float]  # covariance: p00, p01, p02, p11, p12, p22
    t: float
    started: bool


def grade_trend_init() -> GradeTrendState:
    return GradeTrendState((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 1.0, 0.0, 0.01), -math.inf, False)


def grade_trend_update(
    t: ArrayLike,
    value: ArrayLike,
    is_speed: ArrayLike,
    state: GradeTrendState,
    trend_rate: float = GRADE_TREND_RATE,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, GradeTrendState]:
    """As :func:`grade_filter_update`, with the grade's rate of change estimated beside it."""
    times = np.atleast_1d(np.asarray(t, float))
    values = np.atleast_1d(np.asarray(value, float))
    speeds = np.atleast_1d(np.asarray(is_speed, bool))
    v, b, c = state.x
    p00, p01, p02, p11, p12, p22 = state.p
    t_state, started = state.t, state.started
    q_accel, q_trend, r_speed = ACCEL_NOISE**2, trend_rate**2, SPEED_NOISE**2
    last_accel = 0.0
    out = [math.nan] * times.size
    out_sigma = [math.nan] * times.size
    for i, (ti, vi, speed) in enumerate(zip(times.tolist(), values.tolist(), speeds.tolist(), strict=True)):
        if ti < t_state:
            continue
        if not speed:
            last_accel = vi
        if speed and not started:
            v, t_state, started = vi, ti, True
        elif started:
            dt = ti - t_state
            half = 0.5 * dt * dt
            # x ← F x + B a, F = [[1, −dt, −dt²/2], [0, 1, dt], [0, 0, 1]]; P ← F P Fᵀ + Q.
            v += (last_accel - b) * dt - c * half
            b += c * dt
            f00 = p00 - dt * p01 - half * p02
            f01 = p01 - dt * p11 - half * p12
            f02 = p02 - dt * p12 - half * p22
            f11 = p11 + dt * p12
            f12 = p12 + dt * p22
            p00 = f00 - dt * f01 - half * f02 + q_accel * dt * dt
            p01 = f01 + dt * f02
            p02 = f02
            p11 = f11 + dt * f12
            p12 = f12
            p22 += q_trend * dt
            t_state = ti
            if speed:
                s = p00 + r_speed
                k0, k1, k2 = p00 / s, p01 / s, p02 / s
                innovation = vi - v
                v += k0 * innovation
                b += k1 * innovation
                c += k2 * innovation
                p11 -= k1 * p01
                p12 -= k1 * p02
                p22 -= k2 * p02
                p00, p01, p02 = (1 - k0) * p00, (1 - k0) * p01, (1 - k0) * p02
        if started:
            out[i] = math.tan(math.asin(max(-0.95, min(0.95, b / G))))
            out_sigma[i] = math.sqrt(max(p11, 0.0)) / G
    new_state = GradeTrendState((v, b, c), (p00, p01, p02, p11, p12, p22), t_state, started)
    return times, np.array(out), np.array(out_sigma), new_state
