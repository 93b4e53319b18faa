import pytest

from fume_hil.j1939 import frame_id, pgn_of, raw_is_valid, split_id
from fume_hil.j1939.raw import not_available, valid_max
from fume_hil.j1939.transport import BamReceiver, bam_frames


def test_identifiers_match_the_published_examples():
    assert frame_id(0xF004, 0x00, 3) == 0x0CF00400
    assert frame_id(0x0000, 0x03, 3, destination=0x00) == 0x0C000003
    assert frame_id(0xEA00, 0xF9, 6, destination=0x00) == 0x18EA00F9
    assert frame_id(0xEC00, 0x00, 7) == 0x1CECFF00
    assert pgn_of(0x18EA00F9) == 0xEA00  # PDU1: the destination is not part of the PGN
    assert pgn_of(0x18FEF117) == 0xFEF1
    fid = split_id(0x0C000003)
    assert (fid.priority, fid.pgn, fid.source, fid.destination) == (3, 0, 0x03, 0x00)


def test_not_available_ranges():
    assert valid_max(8) == 0xFA and valid_max(16) == 0xFAFF and valid_max(32) == 0xFAFFFFFF
    assert valid_max(2) == 1 and valid_max(4) == 13
    assert not_available(16) == 0xFFFF
    assert raw_is_valid(0xFAFF, 16) and not raw_is_valid(0xFB00, 16) and not raw_is_valid(0xFE, 8)


def test_bam_round_trip_with_padding_and_timing():
    payload = bytes(range(40))
    frames = bam_frames(0xFEE3, payload, 0x00, priority=7)
    assert len(frames) == 1 + 6
    assert frames[0].arbitration_id == 0x1CECFF00
    assert frames[0].data == bytes([0x20, 40, 0, 6, 0xFF, 0xE3, 0xFE, 0x00])
    assert [f.delay_s for f in frames[1:]] == pytest.approx([0.05 * k for k in range(1, 7)])
    assert frames[-1].data == bytes([6, 35, 36, 37, 38, 39, 0xFF, 0xFF])
    receiver = BamReceiver()
    receiver.on_cm(0x00, 0xFF, frames[0].data, 0.0)
    results = [receiver.on_dt(0x00, f.data, f.delay_s) for f in frames[1:]]
    assert results[:-1] == [None] * 5
    assert results[-1].pgn == 0xFEE3 and results[-1].data == payload


def test_bam_abuse_is_counted_not_raised():
    frames = bam_frames(0xFECA, bytes(14), 0x00)
    receiver = BamReceiver()
    assert receiver.on_dt(0x00, frames[1].data, 0.0) is None  # DT with no session
    receiver.on_cm(0x00, 0xFF, frames[0].data, 0.0)
    assert receiver.on_dt(0x00, frames[2].data, 0.05) is None  # sequence 2 before 1
    receiver.on_cm(0x00, 0xFF, frames[0].data, 1.0)
    assert receiver.on_dt(0x00, frames[1].data, 2.0) is None  # later than T1
    receiver.on_cm(0x00, 0xFF, bytes([0x20, 200, 0, 2, 0xFF, 0xCA, 0xFE, 0]), 3.0)  # 200 bytes in 2 packets
    receiver.on_cm(0x00, 0xFF, frames[0].data, 4.0)
    receiver.expire(10.0)
    counts = receiver.counters
    assert counts["tp_dt_without_session"] == 1
    assert counts["tp_dt_bad_sequence"] == 1
    assert counts["tp_bam_timeout"] == 2
    assert counts["tp_bam_bad_announce"] == 1
