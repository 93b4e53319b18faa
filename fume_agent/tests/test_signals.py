import math
import random

import numpy as np
import pytest

from fume_agent.signals import FrictionCurve, History, SpeedMap


def test_change_only_history_answers_like_the_full_one():
    flags = [0, 0, 0, 1, 1, 0, 0, 0, 1, 0]
    full, changes = History(), History()
    for k, flag in enumerate(flags):
        full.append(0.1 * k, flag)
        changes.append_change(0.1 * k, flag)
    assert len(changes.times) == 5 < len(full.times)
    for t in (0.0, 0.05, 0.3, 0.44, 0.75, 0.9, 2.0):
        assert changes.at(t) == full.at(t)
    for t0, t1 in ((0.0, 0.2), (0.1, 0.35), (0.5, 0.7), (0.55, 0.75), (0.85, 0.95)):
        assert changes.any_above(t0, t1, 0.5) == full.any_above(t0, t1, 0.5), (t0, t1)


def test_out_of_order_samples_are_dropped_and_counted():
    history = History()
    history.append(1.0, 5.0)
    history.append(0.5, 6.0)
    assert history.at(2.0) == 5.0 and history.out_of_order == 1
    assert history.mean(0.0, 2.0) == 5.0 and history.mean(3.0, 4.0) is None


def test_friction_curve_read_between_reports_is_the_fit_to_the_latest_points():
    def from_scratch(points, rpm):
        points = points[-400:]
        low, high = min(p[0] for p in points), max(p[0] for p in points)
        if len(points) < 20 or high - low < 300.0:
            return math.fsum(p[1] for p in points) / len(points)
        a, b, c = np.polyfit([p[0] for p in points], [p[1] for p in points], 2)
        clamped = min(max(rpm, low), high)
        return (a * clamped + b) * clamped + c

    rng = random.Random(3)
    curve, points = FrictionCurve(), []
    assert curve.at(1500.0) == 0.0
    for k in range(1_000):
        rpm = 900.0 + 50 * k if k < 30 else rng.uniform(700.0, 2400.0)  # the mean until 20 points
        points.append((rpm, float(round(4.0 + 0.003 * rpm + rng.gauss(0, 0.5)))))
        curve.add(*points[-1])
        if k % rng.randint(1, 4) == 0:  # read as the pipeline does: sometimes, several times in a row
            for probe in (600.0, 1234.5, 2600.0):
                assert curve.at(probe) == pytest.approx(from_scratch(points, probe), abs=1e-9), (k, probe)


def test_speed_map_keeps_the_fit_through_an_hour_at_one_speed():
    """Whole-percent reports of a linear friction: after the whole speed range, an hour at 2080 rpm
    (reported 11 %, 0.48 % above the 10.52 % it is) leaves the map where it was, where a window of
    recent points ends at the reported value."""
    exact = lambda rpm: 5.0 + 0.004 * (rpm - 700.0)  # noqa: E731
    speed_map, window = SpeedMap(), FrictionCurve(keep=2400)
    for rpm in np.linspace(700.0, 2500.0, 400):
        for curve in (speed_map, window):
            curve.add(float(rpm), float(round(exact(rpm))))
    before = speed_map.at(2080.0)
    assert before == pytest.approx(exact(2080.0), abs=0.12)
    for _ in range(14_400):  # EEC3 at 4 Hz for an hour
        for curve in (speed_map, window):
            curve.add(2080.0, float(round(exact(2080.0))))
    assert speed_map.at(2080.0) == pytest.approx(before, abs=0.02)
    assert window.at(2080.0) == round(exact(2080.0))
    assert speed_map.at(1200.0) == pytest.approx(exact(1200.0), abs=0.15)
