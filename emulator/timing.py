"""Timing figures in bounded memory: counts in log-spaced bins, for live runs of any length.

A record per frame was 4 bytes a frame, about 2 MB per half hour at 80 % bus load, and it grew the
emulator's memory 11 % over the 30-minute live soak (``python -m tools.benchmarks.soak``). These bins
are 2 % wide from 1 µs to 100 s, so a percentile read from them is within 2 % of the exact one, and
the maximum is kept exactly.
"""

from __future__ import annotations

import bisect
import itertools
import math

LOW_MS = 1e-3  # everything at or below one microsecond shares the first bin
HIGH_MS = 1e5
BIN_RATIO = 1.02
_LOG_RATIO = math.log(BIN_RATIO)
BINS = math.ceil(math.log(HIGH_MS / LOW_MS) / _LOG_RATIO) + 1  # the last one takes everything above


class TimingHistogram:
    """Durations in milliseconds: ``add`` one, read ``percentile`` and ``max_ms`` of all added so far."""

    def __init__(self) -> None:
        self.counts = [0] * BINS
        self.count = 0
        self.max_ms = -math.inf

    def add(self, ms: float) -> None:
        self.count += 1
        if ms > self.max_ms:
            self.max_ms = ms
        index = 0 if ms <= LOW_MS else min(int(math.log(ms / LOW_MS) / _LOG_RATIO) + 1, BINS - 1)
        self.counts[index] += 1

    def percentile(self, q: float) -> float:
        """The q-th percentile (0-100): the geometric centre of the bin it falls in, never above the
        maximum; NaN when nothing was added."""
        if not self.count:
            return math.nan
        rank = q / 100.0 * (self.count - 1)
        index = bisect.bisect_right(list(itertools.accumulate(self.counts)), rank)
        if index == 0:
            return min(LOW_MS, self.max_ms)
        if index == BINS - 1:  # the open-ended last bin: only its largest member is known
            return self.max_ms
        return min(LOW_MS * BIN_RATIO ** (index - 0.5), self.max_ms)
