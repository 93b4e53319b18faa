"""The decoded vehicle state: one layer that the chain feeds and its parts read, holding what they ask for."""

from __future__ import annotations

import math
from dataclasses import replace

from fume_agent.chain import AgentChain
from fume_agent.decoder import Decoded
from fume_agent.economy.monitor import WANTED_GROUPS as ECONOMY_GROUPS
from fume_agent.health import WANTED_GROUPS as HEALTH_GROUPS
from fume_agent.health import merge_wanted
from fume_agent.pipeline import WANTED_GROUPS
from fume_agent.shared_types import AgentConfig
from fume_agent.vehicle_state import VehicleState, mean_of

EEC1 = {"ActualEnginePctTorque": 40.0, "ActualEnginePctTorqueFrac": 0.25, "EngineSpeed": 1500.0}
EC1 = {"EngineReferenceTorque": 2000.0, "EngineMomentOfInertia": 2.5}


def test_the_chains_parts_read_one_state_and_the_decoder_unpacks_what_it_holds():
    chain = AgentChain(AgentConfig())
    state = chain.state
    assert chain.pipeline.state is state and chain.health.state is state and chain.economy.state is state
    assert chain.pipeline.state is chain.health.state is state
    wanted = merge_wanted(WANTED_GROUPS, ECONOMY_GROUPS, HEALTH_GROUPS)
    assert state.wanted == wanted
    assert {layout.name for layout in chain.decoder._index.values() if layout.wanted} == set(wanted)


def test_latest_values_histories_and_the_sender():
    state = VehicleState(WANTED_GROUPS)
    state.feed(Decoded("EEC1", 0xF004, 0x00, 1.0, dict(EEC1)))
    state.feed(Decoded("EEC1", 0xF004, 0x00, 1.01, {**EEC1, "ActualEnginePctTorque": None}))
    state.feed(Decoded("EC1", 0xFEE3, 0x00, 1.02, dict(EC1)))
    state.feed(Decoded("EC1", 0xFEE3, 0x00, 1.03, {**EC1, "EngineReferenceTorque": 0.0}))
    assert state.torque_pct.times == [1.0] and state.torque_pct.values == [40.25]
    assert state.engine_rpm.times == [1.0, 1.01]
    # The latest as received, and the latest available: not-available and a zero reference do not shadow.
    assert state.value("EEC1", "ActualEnginePctTorque") is None
    assert state.engine_torque_pct == 40.25
    assert state.reference_torque_nm == 2000.0
    assert state.value("ETC1", "TransShiftInProcess") is None  # never heard
    assert state.source("EEC1") == 0x00 and state.source("EBC1") is None


def test_a_flag_not_reported_counts_as_set_and_both_brake_sources_count():
    state = VehicleState(WANTED_GROUPS)
    etc1 = {"TransShiftInProcess": None, "TorqueConverterLockupEngaged": 1.0}
    state.feed(Decoded("ETC1", 0xF002, 0x03, 1.0, etc1))
    assert state.shifting.at(1.0) == 1.0 and state.unlocked.at(1.0) == 0.0
    state.feed(Decoded("EBC1", 0xF001, 0x0B, 1.0, {"BrakePedalPosition": 0.0, "EBSBrakeSwitch": 0.0}))
    state.feed(Decoded("CCVS1", 0xFEF1, 0x00, 2.0, {"BrakeSwitch": 1.0, "WheelBasedVehicleSpeed": 50.0}))
    assert state.braking.times == [1.0, 2.0] and state.braking.any_above(1.5, 2.5, 0.5)
    assert not state.braking.any_above(0.0, 1.5, 0.5)


def test_a_resumed_reference_torque_stands_until_ec1_is_heard():
    chain = AgentChain(AgentConfig())
    chain.pipeline.resume(replace(chain.pipeline.learned(), reference_torque_nm=1234.0))
    assert chain.pipeline.reference_torque_nm == 1234.0 and chain.state.reference_torque_nm is None
    chain.state.feed(Decoded("EC1", 0xFEE3, 0x00, 1.0, dict(EC1)))
    assert chain.pipeline.reference_torque_nm == 2000.0


def test_mean_of_a_derived_signal_is_the_mean_of_its_samples_in_the_window():
    state = VehicleState(WANTED_GROUPS)
    for t, pitch in ((1.0, 1.0), (1.1, 2.0), (1.2, 4.0)):
        state.feed(Decoded("SSI", 0xF010, 0xE2, t, {"PitchAngle": pitch, "PitchAngleFigureOfMerit": 0.0}))
    slope = mean_of(state.pitch_deg, 1.05, 1.25, lambda p: math.tan(math.radians(p)))
    assert slope == (math.tan(math.radians(2.0)) + math.tan(math.radians(4.0))) / 2
    assert mean_of(state.pitch_deg, 2.0, 3.0, math.tan) is None
