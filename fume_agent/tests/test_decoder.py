import can

from fume_agent.decoder import J1939Decoder
from fume_hil.j1939.transport import bam_frames


def _frame(arbitration_id, data, extended=True, **kwargs):
    return can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=extended, **kwargs)


def test_pgn_index_ignores_priority():
    decoder = J1939Decoder()
    data = bytes([0xFF, 0x00, 0x32, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF])  # CCVS1: 50 km/h, rest n/a
    for arbitration_id in (0x18FEF1EE, 0x0CFEF1EE, 0x1CFEF1EE):
        decoded = decoder.feed(_frame(arbitration_id, data))
        assert decoded.name == "CCVS1" and decoded.values["WheelBasedVehicleSpeed"] == 50.0
    assert decoded.source == 0xEE


def test_every_source_is_decoded_and_claims_go_to_the_hook():
    decoder = J1939Decoder()
    claims = []
    decoder.on_claim = lambda *claim: claims.append(claim)
    data = bytes([0xFF, 0x00, 0x32, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF])
    sources = [decoder.feed(_frame(0x18FEF100 | sa, data)).source for sa in (0x00, 0x17, 0xEE)]
    assert sources == [0x00, 0x17, 0xEE]
    name = (0x2A000).to_bytes(8, "little")
    for sa in (0x00, 0x00, 0xFE):  # the same NAME twice, then a Cannot Claim: all told, none refused
        decoder.feed(_frame(0x18EEFF00 | sa, name, timestamp=1.0))
    assert claims == [(0x00, 0x2A000, 1.0), (0x00, 0x2A000, 1.0), (0xFE, 0x2A000, 1.0)]
    assert decoder.feed(_frame(0x18FEF100, data)).source == 0x00 and decoder.malformed() == 0


def test_not_available_and_error_codes_become_none():
    decoder = J1939Decoder()
    # EEC1 engine speed 0xFFFF (n/a) and 0xFE00 (error); actual torque 0xFB (reserved).
    for speed in (b"\xff\xff", b"\x00\xfe"):
        data = b"\xff\xff\xfb" + speed + b"\xff\xff\xff"
        values = decoder.feed(_frame(0x0CF00400, data)).values
        assert values["EngineSpeed"] is None and values["ActualEnginePctTorque"] is None


def test_malformed_traffic_is_counted_never_raised():
    decoder = J1939Decoder()
    frames = [
        _frame(0x123, bytes(8), extended=False),  # an 11-bit frame on a J1939 bus
        _frame(0x0, b"", is_error_frame=True),
        _frame(0x1CEBFF00, bytes([1, 2, 3, 4, 5, 6, 7, 8])),  # TP.DT with no BAM announced
        _frame(0x18FF1234, bytes(8)),  # a proprietary PGN our DBC does not know
        _frame(0x18EEFF00, bytes(8)),  # an address claim: network management, not malformed
    ]
    assert all(decoder.feed(frame) is None for frame in frames)
    report = decoder.report()
    assert report["not_j1939"] == 1
    assert report["error_frames"] == 1
    assert report["tp_dt_without_session"] == 1
    assert report["unknown_pgn"] == 1
    assert report["network_management"] == 1
    assert decoder.malformed() == 3


def test_unpacking_agrees_with_cantools_decode_on_random_data():
    import random

    from bus_profiles import load_database
    from fume_hil.j1939.raw import valid_max

    decoder = J1939Decoder()
    for message in load_database().messages:
        for _ in range(50):
            data = bytes(random.getrandbits(8) for _ in range(message.length))
            raw = message.decode(data, decode_choices=False, scaling=False)
            decoded = decoder._decode(_pgn(message), 0x00, 0.0, data)
            for signal in message.signals:
                expected = raw[signal.name] * signal.scale + signal.offset
                if raw[signal.name] > valid_max(signal.length):
                    expected = None
                assert decoded.values[signal.name] == expected, (message.name, signal.name)


def _pgn(message):
    from fume_hil.j1939 import split_id

    return split_id(message.frame_id).pgn


def test_a_decoder_can_be_told_which_groups_and_signals_to_unpack():
    decoder = J1939Decoder(wanted={"CCVS1": ("WheelBasedVehicleSpeed",)})
    data = bytes([0xFF, 0x00, 0x32, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF])
    decoded = decoder.feed(_frame(0x18FEF100, data))
    assert decoded.values == {"WheelBasedVehicleSpeed": 50.0}
    assert decoder.feed(_frame(0x0CF00400, bytes(8))) is None  # EEC1: not wanted, counted
    assert decoder.report()["not_wanted"] == 1 and decoder.malformed() == 0


def test_a_group_of_another_length_is_decoded_as_far_as_it_goes():
    decoder = J1939Decoder(wanted={"EEC1": ("ActualEnginePctTorque", "EngineSpeed")})
    eec1 = bytes([0xFF, 0x7D, 0xA0, 0x80, 0x25, 0xFF, 0xFF, 0xFF])  # 35 %, 1200 rpm (bytes 4-5)
    for _ in range(2):  # the second time from the identifier cache
        short = decoder.feed(_frame(0x0CF00400, eec1[:4])).values
        assert short == {"ActualEnginePctTorque": 35.0, "EngineSpeed": None}  # the speed is cut off
    assert decoder.feed(_frame(0x0CF00400, eec1 + b"\x00")).values["EngineSpeed"] == 1200.0
    assert decoder.feed(_frame(0x0CF00400, b"")).values == {
        "ActualEnginePctTorque": None,
        "EngineSpeed": None,
    }
    assert decoder.feed(_frame(0x18FEF100, b"\x00")) is None  # CCVS1: not wanted, at any length
    assert decoder.report() == {"decoded": 4, "frames": 5, "not_wanted": 1}
    assert decoder.malformed() == 0


def test_the_identifier_cache_stays_bounded_and_every_frame_is_still_counted():
    decoder = J1939Decoder()
    data = bytes([0xFF, 0x00, 0x32, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF])
    for k in range(10_000):  # proprietary groups 0xFF00-0xFF27 from every source: more ids than cached
        decoder.feed(_frame(0x18FF0000 | k, bytes(8)))
    assert len(decoder._routes) <= 4096
    assert decoder.counters["unknown_pgn"] == 10_000
    assert decoder.feed(_frame(0x18FEF1EE, data)).values["WheelBasedVehicleSpeed"] == 50.0
    assert decoder.counters["frames"] == 10_001 and decoder.counters["decoded"] == 1


def test_an_older_revisions_ec1_by_bam_is_decoded_as_far_as_it_goes():
    """The 34-byte EC1 a real tractor's engine sends (real-tractor-bus.md) carries the reference torque
    (bytes 20-21) and the engine's inertia (31-32); the 40-byte revision's TSC1 support bytes are not."""
    payload = bytearray(b"\xff" * 40)
    payload[12:14] = round(1800 / 0.125).to_bytes(2, "little")  # SPN 531, speed at point 5
    payload[19:21] = (2500).to_bytes(2, "little")  # SPN 544, reference torque (start bit 152)
    payload[30:32] = round(4.0 / 0.004).to_bytes(2, "little")  # SPN 1794, moment of inertia (bit 240)
    payload[34] = 1  # SPN 3344, variable-rate TSC1 supported (byte 35, bit 272)
    decoded = {}
    for length in (34, 40, 15):
        decoder = J1939Decoder()
        frames = bam_frames(0xFEE3, bytes(payload[:length]), 0x00)
        out = [decoder.feed(_frame(f.arbitration_id, f.data, timestamp=f.delay_s)) for f in frames]
        (decoded[length],) = [d for d in out if d is not None]
        assert decoder.malformed() == 0 and decoder.unaccounted() == 0
    assert decoded[34].values["EngineReferenceTorque"] == 2500.0
    assert decoded[40].values["EngineReferenceTorque"] == 2500.0
    assert decoded[34].values["EngineMomentOfInertia"] == decoded[40].values["EngineMomentOfInertia"] == 4.0
    assert decoded[34].values["SupportVariableRateTSC1"] is None  # byte 35: past the 34-byte revision
    assert decoded[40].values["SupportVariableRateTSC1"] == 1
    assert decoded[15].values["EngineReferenceTorque"] is None
    assert decoded[15].values["EngineSpeedAtPoint5"] == 1800.0


def test_ec1_without_transport_is_decoded_as_far_as_its_frame_goes():
    """EC1 in one frame (an 8-byte CAN frame, or a CAN FD frame of the older revision's 34 bytes)."""
    payload = bytearray(b"\xff" * 34)
    payload[19:21] = (2500).to_bytes(2, "little")  # SPN 544, reference torque
    payload[0:2] = round(600 / 0.125).to_bytes(2, "little")  # SPN 188, speed at idle
    decoder = J1939Decoder()
    whole = decoder.feed(_frame(0x18FEE300, bytes(payload))).values
    first = decoder.feed(_frame(0x18FEE300, bytes(payload[:8]))).values
    assert whole["EngineReferenceTorque"] == 2500.0 and whole["EngineSpeedAtIdlePoint1"] == 600.0
    assert first["EngineReferenceTorque"] is None and first["EngineSpeedAtIdlePoint1"] == 600.0
    assert decoder.malformed() == 0
