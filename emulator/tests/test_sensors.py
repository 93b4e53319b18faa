"""Sensor realism: each effect measured on what the model reports, seeded and reproducible."""

import math

import numpy as np
import pytest

from bus_profiles import SensorProfile
from emulator.sensors import SensorModel

G = 9.80665


def _measure(profile: SensorProfile, truth=10.0, seconds=60.0, rate_hz=100.0, seed=3, grade=0.0):
    rng = np.random.default_rng(seed)
    model = SensorModel(profile)
    out = []
    for k in range(int(seconds * rate_hz)):
        t = k / rate_hz
        value = truth(t) if callable(truth) else truth
        if model.needs_history:
            model.observe(t, value)
        out.append(model.measure(t, value, grade, rng))
    return np.array(out)


def test_noise_bias_and_scale_error_have_the_configured_statistics():
    values = _measure(SensorProfile(noise_sigma=0.2, bias=0.5, scale_error=0.02))
    assert values.mean() == pytest.approx(10.0 * 1.02 + 0.5, abs=0.01)
    assert values.std() == pytest.approx(0.2, rel=0.05)


def test_extra_quantization_is_coarser_than_the_signal():
    values = _measure(SensorProfile(noise_sigma=0.3, quantization=0.5 / 3.6), truth=12.0)
    steps = np.unique(np.round(values / (0.5 / 3.6), 6))
    assert np.allclose(steps, np.round(steps))


def test_latency_delays_the_value_by_the_configured_time():
    ramp = lambda t: 2.0 * t  # noqa: E731
    values = _measure(SensorProfile(latency_s=0.25), truth=ramp, seconds=5.0)
    assert values[300] == pytest.approx(ramp(3.0 - 0.25), abs=0.021)


def test_stuck_episodes_freeze_the_value_for_their_duration():
    values = _measure(
        SensorProfile(stuck_per_hour=600.0, stuck_s=2.0), truth=lambda t: t, seconds=600.0, rate_hz=10
    )
    frozen = np.concatenate([[False], np.diff(values) == 0, [False]])
    starts = np.flatnonzero(frozen[1:] & ~frozen[:-1])
    ends = np.flatnonzero(~frozen[1:] & frozen[:-1])
    assert 60 <= starts.size <= 140  # 600 an hour over 10 minutes: about 100
    assert (ends - starts).max() <= 2.0 * 10  # each lasts the configured 2 s at most


def test_vibration_adds_a_tone_at_its_frequency():
    values = _measure(SensorProfile(vibration_amplitude=0.1, vibration_hz=11.0), truth=0.0, seconds=20.0)
    spectrum = np.abs(np.fft.rfft(values))
    frequencies = np.fft.rfftfreq(values.size, 1 / 100.0)
    assert abs(frequencies[np.argmax(spectrum[1:]) + 1] - 11.0) < 0.1


def test_a_pitched_accelerometer_reads_gravity_as_if_on_a_slope():
    standing = _measure(SensorProfile(mount_pitch_deg=1.0), truth=0.0, seconds=1.0)
    assert standing.mean() == pytest.approx(G * math.sin(math.radians(1.0)), rel=1e-6)


def test_the_same_seed_gives_the_same_measurements():
    profile = SensorProfile(noise_sigma=0.1, stuck_per_hour=100.0, stuck_s=1.0)
    assert np.array_equal(_measure(profile, seed=9), _measure(profile, seed=9))
    assert not np.array_equal(_measure(profile, seed=9), _measure(profile, seed=10))
