"""J1939-21 transport protocol, broadcast (BAM) side: split a long group into TP.CM + TP.DT, and reassemble.

The sender side is a pure function (frames and their offsets in time); the receiver is a small
state machine fed frame by frame, with every malformed or abandoned session counted, never raised.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

from fume_hil.j1939.ids import GLOBAL_ADDRESS, PGN_TP_CM, PGN_TP_DT, frame_id

CM_RTS = 0x10
CM_CTS = 0x11
CM_EOMA = 0x13
CM_BAM = 0x20
CM_ABORT = 0xFF

MIN_SIZE = 9
MAX_SIZE = 1785
BAM_PACKET_INTERVAL_S = 0.050  # J1939-21 allows 50..200 ms; the kernel and can-j1939 both use 50
T1_S = 0.750  # receiver: longest gap between two DTs of one session
TP_PRIORITY = 7


@dataclass(frozen=True)
class TimedFrame:
    """A frame to put on the bus ``delay_s`` after the first one of its group."""

    delay_s: float
    arbitration_id: int
    data: bytes


def bam_frames(pgn: int, payload: bytes, source: int, priority: int = TP_PRIORITY) -> list[TimedFrame]:
    """TP.CM BAM then ceil(n/7) TP.DT, the last one padded with 0xFF, spaced 50 ms."""
    size = len(payload)
    if not MIN_SIZE <= size <= MAX_SIZE:
        raise ValueError(f"BAM payload of {size} bytes is outside {MIN_SIZE}..{MAX_SIZE}")
    packets = -(-size // 7)
    announce = bytes(
        [CM_BAM, size & 0xFF, size >> 8, packets, 0xFF, pgn & 0xFF, (pgn >> 8) & 0xFF, (pgn >> 16) & 0xFF]
    )
    frames = [TimedFrame(0.0, frame_id(PGN_TP_CM, source, priority, GLOBAL_ADDRESS), announce)]
    dt_id = frame_id(PGN_TP_DT, source, priority, GLOBAL_ADDRESS)
    for seq in range(1, packets + 1):
        chunk = payload[(seq - 1) * 7 : seq * 7].ljust(7, b"\xff")
        frames.append(TimedFrame(seq * BAM_PACKET_INTERVAL_S, dt_id, bytes([seq]) + chunk))
    return frames


@dataclass
class _Session:
    pgn: int
    size: int
    packets: int
    next_seq: int = 1
    last_time: float = 0.0
    data: bytearray = field(default_factory=bytearray)


@dataclass(frozen=True)
class Reassembled:
    pgn: int
    source: int
    data: bytes
    timestamp: float


class BamReceiver:
    """Reassembles broadcast transport sessions, one per source address (J1939-21 allows one)."""

    def __init__(self) -> None:
        self._sessions: dict[int, _Session] = {}
        self.counters: Counter[str] = Counter()

    def on_cm(self, source: int, destination: int, data: bytes, timestamp: float) -> None:
        if len(data) != 8:
            self.counters["tp_cm_bad_length"] += 1
            return
        if data[0] != CM_BAM or destination != GLOBAL_ADDRESS:
            # RTS/CTS sessions addressed to other nodes: a listen-only agent only watches BAM.
            self.counters["tp_cm_not_bam"] += 1
            return
        size = data[1] | data[2] << 8
        packets = data[3]
        pgn = data[5] | data[6] << 8 | data[7] << 16
        if not MIN_SIZE <= size <= MAX_SIZE or packets != -(-size // 7):
            self.counters["tp_bam_bad_announce"] += 1
            return
        if source in self._sessions:
            self.counters["tp_bam_replaced"] += 1
        self._sessions[source] = _Session(pgn, size, packets, last_time=timestamp)

    def on_dt(self, source: int, data: bytes, timestamp: float) -> Reassembled | None:
        session = self._sessions.get(source)
        if session is None:
            self.counters["tp_dt_without_session"] += 1
            return None
        if len(data) != 8:
            self.counters["tp_dt_bad_length"] += 1
            del self._sessions[source]
            return None
        if timestamp - session.last_time > T1_S:
            self.counters["tp_bam_timeout"] += 1
            del self._sessions[source]
            return None
        if data[0] != session.next_seq:
            self.counters["tp_dt_bad_sequence"] += 1
            del self._sessions[source]
            return None
        session.data += data[1:]
        session.next_seq += 1
        session.last_time = timestamp
        if session.next_seq <= session.packets:
            return None
        del self._sessions[source]
        self.counters["tp_bam_complete"] += 1
        return Reassembled(session.pgn, source, bytes(session.data[: session.size]), timestamp)

    def expire(self, now: float) -> None:
        """Drop sessions whose next DT is overdue (T1), so abandoned transfers never pile up."""
        for source in [s for s, sess in self._sessions.items() if now - sess.last_time > T1_S]:
            del self._sessions[source]
            self.counters["tp_bam_timeout"] += 1
