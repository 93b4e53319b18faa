"""Time-indexed history of decoded signals, for lookups at the (lagged) instants the estimators work on,
engine friction (EEC3) as a smooth function of engine speed, and the trust rule for SSI's pitch."""

from __future__ import annotations

import bisect
import math
from abc import ABC, abstractmethod
from collections import deque
from typing import Any

import numpy as np

from fume_agent.state_json import finite_array, finite_number


def trusted_pitch_deg(ssi: dict[str, float | None]) -> float | None:
    """SSI's pitch, or None when it is not available or its figure of merit is other than 0 (fully
    functional): the slope sensor itself says it is not to be trusted."""
    pitch = ssi["PitchAngle"]
    return pitch if pitch is not None and ssi["PitchAngleFigureOfMerit"] == 0 else None


class History:
    """Samples of one signal in time order; keeps ``span_s`` of history behind the newest sample.

    Out-of-order samples (a recording stitched from two loggers, say) are dropped and counted.
    """

    def __init__(self, span_s: float = 30.0) -> None:
        self.span_s = span_s
        self.times: list[float] = []
        self.values: list[float] = []
        self.out_of_order = 0
        self._newest = -math.inf  # times[-1] without indexing: appends are per frame

    def append(self, t: float, value: float) -> None:
        if t < self._newest:
            self.out_of_order += 1
            return
        self._newest = t
        times = self.times
        times.append(t)
        self.values.append(value)
        # Trim in blocks so appends stay O(1) amortised.
        if len(times) > 4096 and t - times[2048] > self.span_s:
            del times[:2048]
            del self.values[:2048]

    def at(self, t: float) -> float | None:
        """The latest value at or before ``t`` (sample-and-hold), or None if there is none."""
        i = bisect.bisect_right(self.times, t)
        return self.values[i - 1] if i else None

    def mean(self, t0: float, t1: float) -> float | None:
        """Mean of the samples in [t0, t1], or None when there are none."""
        i = bisect.bisect_left(self.times, t0)
        j = bisect.bisect_right(self.times, t1)
        if j <= i:
            return None
        return math.fsum(self.values[i:j]) / (j - i)

    def append_change(self, t: float, value: float) -> None:
        """Append only when the value differs from the last: for flags read sample-and-hold, the
        history of changes answers ``at`` and ``any_above`` exactly, at a fraction of the appends."""
        if not self.values or value != self.values[-1]:
            self.append(t, value)

    def any_above(self, t0: float, t1: float, threshold: float) -> bool:
        """Whether any sample in [t0, t1], or the one held at t0, exceeds ``threshold``."""
        i = max(bisect.bisect_left(self.times, t0) - 1, 0)
        j = bisect.bisect_right(self.times, t1)
        return any(value > threshold for value in self.values[i:j])


class _SpeedFit(ABC):
    """A quadratic in engine speed, refitted on reading when its points changed and never read beyond
    the speeds it was fitted on; before it has a fit, what the subclass says instead."""

    _fit: tuple[float, float, float, float, float] | None  # a, b, c, lowest rpm, highest rpm
    _stale: bool

    def at(self, rpm: float) -> float:
        """Friction at ``rpm``, in percent of reference torque."""
        if self._stale:
            self._refit()
        if self._fit is None:
            return self._unfitted()
        a, b, c, low, high = self._fit
        clamped = min(max(rpm, low), high)  # no extrapolation of a quadratic
        return (a * clamped + b) * clamped + c

    @abstractmethod
    def _refit(self) -> None: ...

    @abstractmethod
    def _unfitted(self) -> float: ...


class FrictionCurve(_SpeedFit):
    """Engine friction (percent of reference torque) as a smooth function of engine speed.

    EEC3 reports nominal friction in whole percent four times a second: at the wheels of a low gear
    one percent is several hundred newtons, so the raw value would put steps into the tractive force.
    A quadratic fit over recent (speed, friction) pairs recovers the curve between the steps.
    """

    def __init__(self, keep: int = 400, min_points: int = 20, min_spread_rpm: float = 300.0) -> None:
        self.min_points = min_points
        self.min_spread_rpm = min_spread_rpm
        self._rpm: deque[float] = deque(maxlen=keep)
        self._pct: deque[float] = deque(maxlen=keep)
        # (a, b, c, lowest rpm, highest rpm) of the fit to the current points; None: no usable fit.
        self._fit: tuple[float, float, float, float, float] | None = None
        # Pairs arrive at 4 Hz but are read once per TVR batch: fit on reading, when the points changed.
        self._stale = False

    def add(self, rpm: float, pct: float) -> None:
        self._rpm.append(rpm)
        self._pct.append(pct)
        self._stale = True

    def points(self) -> list[tuple[float, float]]:
        """The (rpm, percent) pairs the curve is fitted to, oldest first."""
        return list(zip(self._rpm, self._pct, strict=True))

    def _unfitted(self) -> float:
        """The mean of what was reported, until the fit has enough spread."""
        return math.fsum(self._pct) / len(self._pct) if self._pct else 0.0

    def _refit(self) -> None:
        self._stale = False
        low, high = min(self._rpm), max(self._rpm)
        if len(self._rpm) >= self.min_points and high - low >= self.min_spread_rpm:
            self._fit = (*_quadratic_fit(np.array(self._rpm), np.array(self._pct)), low, high)
        else:
            self._fit = None


class SpeedMap(_SpeedFit):
    """The engine's nominal friction (EEC3, whole percent) as a smooth function of engine speed, fitted
    to every speed it has run at and forgetting none.

    Nominal friction is the ECU's calibration, a fixed map: there is nothing to forget, and a window of
    recent points is what goes wrong on a long cruise, when all of them sit at one speed and the fit
    falls back to that speed's reported value, rounding error and all (up to half a percent of
    reference torque, the size of a worn engine's extra friction). Each engine-speed bin holds its mean
    and counts once in a quadratic fit over the bins, so an hour at one speed weighs as a minute does.
    """

    def __init__(self, bin_rpm: float = 25.0, min_bins: int = 8, min_spread_rpm: float = 300.0) -> None:
        self.bin_rpm = bin_rpm
        self.min_bins = min_bins
        self.min_spread_rpm = min_spread_rpm
        self._bins: dict[int, list[float]] = {}  # bin → [Σ rpm, Σ percent, count]
        self._fit: tuple[float, float, float, float, float] | None = None
        self._stale = False

    def to_json(self) -> dict[str, Any]:
        return {"bin_rpm": self.bin_rpm, "bins": [[key, *totals] for key, totals in self._bins.items()]}

    @classmethod
    def from_json(cls, body: dict[str, Any]) -> SpeedMap:
        """The map :meth:`to_json` wrote; ValueError when it is not one."""
        speed_map = cls(bin_rpm=finite_number(body["bin_rpm"]))
        if speed_map.bin_rpm <= 0:
            raise ValueError("bin_rpm must be positive")
        for key, rpm, pct, count in finite_array(body["bins"], (None, 4)).tolist():
            if count < 1 or int(key) != key:
                raise ValueError("a bin needs a whole-number key and at least one sample")
            speed_map._bins[int(key)] = [rpm, pct, int(count)]
        speed_map._stale = bool(speed_map._bins)
        return speed_map

    def add(self, rpm: float, pct: float) -> None:
        totals = self._bins.setdefault(int(rpm // self.bin_rpm), [0.0, 0.0, 0])
        totals[0] += rpm
        totals[1] += pct
        totals[2] += 1
        self._stale = True

    def _unfitted(self) -> float:
        """The mean over the bins, until they spread far enough for a fit."""
        means = [total / count for _, total, count in self._bins.values()]
        return math.fsum(means) / len(means) if means else 0.0

    def _refit(self) -> None:
        self._stale = False
        bins = np.array(list(self._bins.values()))
        rpm, pct = bins[:, 0] / bins[:, 2], bins[:, 1] / bins[:, 2]
        if len(rpm) >= self.min_bins and float(np.ptp(rpm)) >= self.min_spread_rpm:
            self._fit = (*_quadratic_fit(rpm, pct), float(rpm.min()), float(rpm.max()))
        else:
            self._fit = None


def _quadratic_fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """Least-squares y ≈ a·x² + b·x + c, by the 3×3 normal equations on x centred and scaled (well
    conditioned for engine speeds, and a tenth of polyfit's cost on a few hundred points)."""
    centre, scale = float(x.mean()), float(np.ptp(x)) or 1.0
    u = (x - centre) / scale
    powers = np.array([u**k for k in range(5)]).sum(axis=1)
    normal = np.array([powers[k : k + 3] for k in range(3)])[::-1, ::-1]
    rhs = np.array([(u * u * y).sum(), (u * y).sum(), y.sum()])
    p, q, r = np.linalg.solve(normal, rhs)
    # Back from u = (x − centre)/scale to x.
    a = p / scale**2
    b = q / scale - 2 * a * centre
    return float(a), float(b), float(r - q * centre / scale + a * centre**2)
