"""Broken and hostile bus traffic against the agent's decoder: every kind is counted by name, nothing
raises, transport memory stays bounded, and spoofed groups never reach the estimators."""

import tracemalloc

import can
import pytest

from bus_profiles import load_database
from fume_agent.decoder import J1939Decoder
from fume_agent.pipeline import WANTED_GROUPS, Pipeline
from fume_hil.j1939 import frame_id, split_id
from fume_hil.j1939.transport import CM_ABORT, CM_RTS, MAX_BAM_SESSIONS, MAX_SIZE, T1_S, bam_frames

CCVS1_50_KMH = bytes([0xFF, 0x00, 0x32, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF])
NAME_ENGINE = (0x1F001).to_bytes(8, "little")
NAME_OTHER = (0x2ABCDE).to_bytes(8, "little")


def _frame(arbitration_id, data, t=0.0, **kwargs):
    kwargs.setdefault("is_extended_id", True)
    return can.Message(arbitration_id=arbitration_id, data=data, timestamp=t, **kwargs)


def _tp(pgn, source, data, t):
    return _frame(frame_id(pgn, source, 7), data, t)


def test_every_group_with_a_wrong_length_is_counted_under_its_name():
    decoder = J1939Decoder()
    messages = load_database().messages
    for message in messages:
        for length in (0, 1, message.length - 1, message.length + 1):
            if 0 <= length <= 64 and length != message.length:
                assert decoder.feed(_frame(message.frame_id, bytes(length))) is None
    report = decoder.report()
    for message in messages:
        assert report[f"bad_length_{message.name}"] >= 3, message.name
    assert decoder.malformed() == report["frames"] and "decoded" not in report


def test_frames_that_are_not_j1939_are_counted_by_why():
    decoder = J1939Decoder()
    frames = [
        _frame(0x7FF, bytes(8), is_extended_id=False),  # 11-bit
        _frame(0x18FEF100, bytes(8), is_remote_frame=True),  # remote frames carry no data
        _frame(0x18FEF100 | 1 << 25, CCVS1_50_KMH),  # extended data page: reserved in J1939
        _frame(0x0, b"", is_error_frame=True),
        _frame(0x1FFFFFFF, bytes(8)),  # every identifier bit set
    ]
    assert [decoder.feed(frame) for frame in frames] == [None] * 5
    report = decoder.report()
    assert report["not_j1939"] == 2 and report["error_frames"] == 1
    assert report["reserved_edp_bit"] == 2  # 0x1FFFFFFF has the EDP bit too
    assert decoder.malformed() == 5


def test_not_available_and_error_values_everywhere_decode_to_nothing_and_teach_nothing():
    decoder = J1939Decoder(wanted=WANTED_GROUPS)
    estimates = []
    pipeline = Pipeline(estimates.append)
    wanted = [message for message in load_database().messages if message.name in WANTED_GROUPS]
    for fill in (0xFF, 0xFE):  # not available, error indicator
        for k in range(600):  # 60 s of every group the pipeline reads, at 10 Hz
            for message in wanted:
                group = decoder.feed(_frame(message.frame_id, bytes([fill]) * message.length, t=k * 0.1))
                assert group is not None and all(value is None for value in group.values.values())
                pipeline.on_group(group)
    pipeline.finish()
    assert pipeline.accepted == 0 and not [e for e in estimates if e.name == "mass_kg"]


def test_duplicates_and_timestamps_going_backwards_are_dropped_by_the_histories():
    decoder = J1939Decoder(wanted=WANTED_GROUPS)
    pipeline = Pipeline(lambda estimate: None)
    eec1 = bytes([0xFF, 0x7D, 0xA0, 0x80, 0x25, 0xFF, 0xFF, 0xFF])  # 35 %, 1200 rpm
    for t in (1.0, 1.0, 2.0, 0.5, 3.0, -1e9, 1e12, 4.0):
        pipeline.on_group(decoder.feed(_frame(0x0CF00400, eec1, t)))
    assert pipeline.torque_pct.times == [1.0, 1.0, 2.0, 3.0, 1e12]
    assert pipeline.torque_pct.out_of_order == 3
    for t in (float("nan"), float("inf")):
        assert decoder.feed(_frame(0x0CF00400, eec1, t)) is None
    assert decoder.report()["timestamp_not_finite"] == 2


def test_a_burst_at_full_bus_load_is_decoded_frame_for_frame():
    # 250 kbit/s carries at most ~1,900 extended 8-byte frames a second; ten seconds of that, every
    # frame a valid group, all within the same few timestamps.
    decoder = J1939Decoder()
    frames = 19_000
    for k in range(frames):
        decoder.feed(_frame(0x18FEF100, CCVS1_50_KMH, t=k // 1900))
    assert decoder.counters["decoded"] == frames and decoder.malformed() == 0


# --- transport protocol abuse ----------------------------------------------------------------


def test_bam_abuse_is_counted_and_leaves_no_session_behind():
    decoder = J1939Decoder()
    ec1 = bam_frames(0xFEE3, bytes(40), 0x00)
    cm, dts = ec1[0].data, [f.data for f in ec1[1:]]
    decoder.feed(_tp(0xEC00, 0x00, cm, 0.0))  # an announcement, then no data at all
    decoder.feed(_tp(0xEC00, 0x17, cm, 5.0))  # the next transport frame clears the abandoned one
    assert decoder.bam.counters["tp_bam_timeout"] == 1
    for seq in (0, 1, 3):  # a gap: 1, 2, then 4
        decoder.feed(_tp(0xEB00, 0x17, dts[seq], 5.05 + seq * 0.05))
    decoder.feed(_tp(0xEC00, 0x17, cm, 6.0))
    for seq in (0, 0):  # a repeat
        decoder.feed(_tp(0xEB00, 0x17, dts[seq], 6.05))
    oversize = bytes([0x20, 0xFF, 0xFF, 0xFF, 0xFF, 0xE3, 0xFE, 0x00])  # 65,535 bytes in 255 packets
    decoder.feed(_tp(0xEC00, 0x17, oversize, 7.0))
    decoder.feed(_tp(0xEC00, 0x17, cm, 8.0))
    decoder.feed(_tp(0xEB00, 0x17, dts[0], 8.05))
    decoder.feed(_tp(0xEC00, 0x17, bytes([CM_ABORT, 3, 0xFF, 0xFF, 0xFF, 0xE3, 0xFE, 0x00]), 8.1))
    decoder.feed(_tp(0xEB00, 0x17, dts[1], 8.15))  # data after the sender's own abort
    decoder.feed(_tp(0xEC00, 0x00, cm[:5], 9.0))  # a short announcement
    counts = decoder.bam.counters
    assert counts["tp_dt_bad_sequence"] == 2
    assert counts["tp_bam_bad_announce"] == 1
    assert counts["tp_bam_aborted"] == 1 and counts["tp_dt_without_session"] == 1
    assert counts["tp_cm_bad_length"] == 1
    assert decoder.bam.open_sessions == 0 and "tp_bam_complete" not in counts


def test_connection_mode_floods_open_nothing_in_a_listen_only_agent():
    decoder = J1939Decoder()
    for source in range(250):
        rts = bytes([CM_RTS, 0xF9, 0x06, 0xFF, 0xFF, 0xE3, 0xFE, 0x00])  # 1785 bytes to address 0x00
        decoder.feed(_frame(frame_id(0xEC00, source, 7, destination=0x00), rts, source * 1e-3))
    assert decoder.bam.counters["tp_cm_not_bam"] == 250 and decoder.bam.open_sessions == 0


def test_concurrent_bam_sessions_are_capped_and_their_memory_bounded():
    decoder = J1939Decoder()
    announce = bam_frames(0xFF10, bytes(MAX_SIZE), 0x00)
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for source in range(256):  # every address at once, the null and global ones included
        decoder.feed(_tp(0xEC00, source, announce[0].data, 0.0))
    for frame in announce[1:-1]:  # all but the last packet: every session as large as it gets
        for source in range(256):
            decoder.feed(_tp(0xEB00, source, frame.data, frame.delay_s * 1e-3))
    held = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    assert decoder.bam.open_sessions == MAX_BAM_SESSIONS == 254
    assert decoder.bam.counters["tp_cm_bad_source"] == 2
    assert held < 1_000_000, f"{held} bytes held by {MAX_BAM_SESSIONS} open sessions"
    decoder.feed(_tp(0xEC00, 0x00, bytes([0x20, 9, 0, 2, 0xFF, 0, 0xFF, 0]), 0.1 + T1_S + 0.01))
    assert decoder.bam.open_sessions == 1  # the fresh announcement; the 254 stale ones expired
    assert decoder.bam.counters["tp_bam_timeout"] == 254


# --- spoofing ---------------------------------------------------------------------------------


def test_a_group_from_a_second_source_is_flagged_and_not_decoded():
    decoder = J1939Decoder()
    assert decoder.feed(_frame(0x18FEF100, CCVS1_50_KMH, 0.0)).source == 0x00
    for t in (0.1, 0.2, 0.3):
        assert decoder.feed(_frame(0x18FEF12A, bytes(8), t)) is None  # "0 km/h" from 0x2A
    assert decoder.feed(_frame(0x0CFEF100, CCVS1_50_KMH, 0.4)).values["WheelBasedVehicleSpeed"] == 50.0
    assert decoder.report()["spoofed_CCVS1_from_0x2a"] == 3
    assert decoder.suspicious() == 3 and decoder.malformed() == 0


def test_commands_may_come_from_several_sources():
    decoder = J1939Decoder()
    tsc1 = load_database().get_message_by_name("TSC1")
    pgn = split_id(tsc1.frame_id).pgn
    for source in (0x03, 0x0B):  # transmission and brakes both limit engine torque
        assert decoder.feed(_frame(frame_id(pgn, source, 3, destination=0x00), bytes(8))) is not None
    assert decoder.suspicious() == 0


def test_a_group_sent_by_transport_from_a_second_source_is_flagged():
    decoder = J1939Decoder()
    for source, start in ((0x00, 0.0), (0x2A, 1.0)):
        for frame in bam_frames(0xFEE3, bytes(40), source):
            decoded = decoder.feed(
                _tp(split_id(frame.arbitration_id).pgn, source, frame.data, start + frame.delay_s)
            )
        assert (decoded is not None) == (source == 0x00)
    assert decoder.report()["spoofed_EC1_from_0x2a"] == 1


def test_an_address_claimed_by_a_second_name_is_contested_and_nothing_from_it_is_decoded():
    decoder = J1939Decoder()
    claim = frame_id(0xEE00, 0x00, 6)
    decoder.feed(_frame(claim, NAME_ENGINE, 0.0))
    decoder.feed(_frame(claim, NAME_ENGINE, 0.5))  # the same NAME again: a re-claim, fine
    assert decoder.feed(_frame(0x18FEF100, CCVS1_50_KMH, 1.0)) is not None  # routed and cached
    decoder.feed(_frame(claim, NAME_OTHER, 2.0))  # a second node takes the engine's address
    assert decoder.feed(_frame(0x18FEF100, CCVS1_50_KMH, 3.0)) is None
    assert decoder.feed(_frame(0x0CF00400, bytes(8), 3.0)) is None
    report = decoder.report()
    assert decoder.contested == {0x00}
    assert report["contested_0x00"] == 3 and report["network_management"] == 2
    assert decoder.unaccounted() == 0
    assert decoder.suspicious() == 3


@pytest.mark.parametrize("data", [b"", NAME_ENGINE[:7]])
def test_a_malformed_address_claim_is_counted(data):
    decoder = J1939Decoder()
    decoder.feed(_frame(frame_id(0xEE00, 0x00, 6), data))
    assert decoder.report()["bad_length_address_claim"] == 1 and decoder.malformed() == 1


def test_a_speed_older_than_one_already_differentiated_is_dropped():
    decoder = J1939Decoder(wanted=WANTED_GROUPS)
    pipeline = Pipeline(lambda estimate: None)
    times = [k * 0.1 for k in range(45)] + [1.0, 4.4, 4.5]  # after two batches of 20: back, repeat, on
    for t in times:
        pipeline.on_group(decoder.feed(_frame(0x18FEF100, CCVS1_50_KMH, t)))
    pipeline.finish()  # raised before: TVR's window only moves forward
    assert pipeline.speed_out_of_order == 2
