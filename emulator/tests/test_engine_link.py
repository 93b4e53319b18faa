"""The emulator's side of engine in the loop, fed with frames the engine ECU's own encoders build."""

import itertools
import math

import numpy as np
import pytest

from bus_profiles import load_bus_profile
from emulator.ecus import build_groups
from emulator.engine.link import EngineLink, LinkSettings
from emulator.engine.split import engine_side
from emulator.vehicles import load_vehicle
from fume_hil.j1939.ids import split_id
from fume_hil.j1939.override import PGN_TSC1, OverrideMode, decode_load, decode_tsc1
from fume_hil.j1939.transport import bam_frames

PERIOD = 0.02


@pytest.fixture(scope="module")
def engine_groups():
    return {group.name: group for group in build_groups(engine_side(load_bus_profile("lmtv")))}


def _engine_state(rpm: float = 1400.0, indicated_pct: float = 52.25, friction_pct: float = 8.0) -> dict:
    state = dict(load_vehicle("lmtv").parameters_for(1500.0))
    state.update(
        engine_speed_rpm=rpm,
        indicated_torque_pct=indicated_pct,
        driver_demand_pct=indicated_pct,
        friction_torque_pct=friction_pct,
        max_available_pct=110.0,
        accel_pedal=0.5,
        fuel_rate_lph=21.3,
        speed_mps=10.0,
        distance_m=100.0,
        fuel_used_l=0.1,
        grade=0.0,
    )
    return state


def _feed(link: EngineLink, groups, state: dict, at: float, names=("EEC1", "EEC3", "LFE1")) -> None:
    rng = np.random.default_rng(0)
    for name in names:
        group = groups[name]
        link.receive(group.arbitration_id, group.encoder.encode(state, rng), at)


def _ready_link(groups, at: float = 100.0, **settings) -> EngineLink:
    link = EngineLink(LinkSettings(eec1_period_s=PERIOD, **settings))
    state = _engine_state()
    _feed(link, groups, state, at)
    ec1 = groups["EC1"]
    for _, arbitration_id, data in bam_frames(ec1.pgn, ec1.encoder.encode(state, None), 0x00):
        link.receive(arbitration_id, data, at)
    return link


def test_net_torque_and_fuel_come_from_eec1_eec3_ec1_and_lfe1(engine_groups):
    link = EngineLink(LinkSettings(eec1_period_s=PERIOD))
    _feed(link, engine_groups, _engine_state(), 1.0)
    assert not link.ready  # no reference torque before EC1
    link = _ready_link(engine_groups)
    assert link.ready
    reference = load_vehicle("lmtv").plant_parameters["ref_torque_nm"]
    assert link.data.reference_nm == reference
    # The profile's sensor noise (1.5 rpm, 0.4 %, 0.2 L/h) on top of each SPN's resolution.
    data = link.data
    assert data.speed_rpm == pytest.approx(1400.0, abs=6.0)
    assert data.actual_pct == pytest.approx(52.25, abs=1.6) and data.actual_pct % 0.125 == 0
    assert data.friction_pct == 8.0
    # EEC1's actual torque with its eighths (SPN 4154), less EEC3's nominal friction (whole percent).
    assert link.torque_nm == pytest.approx((data.actual_pct - 8.0) * reference / 100.0)
    state = {}
    link.overlay(state, 0.5)
    assert state["fuel_rate_lph"] == data.fuel_lph == pytest.approx(21.3, abs=0.8)
    assert state["fuel_used_l"] == pytest.approx(data.fuel_lph * 0.5 / 3600)
    assert state["engine_torque_nm"] == link.torque_nm


def test_frames_from_another_source_are_not_the_engine(engine_groups):
    link = EngineLink(LinkSettings(eec1_period_s=PERIOD))
    group = engine_groups["EEC1"]
    link.receive(group.arbitration_id | 0x05, group.encoder.encode(_engine_state(), None), 1.0)
    assert link.data.speed_rpm is None


def test_speed_absorber_gets_the_vehicle_speed_then_the_release_when_eec1_stops(engine_groups):
    link = _ready_link(engine_groups, at=100.0)
    (frame,) = link.commands(0.0, 1333.0, 100.0)
    assert split_id(frame.arbitration_id).pgn == PGN_TSC1 and split_id(frame.arbitration_id).destination == 0
    command = decode_tsc1(frame.data)
    assert command.mode is OverrideMode.SPEED and command.speed_rpm == 1333.0
    link.supervise(0.01, now=100.035, caught_up_to=100.035)  # late, but within two periods
    assert link.fault is None
    link.supervise(0.02, now=100.045, caught_up_to=100.045)
    assert link.fault is not None and link.fault.startswith("EEC1 silent for 45 ms")
    assert link.torque_nm == 0.0  # the vehicle no longer runs on the stale torque
    assert decode_tsc1(link.commands(0.03, 1333.0, 100.05)[0].data).mode is OverrideMode.DISABLED
    assert not link.release_done(0.5) and link.release_done(1.02)


def test_a_stall_of_our_own_is_not_the_engine_falling_silent(engine_groups):
    link = _ready_link(engine_groups, at=100.0)
    link.commands(0.0, 1400.0, 100.0)
    # Half a second since the last EEC1 on the wall clock, but the bus was only read up to 10 ms after it.
    link.supervise(0.01, now=100.5, caught_up_to=100.01)
    assert link.fault is None


def test_implausible_engine_data_releases_after_a_while(engine_groups):
    link = _ready_link(engine_groups, at=100.0, implausible_for_s=0.5)
    for step in range(60):
        t = 0.01 * step
        link.commands(t, 900.0, 100.0 + t)  # the vehicle wants 900 rpm, the engine reports 1400
        _feed(link, engine_groups, _engine_state(rpm=1400.0), 100.0 + t, names=("EEC1",))
        link.supervise(t, 100.0 + t, 100.0 + t)
        if link.fault:
            break
    assert link.fault is not None and "implausible for 0.5 s" in link.fault
    assert link.released_at == pytest.approx(0.5, abs=0.011)


def test_torque_absorber_closes_the_speed_loop_and_ramps_off_when_released(engine_groups):
    link = _ready_link(engine_groups, at=100.0, absorber="torque", release_s=1.0)
    (frame,) = link.commands(0.0, 1350.0, 100.0)
    load = decode_load(frame.data)
    # Engine at 1400, vehicle wants 1350: more than the engine's torque, to pull it down.
    assert load.enabled and load.torque_nm > link.torque_nm
    link.supervise(0.01, now=100.1, caught_up_to=100.1)
    assert link.fault is not None
    ramp = []
    for step in range(0, 120):
        t = 0.01 + 0.01 * step
        frames = {split_id(f.arbitration_id).pgn: f.data for f in link.commands(t, 1350.0, 100.1 + t)}
        assert decode_tsc1(frames[PGN_TSC1]).mode is OverrideMode.DISABLED
        ramp.append(decode_load(frames[0xEF00]))
    torques = [command.torque_nm for command in ramp]
    assert torques[0] == pytest.approx(load.torque_nm, abs=1.0 + load.torque_nm / 100)
    assert all(b <= a for a, b in itertools.pairwise(torques))
    assert ramp[-1] == (False, 0.0, ramp[-1].counter)


def test_command_to_response_delay_is_the_lag_that_best_matches(engine_groups):
    link = _ready_link(engine_groups, at=0.0)
    lag = 0.065
    for step in range(500):
        t = 0.01 * step
        link.commands(t, 1400.0 + 200.0 * math.sin(2.0 * t), t)
        if step % 2 == 0:  # EEC1 every 20 ms, reporting the speed commanded `lag` ago
            state = _engine_state(rpm=1400.0 + 200.0 * math.sin(2.0 * (t - lag)))
            _feed(link, engine_groups, state, t, names=("EEC1",))
        link.supervise(t, t, t)
    figures = link.period_figures(5.0)
    assert figures["loop_response_delay_ms"] == pytest.approx(1e3 * lag, abs=5.0)
    assert figures["loop_too_slow"] == 0.0
    assert link.fault is None
