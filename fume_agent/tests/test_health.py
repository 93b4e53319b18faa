"""Health monitor units: the CUSUM's false-alarm rate and delay on synthetic data, streaming equals batch,
alarms that clear, channel onsets, a healthy range's edge, the force balance's frozen accelerometer
offset and its grade source, the learned fuel map and oil law, and DM1 into the DTC list."""

from __future__ import annotations

import math

import can
import numpy as np
import pytest

from fume_agent.decoder import Decoded, J1939Decoder
from fume_agent.estimators.road_load import G, RoadLoad
from fume_agent.health import HealthConfig, HealthMonitor
from fume_agent.health.channel import Channel, ChannelSpec
from fume_agent.health.detectors import (
    cusum,
    cusum_arl0,
    cusum_threshold,
    shewhart,
    shewhart_threshold,
)
from fume_agent.health.dtc import DtcTracker
from fume_agent.health.force_balance import ForceSample, force_balance_residual, force_balance_sensitivity
from fume_agent.health.fuel import BIN_SAMPLES, FuelMap
from fume_agent.health.monitor import FREEZE_EXCITATION_S, REFERENCE_LAG_S
from fume_agent.health.thermal import OilPressureLaw
from fume_agent.shared_types import Estimate
from fume_hil.j1939.dm1 import Dtc, Lamps, encode_dm1
from fume_hil.j1939.ids import PGN_DM1, frame_id
from fume_hil.j1939.transport import bam_frames


def _raises(alarm: np.ndarray) -> int:
    return int(np.count_nonzero(alarm[1:] & ~alarm[:-1]) + alarm[0])


def test_threshold_inverts_siegmunds_arl0():
    h = cusum_threshold(10_000, 0.5)
    assert cusum_arl0(h, 0.5) == pytest.approx(10_000, rel=1e-6)
    with pytest.raises(ValueError):
        cusum_threshold(0.5, 0.5)


def test_false_alarm_rate_on_healthy_noise_matches_the_stated_arl0():
    arl0 = 500.0
    h = cusum_threshold(arl0, 0.5)
    z = np.random.default_rng(1).standard_normal(400_000)
    _, alarm, _, _ = cusum(z, 0.5, h)
    # Each alarm holds about h/k samples before it can rise again, a few percent of the run length.
    assert 0.7 * len(z) / arl0 <= _raises(alarm) <= 1.2 * len(z) / arl0


def test_delay_for_a_one_sigma_shift_is_what_the_cusum_promises():
    h = cusum_threshold(72_000, 0.5)
    rng = np.random.default_rng(2)
    delays = []
    for _ in range(200):
        z = rng.standard_normal(200) + 1.0  # the change is there from the start
        _, alarm, run, _ = cusum(z, 0.5, h)
        first = int(np.argmax(alarm))
        assert alarm[first]
        delays.append(first + 1)
        assert run[first] <= first + 1  # the onset estimate is not before the data
    # Siegmund's out-of-control run length for a drift of δ − k = 0.5 per sample.
    b = h + 1.166
    expected = (math.exp(-2 * 0.5 * b) + 2 * 0.5 * b - 1) / (2 * 0.5**2)
    assert np.mean(delays) == pytest.approx(expected, rel=0.2)


def test_streaming_in_chunks_equals_one_batch():
    z = np.random.default_rng(3).standard_normal(5000) + np.r_[np.zeros(2500), np.full(2500, 0.8)]
    g_all, alarm_all, run_all, end_all = cusum(z, 0.5, 6.0)
    state, pieces = None, []
    for chunk in np.array_split(z, 37):
        g, alarm, run, state = cusum(chunk, 0.5, 6.0, state)
        pieces.append((g, alarm, run))
    assert np.array_equal(np.concatenate([p[0] for p in pieces]), g_all)
    assert np.array_equal(np.concatenate([p[1] for p in pieces]), alarm_all)
    assert np.array_equal(np.concatenate([p[2] for p in pieces]), run_all)
    assert state == end_all


def test_alarm_clears_when_the_condition_does():
    h = 8.0
    z = np.r_[np.zeros(100), np.full(100, 2.0), np.zeros(100)] - 0.0
    _, alarm, _, _ = cusum(z, 0.5, h)
    assert not alarm[:100].any()
    assert alarm[100 + 10]  # (2 − 0.5)·6 > 8
    assert alarm[199]
    # Back at the healthy mean, g falls by k per sample from h: it clears after h/k samples.
    assert alarm[200 + int(h / 0.5) - 2] and not alarm[200 + int(h / 0.5)]


def test_cusum_beats_a_fixed_threshold_at_the_same_false_alarm_rate():
    arl0 = 72_000.0
    shift = 1.5
    rng = np.random.default_rng(4)
    h, limit = cusum_threshold(arl0, 0.5), shewhart_threshold(arl0)
    cusum_delays, fixed_delays = [], []
    for _ in range(100):
        z = rng.standard_normal(2000) + shift
        cusum_delays.append(int(np.argmax(cusum(z, 0.5, h)[1])))
        fixed_delays.append(int(np.argmax(shewhart(z, limit))))
    assert np.mean(cusum_delays) < 0.25 * np.mean(fixed_delays)


def _channel(emitted: list, **overrides) -> Channel:
    spec = ChannelSpec("test", +1, block_s=1.0, unit="u", sigma_floor=0.01, calibration_blocks=20)
    spec = ChannelSpec(**{**spec.__dict__, **overrides})
    return Channel(spec, cusum_threshold(10_000, spec.cusum_k), lambda *sample: emitted.append(sample))


def test_channel_calibrates_then_raises_with_onset_and_severity_then_clears():
    emitted: list = []
    channel = _channel(emitted)
    rng = np.random.default_rng(5)
    # 10 samples of 0.1 s per block; a shift of 0.5 (about 1.6 block sigmas) from t = 100 s to 200 s.
    t = np.arange(0.0, 400.0, 0.1)
    values = rng.standard_normal(t.size) + np.where((t >= 100) & (t < 200), 0.5, 0.0)
    for ti, vi in zip(t, values, strict=True):
        channel.add(float(ti), float(vi), 0.1)
    (calibration,) = [s for s in emitted if s[0] == "calibration/test"]
    assert calibration[3]["sigma"] == pytest.approx(1 / math.sqrt(10), rel=0.4)
    alarms = [s for s in emitted if s[0] == "test"]
    raised = alarms[0]
    assert raised[1] == 1.0 and 100 <= raised[2] <= 130
    assert 90 <= raised[3]["onset_s"] <= 110
    assert raised[3]["severity"] == pytest.approx(0.5, abs=0.25)
    assert raised[3]["confidence"] > 0.99
    assert alarms[-1][1] == 0.0 and 200 <= alarms[-1][2] <= 260
    assert channel.raised == 1


def test_a_healthy_range_is_judged_from_its_edge_so_anywhere_inside_stays_quiet():
    """A regulated temperature calibrated at light load (85) that the load may carry up to the band's
    top (96): the same blocks raise an alarm against the level but not against the edge, and a climb
    past the edge (a stuck thermostat) still does."""
    rng = np.random.default_rng(8)

    def run(edge: float | None, top: float) -> list:
        emitted: list = []
        spec = ChannelSpec("coolant", +1, block_s=1.0, unit="K", sigma_floor=1.0, calibration_blocks=10)
        channel = Channel(spec, cusum_threshold(10_000, spec.cusum_k), lambda *s: emitted.append(s), edge)
        t = np.arange(0.0, 300.0, 0.5)
        level = np.where(t < 20, 85.0, np.minimum(85.0 + 0.5 * (t - 20), top))
        for ti, vi in zip(t, level + 0.3 * rng.standard_normal(t.size), strict=True):
            channel.add(float(ti), float(vi), 0.5)
        return [s for s in emitted if s[0] == "coolant" and s[1] == 1.0]

    assert run(None, 95.0)  # from the level, a heavy load looks like a fault
    assert not run(96.0, 95.0)
    (raised, *_) = run(96.0, 110.0)
    assert 42 < raised[2] <= 52  # after the edge is passed (t = 42 s), within ten blocks


def test_recalibrating_under_a_new_model_moves_the_healthy_level_not_the_alarm():
    """A reference that moved by 0.8 (a better-learned road load) re-judges the calibration's samples:
    the channel then stays quiet on the new model's healthy level, where the old level would alarm,
    and a real shift on top of it is still found."""
    rng = np.random.default_rng(11)

    def run(recalibrate: bool, shift: float) -> list:
        emitted: list = []
        channel = _channel(emitted)
        t = np.arange(0.0, 200.0, 0.1)
        noise = rng.standard_normal(t.size)
        calibration = [(float(ti), float(ni), 0.1, None) for ti, ni in zip(t[:200], noise[:200], strict=True)]
        for sample in calibration:
            channel.add(*sample)
        assert not channel.calibrating
        if recalibrate:
            channel.recalibrate([(ti, value - 0.8, weight, None) for ti, value, weight, _ in calibration])
        for ti, ni in zip(t[200:], noise[200:], strict=True):
            channel.add(float(ti), float(ni) - 0.8 + (shift if ti >= 100 else 0.0), 0.1)
        return [s for s in emitted if s[0] == "test" and s[1] == 1.0]

    assert not run(recalibrate=True, shift=0.0)
    assert not run(recalibrate=False, shift=0.8)  # the old level hides the shift ...
    assert run(recalibrate=False, shift=1.6)  # ... or reports the model's move as one
    (raised, *_) = run(recalibrate=True, shift=0.8)
    assert 100 <= raised[2] <= 130


def test_a_block_far_from_the_calibrations_operating_point_weighs_less():
    """With a parameter uncertain to 1 unit, a block whose sensitivity to it differs from the
    calibration's by 3 has its healthy spread widened to sqrt(sigma² + 3²): the same offset scores less."""
    emitted: list = []
    channel = _channel(emitted, calibration_blocks=10)
    rng = np.random.default_rng(2)
    for i in range(100):
        channel.add(i * 0.1, float(rng.normal(0.0, 0.3)), 0.1, np.array([0.0]))
    channel.parameter_sigma = np.array([1.0])
    sigma = channel.sigma
    assert sigma is not None
    for sensitivity, expected in ((0.0, sigma), (3.0, math.sqrt(sigma**2 + 9.0))):
        for i in range(10):
            channel.add(10.0 + i * 0.1, 2.0, 0.1, np.array([sensitivity]))
        z = [s for s in emitted if s[0] == "residual/test"][-1][1]
        assert z == pytest.approx((2.0 - channel.mean) / expected, rel=1e-9)


def test_force_balance_sensitivity_is_the_residuals_change_per_kilogram_and_per_newton():
    mass, reference, efficiency, rotating = 20_000.0, 2500.0, 0.97, 800.0
    speed, rpm, accel, grade = 22.0, 1150.0, 0.2, 0.03
    load = RoadLoad(mass, 1200.0, 5.0, 3.5)
    args = (accel, speed, grade, 60.0, 8.0, rpm, reference, 3.0, efficiency, rotating)
    base = force_balance_residual(load, *args)
    heavier = force_balance_residual(RoadLoad(mass + 100.0, 1200.0, 5.0, 3.5), *args)
    draggier = force_balance_residual(RoadLoad(mass, 1300.0, 5.0, 3.5), *args)
    per_kg, per_n = force_balance_sensitivity(accel, speed, grade, rpm, reference, efficiency)
    assert base - heavier == pytest.approx(100.0 * per_kg, rel=1e-9)
    assert base - draggier == pytest.approx(100.0 * per_n, rel=1e-9)


def test_force_balance_holds_the_accelerometer_offset_it_was_frozen_with():
    """The published grade has the offset estimate of the moment taken out; with the frozen one put back,
    a drifting estimate moves nothing, and without it the residual moves by m·Δoffset."""
    mass, rotating, reference, efficiency = 20_000.0, 800.0, 2500.0, 0.97
    load = RoadLoad(mass, 1200.0, 5.0, 3.5, accel_offset_mps2=0.006)
    speed, rpm, accel, road_sin = 22.0, 1150.0, 0.02, 0.01
    ratio = rpm * (2 * math.pi / 60) / speed
    force = (
        (mass + rotating + 3.0 * ratio**2) * accel
        + 1200.0
        + 5.0 * speed
        + 3.5 * speed**2
        + mass * G * road_sin
    )
    torque_pct = 100 * force / (ratio * efficiency * reference) + 8.0

    def residual(offset: float, held: bool) -> float:
        # The accelerometer reads the same; the published grade carries the estimate's change.
        grade = math.tan(math.asin(road_sin - (offset - 0.006) / G))
        args = (load, accel, speed, grade, torque_pct, 8.0, rpm, reference, 3.0, efficiency, rotating)
        return force_balance_residual(*args, offset if held else 0.006)

    assert residual(0.006, True) == pytest.approx(0.0, abs=1e-9)
    assert residual(0.009, True) == pytest.approx(0.0, abs=1e-9)
    drift_pct = 100 * mass * 0.003 / (ratio * efficiency * reference)
    assert residual(0.009, False) == pytest.approx(drift_pct, rel=1e-6)


def _force_samples(ssi: dict[str, float | None] | None, ssi_until_s: float = 4.0) -> tuple[ForceSample, ...]:
    """What a calibrating force balance keeps of one instant (t = 2 s, locked in gear at 15 m/s, the
    estimator's grade 1 % with its offset estimate 0.02 m/s²), given SSI's reading until ``ssi_until_s``."""
    monitor = HealthMonitor(lambda *sample: None, HealthConfig(0.9, 300.0))
    monitor.road_load = RoadLoad(9000.0, 900.0, 20.0, 3.0, 0.02)
    groups = {
        "EC1": {"EngineReferenceTorque": 1100.0, "EngineMomentOfInertia": 2.5},
        "ETC1": {"TransShiftInProcess": 0.0, "TorqueConverterLockupEngaged": 1.0},
        "EBC1": {"BrakePedalPosition": 0.0, "EBSBrakeSwitch": 0.0},
        "EEC1": {"ActualEnginePctTorque": 40.0, "ActualEnginePctTorqueFrac": 0.0, "EngineSpeed": 1500.0},
        "EEC3": {"NominalFrictionPctTorque": 5.0},
    }
    for t in np.arange(0.0, 4.0, 0.05).tolist():
        for name, values in groups.items():
            monitor.on_group(Decoded(name, 0, 0, t, values))
        if ssi is not None and t < ssi_until_s:
            monitor.on_group(Decoded("SSI", 0, 0, t, ssi))
    monitor.on_estimate(Estimate("accelerometer_offset_mps2", 0.02, 4.0, 2.0))
    for name, value in (("accel_mps2", 0.1), ("speed_mps", 15.0), ("grade", 0.01)):
        monitor.on_estimate(Estimate(name, value, 4.0, 2.0))
    return monitor.learned().force_balance.calibration_inputs


def test_force_balance_takes_the_slope_sensors_grade_where_the_bus_has_one():
    """SSI's trusted pitch replaces the estimator's grade, with no accelerometer offset taken out of it;
    an untrusted pitch (figure of merit 1) is not used, and once a slope sensor has been heard an
    instant without its reading is not judged on the other grade."""
    (estimated,) = _force_samples(None)
    assert (estimated.grade, estimated.accel_offset_mps2) == (0.01, 0.02)
    (untrusted,) = _force_samples({"PitchAngle": 2.0, "PitchAngleFigureOfMerit": 1.0})
    assert (untrusted.grade, untrusted.accel_offset_mps2) == (0.01, 0.02)
    (slope,) = _force_samples({"PitchAngle": 2.0, "PitchAngleFigureOfMerit": 0.0})
    assert slope.grade == pytest.approx(math.tan(math.radians(2.0)), rel=1e-12)
    assert slope.accel_offset_mps2 == 0.0
    assert _force_samples({"PitchAngle": 2.0, "PitchAngleFigureOfMerit": 0.0}, ssi_until_s=1.0) == ()


def test_fuel_map_learns_a_smooth_map_then_each_bin_its_factor_and_sees_worn_injectors():
    def fuel(rpm: float, pct: float, worn: float = 1.0) -> float:
        return 0.5 + 0.002 * rpm + worn * 0.02 * pct * rpm / 100 * (1 + 0.3 / (pct / 100 + 0.05))

    fuel_map = FuelMap()
    rng = np.random.default_rng(6)
    for rpm, pct in zip(rng.uniform(900, 1600, 3000), rng.uniform(10, 50, 3000), strict=True):
        fuel_map.learn(rpm, pct, fuel(rpm, pct))
    fuel_map.fit()
    assert fuel_map.predict(1200, 30) == pytest.approx(fuel(1200, 30), rel=0.02)
    # Far from the fit (motorway speed, high load) a bin first learns its factor, then judges.
    for _ in range(BIN_SAMPLES):
        assert fuel_map.residual_pct(2150, 85, fuel(2150, 85)) is None
    assert fuel_map.residual_pct(2150, 85, fuel(2150, 85)) == pytest.approx(0.0, abs=1e-9)
    excess = 100 * (fuel(2150, 85, worn=1.05) / fuel(2150, 85) - 1)
    assert fuel_map.residual_pct(2150, 85, fuel(2150, 85, worn=1.05)) == pytest.approx(excess, abs=0.01)


def test_oil_law_follows_speed_and_temperature_and_sees_a_worn_pump():
    def pressure(rpm: float, oil: float) -> float:
        return 360 * (rpm / 2600) ** 0.6 * math.exp(0.35 * (100 - oil) / 29)

    law = OilPressureLaw()
    rng = np.random.default_rng(7)
    for rpm, oil in zip(rng.uniform(700, 2400, 600), rng.uniform(85, 100, 600), strict=True):
        law.learn(rpm, oil, pressure(rpm, oil))
    assert law.fitted
    assert law.residual_pct(1500, 95, pressure(1500, 95)) == pytest.approx(0.0, abs=0.5)
    assert law.residual_pct(1500, 108, 0.6 * pressure(1500, 108)) == pytest.approx(-40, abs=1.5)
    assert law.residual_pct(1500, 130, pressure(1500, 130)) is None  # far outside what it learned


def test_dtc_list_follows_each_ecus_dm1_by_frame_and_by_bam():
    tracker = DtcTracker()
    decoder = J1939Decoder()
    decoder.raw_handlers[PGN_DM1] = lambda *args: changes.extend(tracker.on_dm1(*args))
    changes: list = []

    def send(payload: bytes, t: float, source: int = 0x00) -> None:
        if len(payload) == 8:
            frames = [(frame_id(PGN_DM1, source), payload)]
        else:
            frames = [(f.arbitration_id, f.data) for f in bam_frames(PGN_DM1, payload, source)]
        for arbitration_id, data in frames:
            decoder.feed(can.Message(timestamp=t, arbitration_id=arbitration_id, data=data))

    amber = Lamps(amber_warning=1)
    send(encode_dm1(Lamps(), []), 1.0)
    send(encode_dm1(amber, [Dtc(110, 16, 1)]), 2.0)
    send(encode_dm1(Lamps(red_stop=1, amber_warning=1), [Dtc(110, 16, 1), Dtc(100, 18, 2)]), 3.0)
    send(encode_dm1(Lamps(), []), 1.5, source=0x03)  # another ECU with nothing to report
    assert {(d.spn, d.fmi, d.occurrence) for d in tracker.active.values()} == {(110, 16, 1), (100, 18, 2)}
    assert tracker.lit() == {"mil": False, "red_stop": True, "amber_warning": True, "protect": False}
    send(encode_dm1(amber, [Dtc(100, 18, 2)]), 4.0)
    cleared = [c for c in changes if not c.active]
    assert [(c.dtc.spn, c.dtc.fmi, c.dtc.since_s) for c in cleared] == [(110, 16, 2.0)]
    assert [(c.dtc.spn, c.active) for c in changes] == [(110, True), (100, True), (110, False)]
    # A DM1 of any length is read as far as it goes: a DTC cut off by the length is not available.
    cut = encode_dm1(amber, [Dtc(100, 18, 2), Dtc(110, 16, 1)])[:9]
    decoder.feed(can.Message(timestamp=5.0, arbitration_id=frame_id(PGN_DM1, 0), data=cut))
    assert [(d.spn, d.fmi) for d in tracker.active.values()] == [(100, 18)]
    # One that breaks the rules (a legacy conversion method) is counted, never raised, and the list stands.
    legacy = bytearray(encode_dm1(amber, [Dtc(110, 16, 1)]))
    legacy[5] |= 0x80
    decoder.feed(can.Message(timestamp=6.0, arbitration_id=frame_id(PGN_DM1, 0), data=bytes(legacy)))
    assert tracker.counters["dm1_malformed"] == 1 and tracker.counters.total() == 8
    assert len(tracker.active) == 1


def test_the_force_balance_reference_holds_through_an_alarm_without_keeping_every_load_it_skips():
    """An hour of excitation under an alarm: the reference stays the one taken before it, the lagged
    loads kept stay within REFERENCE_LAG_S, and once quiet the reference is the estimator's of
    REFERENCE_LAG_S ago, exactly as if every load had been kept."""
    monitor = HealthMonitor(lambda *sample: None, HealthConfig(0.9, 300.0))
    channel = monitor.channels["force_balance"]

    def drive(start_s: float, end_s: float) -> None:
        for excitation in np.arange(start_s, end_s, 1.0):
            for name, value in (("mass_kg", 9000.0 + excitation), ("c1_n", 900.0), ("c2_n_per_mps", 20.0)):
                monitor.on_estimate(Estimate(name, value, excitation, excitation, (value - 50, value + 50)))
            monitor.on_estimate(Estimate("c3_n_per_mps2", 3.0, excitation, excitation))
            monitor.on_estimate(Estimate("valid_excitation_s", float(excitation), excitation, excitation))

    drive(0.0, FREEZE_EXCITATION_S + 300.0)
    assert monitor.road_load is not None
    held = monitor.road_load
    channel.alarm = True
    drive(FREEZE_EXCITATION_S + 300.0, FREEZE_EXCITATION_S + 3900.0)
    assert monitor.road_load is held
    assert len(monitor._loads) <= REFERENCE_LAG_S + 2
    channel.alarm = False
    now = FREEZE_EXCITATION_S + 3900.0
    drive(now, now + 1.0)
    assert monitor.road_load.mass_kg == pytest.approx(9000.0 + now - REFERENCE_LAG_S, abs=1.0)
