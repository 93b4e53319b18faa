"""Change detectors on standardised residuals: arrays in, arrays out, with explicit state.

Like ``scipy.signal.lfilter`` with ``zi``, each function takes the state the previous call returned,
so a stream can be fed one block at a time or a whole recording at once with the same result.

The one-sided CUSUM (Page) on z-scores: g ← max(0, g + z − k), an alarm when g reaches h. With k = δ/2
it is the log-likelihood ratio of a shift of δ standard deviations against none, maximised over the
onset, so the onset estimate is the last sample at which g was zero and the change size is the mean
of z since then. The threshold h comes from a stated in-control average run length (ARL0, samples
between false alarms) through Siegmund's approximation for Gaussian data (see :func:`cusum_arl0`).

An alarm clears when the condition does: g is held at h while it alarms, and the alarm ends when g
has fallen back to 0, i.e. after about h/k samples back at the healthy mean.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SIEGMUND_CORRECTION = 1.166  # the overshoot of g over h, ρ·2 for Gaussian data (Siegmund 1985)


@dataclass(frozen=True)
class CusumState:
    g: float = 0.0
    run: int = 0  # samples since g was last zero: the onset estimate is that many samples back
    run_sum: float = 0.0  # sum of z over that run: its mean estimates the change
    alarm: bool = False


def cusum(
    z: np.ndarray, k: float, h: float, state: CusumState | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, CusumState]:
    """Upper CUSUM of ``z`` (use −z for a downward change).

    Returns g after each sample, whether the alarm is on after it, the run length (samples since g was
    last zero, the onset estimate) and the state to continue from.
    """
    state = state or CusumState()
    g, run, run_sum, alarm = state.g, state.run, state.run_sum, state.alarm
    z = np.asarray(z, dtype=float)
    g_out = np.empty(z.shape)
    alarm_out = np.empty(z.shape, dtype=bool)
    run_out = np.empty(z.shape, dtype=int)
    for i, zi in enumerate(z.tolist()):
        g += zi - k
        if g <= 0.0:
            g, run, run_sum, alarm = 0.0, 0, 0.0, False
        else:
            run += 1
            run_sum += zi
            if g >= h:
                g, alarm = h, True  # held at h: the alarm ends once g gets back to zero
        g_out[i], alarm_out[i], run_out[i] = g, alarm, run
    return g_out, alarm_out, run_out, CusumState(g, run, run_sum, alarm)


def cusum_arl0(h: float, k: float) -> float:
    """In-control average run length of the upper CUSUM on N(0, 1) samples (Siegmund's approximation)."""
    b = h + SIEGMUND_CORRECTION
    return (math.exp(2 * k * b) - 2 * k * b - 1) / (2 * k * k)


def cusum_threshold(arl0: float, k: float) -> float:
    """The h that gives the upper CUSUM an in-control average run length of ``arl0`` samples."""
    if arl0 <= 1:
        raise ValueError(f"ARL0 {arl0} must exceed one sample")
    low, high = 0.0, 1.0
    while cusum_arl0(high, k) < arl0:
        high *= 2
    for _ in range(60):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if cusum_arl0(middle, k) < arl0 else (low, middle)
    return high


def shewhart(z: np.ndarray, threshold: float) -> np.ndarray:
    """The plain fixed threshold on each sample (the baseline the CUSUM is judged against)."""
    return np.asarray(z, dtype=float) >= threshold


def shewhart_threshold(arl0: float) -> float:
    """Threshold whose one-sided exceedance probability on N(0, 1) is 1/ARL0."""
    from scipy.special import ndtri

    return float(ndtri(1.0 - 1.0 / arl0))
