"""Property-based fuzzing of the emulated ECUs' transport manager (BAM and RTS/CTS, both directions):
whatever peers send, nothing raises, sessions stay within their cap, and every timer clears them."""

import contextlib

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fume_hil.j1939 import frame_id
from fume_hil.j1939.transport import (
    CM_ABORT,
    CM_BAM,
    CM_CTS,
    CM_EOMA,
    CM_RTS,
    MAX_BAM_SESSIONS,
    T1_S,
    T2_S,
    T3_S,
    T4_S,
    TransportBusy,
    TransportManager,
)

OURS = {0x00, 0x03}
MAX_RX = 4
PGNS = [0xFEE3, 0xFECA, 0xEF00]


@st.composite
def peer_frames(draw: st.DrawFn) -> list[tuple[int, bytes, float]]:
    """Connection management and data from peers (some of them us, echoed), mostly to our addresses."""
    frames, t = [], 0.0
    for _ in range(draw(st.integers(1, 40))):
        t += draw(st.sampled_from([0.0, 0.01, 0.05, 0.3, 1.3]))
        source = draw(st.sampled_from([0x0B, 0x17, 0x2A, 0x00, *range(0x40, 0x48)]))
        destination = draw(st.sampled_from([0x00, 0x03, 0xFF, 0x55]))
        if draw(st.booleans()):
            control = draw(st.sampled_from([CM_RTS, CM_RTS, CM_CTS, CM_EOMA, CM_ABORT, CM_BAM, 0x42]))
            size = draw(st.one_of(st.integers(9, 40), st.integers(0, 0xFFFF)))
            packets = draw(st.one_of(st.just(-(-size // 7) & 0xFF), st.integers(0, 0xFF)))
            pgn = draw(st.sampled_from(PGNS))
            data = bytes([control, size & 0xFF, size >> 8 & 0xFF, packets, draw(st.integers(0, 0xFF))])
            data += bytes([pgn & 0xFF, pgn >> 8 & 0xFF, 0])
            pgn_id = 0xEC00
        else:
            data = bytes([draw(st.integers(0, 7))]) + draw(st.binary(max_size=7))
            pgn_id = 0xEB00
        if draw(st.integers(0, 9)) == 0:
            data = data[: draw(st.integers(0, 7))]  # cut short
        frames.append((frame_id(pgn_id, source, 7, destination), data, t))
    return frames


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    peer_frames(),
    st.lists(st.tuples(st.sampled_from(sorted(OURS)), st.sampled_from([0x0B, 0xFF])), max_size=3),
)
def test_hostile_peers_never_break_the_transport_manager(frames, sends):
    manager = TransportManager(OURS, max_sessions=MAX_RX)
    for source, destination in sends:  # our own transfers under way while the peers misbehave
        with contextlib.suppress(TransportBusy):  # a second transfer to the same peer is refused
            manager.send(0xFEE3, bytes(40), source, destination, 0.0)
    for arbitration_id, data, t in frames:
        manager.on_frame(arbitration_id, data, t)
        manager.poll(t)
        assert manager.open_sessions <= MAX_RX + len(sends)
        assert manager._bam.open_sessions <= MAX_BAM_SESSIONS
    manager.take_messages()
    end = (frames[-1][2] if frames else 0.0) + max(T1_S, T2_S, T3_S, T4_S) + 0.1
    manager.poll(end)
    manager.poll(end + max(T1_S, T2_S, T3_S, T4_S) + 0.1)  # a sender held by CTS(0) waits T4 after T3
    assert manager.open_sessions == 0 and manager._bam.open_sessions == 0
