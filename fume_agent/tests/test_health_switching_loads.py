"""The idle friction channel's switching accessories: a load that switches on inside a stop widens the
healthy range, so a later stop spent wholly with it on stays quiet, while wear on top of it alarms; the
learned range survives a checkpoint."""

from __future__ import annotations

import numpy as np
import pytest

from fume_agent.health.channel import Calibration, Channel, ChannelSpec
from fume_agent.health.detectors import cusum_threshold

FLOOR, LOAD, WEAR = 0.66, 0.98, 0.7  # % of reference torque: idle friction, a loaded compressor, wear
STOP_S = 60


def _stops(levels: list[tuple[float, float]], rng: np.random.Generator) -> list[np.ndarray]:
    """Each stop: one sample a second, (level for its first half, level for its second half) + noise."""
    return [
        np.repeat([first, second], STOP_S // 2) + 0.03 * rng.standard_normal(STOP_S)
        for first, second in levels
    ]


def _alarms(switching: bool, stops: list[np.ndarray]) -> list:
    emitted: list = []
    spec = ChannelSpec("idle", +1, block_s=5.0, unit="%", sigma_floor=0.1, switching_loads=switching)
    channel = Channel(spec, cusum_threshold(1e5, spec.cusum_k), lambda *s: emitted.append(s))
    t = 0.0
    for stop in stops:
        channel.new_segment()
        for value in stop:
            channel.add(t, float(value), 1.0)
            t += 1.0
        t += 300.0  # driving between stops
    return [s for s in emitted if s[0] == "idle" and s[1] == 1.0]


def test_a_load_that_switches_within_a_stop_widens_the_range_and_wear_above_it_still_alarms():
    rng = np.random.default_rng(3)
    healthy = [(FLOOR, FLOOR), (FLOOR, FLOOR + LOAD), (FLOOR, FLOOR), (FLOOR + LOAD, FLOOR + LOAD)]
    assert _alarms(False, _stops(healthy, rng))  # judged from the floor, the loaded stop is a fault
    assert not _alarms(True, _stops(healthy, rng))
    worn = [*healthy, (FLOOR + WEAR, FLOOR + WEAR + LOAD)]
    (raised, *_) = _alarms(True, _stops(worn, rng))
    assert raised[2] >= 4 * (STOP_S + 300) + STOP_S // 2  # once the compressor loads above the range


def test_the_learned_switching_range_goes_into_the_checkpoint():
    spec = ChannelSpec("idle", +1, block_s=1.0, unit="%", sigma_floor=0.1, switching_loads=True)
    channel = Channel(spec, 10.0, lambda *s: None)
    for i, value in enumerate([FLOOR] * 12 + [FLOOR + LOAD] * 3):
        channel.add(float(i), value, 1.0)
    assert channel.switching_span == pytest.approx(LOAD)
    resumed = Channel(spec, 10.0, lambda *s: None)
    resumed.resume(Calibration.from_json(channel.learned().to_json()))
    assert resumed.switching_span == channel.switching_span and resumed.mean == pytest.approx(FLOOR)
