"""TSC1 and the absorber's load-torque command: the hand packing against the project's DBC (cantools)."""

import pytest

from bus_profiles import load_database
from fume_hil.j1939.override import (
    LoadCommand,
    OverrideMode,
    Tsc1,
    check_load_pgn,
    decode_load,
    decode_tsc1,
    encode_load,
    encode_tsc1,
)


def test_tsc1_packs_as_the_dbc_lays_it_out():
    data = encode_tsc1(Tsc1(OverrideMode.SPEED, 1234.5, None, counter=13, priority=2))
    decoded = load_database().get_message_by_name("TSC1").decode(data, decode_choices=False)
    assert decoded["EngineOverrideControlMode"] == 1
    assert decoded["OverrideControlModePriority"] == 2
    assert decoded["EngineRequestedSpeedSpeedLimit"] == pytest.approx(1234.5)
    assert decoded["EngineRequestedTorqueTorqueLimit"] == 130  # raw 0xFF: not available, scaled
    assert decoded["MessageCounter"] == 13 % 8
    assert decoded["MessageChecksum"] == 15  # not available


def test_tsc1_round_trips_and_not_available_fields_come_back_as_none():
    command = decode_tsc1(encode_tsc1(Tsc1(OverrideMode.TORQUE, None, -12.0, counter=3)))
    assert command == Tsc1(OverrideMode.TORQUE, None, -12.0, 3, 3)
    released = decode_tsc1(encode_tsc1(Tsc1(OverrideMode.DISABLED, None, None, counter=0)))
    assert released.mode is OverrideMode.DISABLED and released.speed_rpm is None
    assert decode_tsc1(b"\x01\x02") is None


def test_load_command_round_trips_and_rejects_what_it_cannot_carry():
    for enabled, torque in ((True, 812.0), (True, -150.0), (False, 0.0)):
        command = decode_load(encode_load(LoadCommand(enabled, torque, 5)))
        assert command == LoadCommand(enabled, torque, 5)
    assert decode_load(b"\xff" * 8) is None  # torque not available
    assert decode_load(b"\x00" * 7) is None


@pytest.mark.parametrize("pgn", [0xFF00, 0xEF01, 0x40000])
def test_the_load_pgn_must_be_pdu1(pgn):
    with pytest.raises(ValueError, match="not a PDU1 PGN"):
        check_load_pgn(pgn)
    check_load_pgn(0xEF00)
