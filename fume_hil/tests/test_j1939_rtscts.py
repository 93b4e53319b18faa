"""RTS/CTS transfers and every abort path, driven through a simulated clock."""

import pytest

from fume_hil.j1939 import frame_id, split_id
from fume_hil.j1939.transport import (
    CM_ABORT,
    CM_CTS,
    CM_EOMA,
    CM_RTS,
    AbortReason,
    RtsCtsSender,
    SessionState,
    TimedFrame,
    TransportBusy,
    TransportManager,
    bam_frames,
)

ENGINE, TOOL = 0x00, 0xF9
PGN = 0xEF00  # proprietary A, a PDU1 group a tool might move in bulk
PGN_BYTES = bytes([0x00, 0xEF, 0x00])


def cm(
    control: int, *args: int, source: int, destination: int, pgn_bytes: bytes = PGN_BYTES
) -> tuple[int, bytes]:
    body = bytes([control, *args]).ljust(5, b"\xff")
    return frame_id(0xEC00, source, 7, destination), body + pgn_bytes


def dt(seq: int, source: int = ENGINE, destination: int = TOOL, fill: int = 0) -> tuple[int, bytes]:
    return frame_id(0xEB00, source, 7, destination), bytes([seq] + [fill] * 7)


def transfer(sender: RtsCtsSender, receiver: TransportManager, step: float = 0.002) -> list[TimedFrame]:
    """Pass frames both ways until both are quiet; return everything the receiver sent."""
    now = 0.0
    frames = sender.start(now)
    sent_back: list[TimedFrame] = []
    while frames:
        now += step
        replies = [r for f in frames for r in receiver.on_frame(f.arbitration_id, f.data, now)]
        sent_back += replies
        frames = [f for r in replies for f in sender.on_cm(r.data, now)]
    return sent_back


@pytest.mark.parametrize("size", [9, 10, 100, 1785])
@pytest.mark.parametrize(
    ("per_cts", "sender_limit"), [(1, 0xFF), (3, 0xFF), (16, 0xFF), (255, 0xFF), (16, 5)]
)
def test_full_transfer(size, per_cts, sender_limit):
    payload = bytes((7 * i) & 0xFF for i in range(size))
    sender = RtsCtsSender(PGN, payload, ENGINE, TOOL, max_packets_per_cts=sender_limit)
    receiver = TransportManager({TOOL}, packets_per_cts=per_cts)
    replies = transfer(sender, receiver)
    packets = -(-size // 7)
    block = min(per_cts, sender_limit)
    controls = [r.data[0] for r in replies]
    assert controls == [CM_CTS] * -(-packets // block) + [CM_EOMA]
    assert replies[-1].data == bytes([CM_EOMA, size & 0xFF, size >> 8, packets, 0xFF]) + PGN_BYTES
    assert all(r.arbitration_id == frame_id(0xEC00, TOOL, 7, ENGINE) for r in replies)
    assert sender.state is SessionState.DONE and sender.abort_reason is None
    [message] = receiver.take_messages()
    assert (message.pgn, message.source, message.destination, message.data) == (PGN, ENGINE, TOOL, payload)
    assert receiver.open_sessions == 0 and receiver.counters == {"tp_rx_done": 1}


def test_rts_and_dt_bytes():
    payload = bytes(range(20))
    sender = RtsCtsSender(PGN, payload, ENGINE, TOOL, priority=6, max_packets_per_cts=2)
    [rts] = sender.start(0.0)
    assert rts.arbitration_id == 0x18ECF900
    assert rts.data == bytes([CM_RTS, 20, 0, 3, 2]) + PGN_BYTES
    dts = sender.on_cm(cm(CM_CTS, 3, 1, source=TOOL, destination=ENGINE)[1], 0.01)
    assert [f.arbitration_id for f in dts] == [0x18EBF900] * 3
    assert all(f.delay_s == 0.0 for f in dts)
    assert dts[-1].data == bytes([3, 14, 15, 16, 17, 18, 19, 0xFF])  # last packet padded with 0xFF


def test_cts_hold_then_resume_and_hold_timeout():
    sender = RtsCtsSender(PGN, bytes(30), ENGINE, TOOL)
    sender.start(0.0)
    assert sender.on_cm(cm(CM_CTS, 0, 1, source=TOOL, destination=ENGINE)[1], 0.1) == []
    assert sender.poll(1.1) == []  # 1.0 s into the hold, inside T4 = 1.05 s; T3 alone would also pass
    hold_again = sender.on_cm(cm(CM_CTS, 0, 1, source=TOOL, destination=ENGINE)[1], 1.1)
    assert hold_again == [] and sender.poll(2.1) == []
    dts = sender.on_cm(cm(CM_CTS, 5, 1, source=TOOL, destination=ENGINE)[1], 2.1)
    assert [f.data[0] for f in dts] == [1, 2, 3, 4, 5]
    sender.on_cm(cm(CM_EOMA, 30, 0, 5, source=TOOL, destination=ENGINE)[1], 2.2)
    assert sender.state is SessionState.DONE

    held = RtsCtsSender(PGN, bytes(30), ENGINE, TOOL)
    held.start(0.0)
    held.on_cm(cm(CM_CTS, 0, 1, source=TOOL, destination=ENGINE)[1], 0.1)
    [abort] = held.poll(1.16)
    assert abort.data == bytes([CM_ABORT, AbortReason.TIMEOUT, 0xFF, 0xFF, 0xFF]) + PGN_BYTES
    assert abort.arbitration_id == 0x1CECF900
    assert held.state is SessionState.ABORTED and held.abort_reason == AbortReason.TIMEOUT


def test_sender_abort_paths():
    # T3 after the RTS.
    s = RtsCtsSender(PGN, bytes(30), ENGINE, TOOL)
    s.start(0.0)
    assert s.poll(1.25) == []
    assert s.poll(1.26)[0].data[1] == AbortReason.TIMEOUT
    # T3 waiting for EoMA after the last DT.
    s = RtsCtsSender(PGN, bytes(30), ENGINE, TOOL)
    s.start(0.0)
    s.on_cm(cm(CM_CTS, 5, 1, source=TOOL, destination=ENGINE)[1], 1.0)
    assert s.poll(2.2) == [] and s.poll(2.26)[0].data[1] == AbortReason.TIMEOUT
    # The peer aborts: no frame back, its reason kept.
    s = RtsCtsSender(PGN, bytes(30), ENGINE, TOOL)
    s.start(0.0)
    assert s.on_cm(cm(CM_ABORT, AbortReason.RESOURCES, source=TOOL, destination=ENGINE)[1], 0.1) == []
    assert s.state is SessionState.ABORTED and s.abort_reason == AbortReason.RESOURCES
    assert s.poll(5.0) == []
    # CTS for packets that do not exist (5 packets in all).
    for count, first in [(1, 0), (1, 6), (3, 4)]:
        s = RtsCtsSender(PGN, bytes(30), ENGINE, TOOL)
        s.start(0.0)
        [abort] = s.on_cm(cm(CM_CTS, count, first, source=TOOL, destination=ENGINE)[1], 0.1)
        assert abort.data[1] == AbortReason.OTHER and s.abort_reason == AbortReason.OTHER
    # EoMA before every packet went out.
    s = RtsCtsSender(PGN, bytes(30), ENGINE, TOOL)
    s.start(0.0)
    s.on_cm(cm(CM_CTS, 2, 1, source=TOOL, destination=ENGINE)[1], 0.1)
    assert (
        s.on_cm(cm(CM_EOMA, 30, 0, 5, source=TOOL, destination=ENGINE)[1], 0.2)[0].data[1]
        == AbortReason.OTHER
    )


def test_sender_rejects_impossible_transfers():
    for size in (8, 1786):
        with pytest.raises(ValueError, match=r"outside 9\.\.1785"):
            RtsCtsSender(PGN, bytes(size), ENGINE, TOOL)
    with pytest.raises(ValueError, match="BAM"):
        RtsCtsSender(PGN, bytes(20), ENGINE, 0xFF)


def open_session(
    manager: TransportManager, size: int = 30, now: float = 0.0, source: int = ENGINE
) -> TimedFrame:
    [cts] = manager.on_frame(*cm(CM_RTS, size, 0, -(-size // 7), 0xFF, source=source, destination=TOOL), now)
    return cts


def abort_reason_of(frames: list[TimedFrame]) -> int:
    [frame] = frames
    assert frame.data[0] == CM_ABORT and frame.data[5:] == PGN_BYTES
    return frame.data[1]


def test_receiver_cts_and_sequence_aborts():
    rx = TransportManager({TOOL}, packets_per_cts=16)
    cts = open_session(rx)
    assert cts.arbitration_id == 0x1CEC00F9 and cts.data == bytes([CM_CTS, 5, 1, 0xFF, 0xFF]) + PGN_BYTES
    assert rx.on_frame(*dt(1), 0.01) == []
    assert abort_reason_of(rx.on_frame(*dt(3), 0.02)) == AbortReason.BAD_SEQUENCE
    open_session(rx, now=1.0)
    rx.on_frame(*dt(1), 1.01)
    assert abort_reason_of(rx.on_frame(*dt(1), 1.02)) == AbortReason.DUPLICATE_SEQUENCE
    assert rx.open_sessions == 0
    assert rx.counters["tp_rx_abort_bad_sequence"] == 1 and rx.counters["tp_rx_abort_duplicate_sequence"] == 1
    assert rx.on_frame(*dt(2), 1.03) == [] and rx.counters["tp_dt_without_session"] == 1


def test_receiver_timeouts_t2_and_t1():
    rx = TransportManager({TOOL})
    open_session(rx)
    assert rx.poll(1.25) == []
    assert abort_reason_of(rx.poll(1.26)) == AbortReason.TIMEOUT  # T2: no DT after the CTS
    open_session(rx, now=10.0)
    rx.on_frame(*dt(1), 10.5)
    assert rx.poll(11.25) == []
    assert abort_reason_of(rx.poll(11.26)) == AbortReason.TIMEOUT  # T1: gap between DTs
    assert rx.counters["tp_rx_abort_timeout"] == 2 and rx.open_sessions == 0


def test_receiver_refusals():
    rx = TransportManager({TOOL}, max_sessions=2)
    too_big = cm(CM_RTS, 1786 & 0xFF, 1786 >> 8, 0xFF, 0xFF, source=ENGINE, destination=TOOL)
    assert abort_reason_of(rx.on_frame(*too_big, 0.0)) == AbortReason.TOO_LARGE
    inconsistent = cm(CM_RTS, 30, 0, 9, 0xFF, source=ENGINE, destination=TOOL)
    assert abort_reason_of(rx.on_frame(*inconsistent, 0.0)) == AbortReason.OTHER
    open_session(rx)
    second = cm(CM_RTS, 30, 0, 5, 0xFF, source=ENGINE, destination=TOOL)
    assert abort_reason_of(rx.on_frame(*second, 0.1)) == AbortReason.BUSY
    assert rx.on_frame(*dt(1), 0.2) == []  # the first session carries on
    open_session(rx, source=0x03)
    assert abort_reason_of(rx.on_frame(*cm(CM_RTS, 30, 0, 5, 0xFF, source=0x0B, destination=TOOL), 0.3)) == 2
    assert rx.counters["tp_rts_refused_resources"] == 1 and rx.counters["tp_rts_refused_busy"] == 1
    # The peer aborts its own transfer: nothing sent back, the session is gone.
    assert rx.on_frame(*cm(CM_ABORT, AbortReason.OTHER, source=0x03, destination=TOOL), 0.4) == []
    assert rx.open_sessions == 1 and rx.counters["tp_rx_abort_other"] == 1


def test_rts_flood_stays_bounded():
    rx = TransportManager({TOOL})
    refused = 0
    for source in range(200):
        frames = rx.on_frame(
            *cm(CM_RTS, 0xF9, 0x06, 0xFF, 0xFF, source=source, destination=TOOL), source * 1e-3
        )
        refused += frames[0].data[0] == CM_ABORT
    assert rx.open_sessions == 16 and refused == 184
    aborts = rx.poll(2.0)
    assert len(aborts) == 16 and all(f.data[1] == AbortReason.TIMEOUT for f in aborts)
    assert rx.open_sessions == 0 and rx.counters["tp_rx_abort_timeout"] == 16


def test_manager_to_manager_rts_cts_and_bam():
    engine, tool = TransportManager({ENGINE}), TransportManager({TOOL}, packets_per_cts=4)
    payload = bytes(range(200))
    frames = engine.send(PGN, payload, ENGINE, TOOL, 0.0)
    with pytest.raises(TransportBusy):
        engine.send(PGN, payload, ENGINE, TOOL, 0.0)
    now, pair = 0.0, ((engine, tool), (tool, engine))
    while frames:
        now += 0.001
        frames = [r for f in frames for a, b in pair for r in b.on_frame(f.arbitration_id, f.data, now)]
    [message] = tool.take_messages()
    assert message.data == payload and message.destination == TOOL
    assert engine.counters["tp_tx_done"] == 1 and engine.open_sessions == 0
    # Frames between two other nodes, and our own echo, are none of our business.
    assert tool.on_frame(*cm(CM_RTS, 30, 0, 5, 0xFF, source=0x03, destination=0x0B), now) == []
    # BAM: the manager returns the 50 ms-spaced frames and refuses a second one while it runs.
    bam = engine.send(0xFEE3, bytes(40), ENGINE, 0xFF, 10.0)
    assert [(f.delay_s, f.arbitration_id) for f in bam] == [
        (f.delay_s, f.arbitration_id) for f in bam_frames(0xFEE3, bytes(40), ENGINE)
    ]
    with pytest.raises(TransportBusy):
        engine.send(0xFECA, bytes(10), ENGINE, 0xFF, 10.1)
    engine.poll(10.31)
    engine.send(0xFECA, bytes(10), ENGINE, 0xFF, 10.31)
    for f in bam:
        assert tool.on_frame(f.arbitration_id, f.data, 10.0 + f.delay_s) == []
    [broadcast] = tool.take_messages()
    assert (broadcast.pgn, broadcast.source, broadcast.destination) == (0xFEE3, ENGINE, 0xFF)


def test_split_id_of_tp_frames_addresses_the_peer():
    cts = open_session(TransportManager({TOOL}))
    fid = split_id(cts.arbitration_id)
    assert (fid.pgn, fid.source, fid.destination) == (0xEC00, TOOL, ENGINE)
