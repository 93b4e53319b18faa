"""Timing figures in bounded memory: percentiles within a bin of the exact ones, the maximum exact."""

import math

import numpy as np

from emulator.timing import BIN_RATIO, TimingHistogram


def test_percentiles_within_a_bin_of_numpys() -> None:
    rng = np.random.default_rng(3)
    samples = np.concatenate([rng.lognormal(-2.0, 1.5, 50_000), rng.uniform(-0.01, 0.0, 100)])
    histogram = TimingHistogram()
    for value in samples.tolist():
        histogram.add(value)
    assert histogram.count == samples.size
    assert histogram.max_ms == samples.max()
    for q in (1, 50, 90, 99, 99.9):
        exact = np.percentile(samples, q)
        assert abs(histogram.percentile(q) / exact - 1) <= BIN_RATIO - 1, q


def test_memory_does_not_grow_with_the_samples() -> None:
    histogram = TimingHistogram()
    bins = len(histogram.counts)
    for value in np.linspace(0, 2e5, 100_000).tolist():  # beyond the last bin's edge too
        histogram.add(value)
    assert len(histogram.counts) == bins
    assert histogram.percentile(100) == 2e5  # never above the maximum


def test_empty_and_tiny() -> None:
    histogram = TimingHistogram()
    assert math.isnan(histogram.percentile(50))
    histogram.add(-0.5)  # a frame sent a hair before its deadline
    assert histogram.percentile(50) == -0.5
