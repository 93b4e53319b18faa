"""The virtual ECUs' frames, decoded by the agent's decoder: what goes out is what comes back."""

import math

import numpy as np
import pytest

from bus_profiles import SensorProfile, load_bus_profile, load_database
from emulator.ecus import SOURCES, GroupEncoder, build_groups
from fume_agent.decoder import J1939Decoder
from fume_hil.j1939 import split_id
from fume_hil.j1939.transport import bam_frames

STATE: dict[str, float] = {}


@pytest.fixture(autouse=True)
def _state(truck_state):
    STATE.clear()
    STATE.update(truck_state)
    STATE.update(
        accel_pedal=0.42,
        indicated_torque_pct=47.3,
        engine_speed_rpm=1612.375,
        speed_mps=12.5,
        accel_mps2=0.31,
        grade=0.02,
        gear=4.0,
        gear_ratio=1.41,
    )


def _frame(arbitration_id, data, timestamp=0.0):
    import can

    return can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=True, timestamp=timestamp)


def _encode(name, sensors=None):
    message = load_database().get_message_by_name(name)
    return message, GroupEncoder(message, sensors or {}).encode(STATE, np.random.default_rng(1))


def test_quantized_values_round_trip_and_missing_signals_are_not_available():
    decoder = J1939Decoder()
    _, data = _encode("CCVS1")
    decoded = decoder.feed(_frame(0x18FEF100, data))
    assert decoded.name == "CCVS1" and decoded.source == 0x00
    assert decoded.values["WheelBasedVehicleSpeed"] == pytest.approx(45.0, abs=1 / 256)
    assert decoded.values["ClutchSwitch"] is None  # an automatic has no clutch switch: sent as 11
    assert decoded.values["BrakeSwitch"] == 0
    _, data = _encode("EEC1")
    values = decoder.feed(_frame(0x0CF00400, data)).values
    assert values["EngineSpeed"] == pytest.approx(1612.375)
    torque = values["ActualEnginePctTorque"] + values["ActualEnginePctTorqueFrac"]
    assert torque == pytest.approx(47.3, abs=1 / 16)  # SPN 4154 adds 1/8 % resolution
    assert values["EngineControlSourceAddress"] is None
    _, data = _encode("VDC2")
    values = decoder.feed(_frame(0x18F0090B, data)).values
    specific_force = 0.31 + 9.80665 * math.sin(math.atan(0.02))
    assert values["LongitudinalAcceleration"] == pytest.approx(specific_force, abs=0.05)


def test_precompiled_packing_matches_cantools_encode_for_every_group():
    for message in load_database().messages:
        encoder = GroupEncoder(message, {})
        raws = encoder.raw_values(STATE, np.random.default_rng(0))
        expected = message.encode(raws, scaling=False, padding=True, strict=False)
        assert encoder.encode(STATE, np.random.default_rng(0)) == expected, message.name


def test_unused_bits_are_ones():
    _, data = _encode("EEC3")
    assert data[5:] == b"\xff\xff\xff"  # bytes 6-8 are not defined in our EEC3


def test_noise_is_seeded_and_reproducible():
    message = load_database().get_message_by_name("CCVS1")

    def frames(seed: int) -> list[bytes]:
        # A fresh encoder per run, as each emulation builds its own: sensors keep state.
        encoder = GroupEncoder(message, {"WheelBasedVehicleSpeed": SensorProfile(noise_sigma=0.5)})
        rng = np.random.default_rng(seed)
        return [encoder.encode(STATE, rng) for _ in range(5)]

    assert frames(7) == frames(7) and len(set(frames(7))) > 1 and frames(7) != frames(8)


def test_ec1_goes_out_by_bam_and_is_reassembled_with_the_reference_torque():
    _, data = _encode("EC1")
    assert len(data) == 40
    decoder = J1939Decoder()
    frames = bam_frames(0xFEE3, data, 0x00)
    results = [decoder.feed(_frame(f.arbitration_id, f.data, f.delay_s)) for f in frames]
    assert results[:-1] == [None] * 6
    assert results[-1].name == "EC1"
    assert results[-1].values["EngineReferenceTorque"] == 1108
    assert results[-1].values["EngineSpeedAtIdlePoint1"] == 700


def test_profile_groups_have_the_profile_rates_and_addresses():
    groups = {group.name: group for group in build_groups(load_bus_profile("lmtv"))}
    assert groups["EEC1"].period_s == 0.02 and split_id(groups["EEC1"].arbitration_id).priority == 3
    assert groups["EBC1"].source_address == 0x0B and groups["ETC1"].source_address == 0x03
    assert groups["EC1"].length == 40


def test_nominal_friction_is_the_healthy_engines_whatever_the_wear():
    # SPN 514 is the ECU's calibration: worn to 1.1x, the plant's friction rises but EEC3 does not.
    worn = {"friction_torque_pct": 5.5, "friction_multiplier": 1.1}
    assert SOURCES["NominalFrictionPctTorque"](worn) == pytest.approx(5.0)
    assert SOURCES["NominalFrictionPctTorque"]({"friction_torque_pct": 5.0}) == 5.0


def test_etc1_reports_the_turbines_speed_through_the_open_converter():
    """SPN 161 is the transmission input shaft: the engine's speed when locked up, the turbine's own
    (here slipping 15 %) when the converter is open, as a real transmission's turbine sensor reads it."""
    STATE.update(lockup_engaged=0.0, engine_speed_rpm=1400.0, turbine_speed_rpm=1190.0)
    _, data = _encode("ETC1")
    values = J1939Decoder().feed(_frame(0x0CF00203, data)).values
    assert values["TransInputShaftSpeed"] == pytest.approx(1190.0, abs=0.125)
    assert values["TorqueConverterLockupEngaged"] == 0
