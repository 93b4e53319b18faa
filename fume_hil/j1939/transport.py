"""J1939-21 transport protocol: BAM (broadcast) and RTS/CTS (connection mode), both directions.

The BAM sender is a pure function (frames and their offsets in time); everything else is a small
state machine fed ``(frame, now)`` and ``poll(now)``, returning the frames to send. Nothing here owns a
bus, a thread or a clock, so the same code runs in real time and in simulated time. Malformed or
abandoned sessions are counted (and aborted on the wire where J1939-21 says so), never raised.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from enum import Enum, IntEnum
from typing import NamedTuple

from fume_hil.j1939.ids import GLOBAL_ADDRESS, NULL_ADDRESS, PGN_TP_CM, PGN_TP_DT, frame_id, split_id

CM_RTS = 0x10
CM_CTS = 0x11
CM_EOMA = 0x13
CM_BAM = 0x20
CM_ABORT = 0xFF

MIN_SIZE = 9
MAX_SIZE = 1785
BAM_PACKET_INTERVAL_S = 0.050  # J1939-21 allows 50..200 ms; the kernel and can-j1939 both use 50
T1_S = 0.750  # receiver: longest gap between two DTs of one session
T2_S = 1.250  # receiver: wait for the first DT after sending a CTS
T3_S = 1.250  # sender: wait for a CTS or EoMA after the RTS or after the last DT of a block
T4_S = 1.050  # sender: wait for the next CTS after a CTS(0) "hold"
TP_PRIORITY = 7
NO_CTS_LIMIT = 0xFF  # RTS byte 5: "no limit on packets per CTS"


class TimedFrame(NamedTuple):
    """A frame to put on the bus ``delay_s`` after the first one of its group (a tuple: these are
    made for every frame an emulator sends)."""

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
    destination: int = GLOBAL_ADDRESS  # our address for RTS/CTS; BAM is always global


# J1939-21 allows one BAM per source address, and only 0..253 may send one, so at most this many
# are ever open at once, each holding at most 255 packets of 7 bytes (MAX_SIZE): about 0.5 MB in all.
MAX_BAM_SESSIONS = NULL_ADDRESS


class BamReceiver:
    """Reassembles broadcast transport sessions, one per source address (J1939-21 allows one)."""

    def __init__(self) -> None:
        self._sessions: dict[int, _Session] = {}
        self.counters: Counter[str] = Counter()

    @property
    def open_sessions(self) -> int:
        return len(self._sessions)

    def on_cm(self, source: int, destination: int, data: bytes, timestamp: float) -> None:
        if len(data) != 8:
            self.counters["tp_cm_bad_length"] += 1
            return
        if source >= NULL_ADDRESS:
            self.counters["tp_cm_bad_source"] += 1  # the null and global addresses send no data
            return
        session = self._sessions.get(source)
        if data[0] == CM_ABORT and destination == GLOBAL_ADDRESS and session and session.pgn == cm_pgn(data):
            # BAM has no abort, but a sender that gives up on its broadcast this way is taken at its word.
            del self._sessions[source]
            self.counters["tp_bam_aborted"] += 1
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


# --- Connection mode (RTS/CTS) -------------------------------------------------------------------


class AbortReason(IntEnum):
    """TP.CM Conn_Abort reason codes (J1939-21; the kernel uses the same numbers)."""

    BUSY = 1  # already in a session with this peer and cannot support another
    RESOURCES = 2  # system resources were needed for another task
    TIMEOUT = 3
    CTS_WHILE_SENDING = 4
    RETRANSMIT_LIMIT = 5
    UNEXPECTED_DT = 6
    BAD_SEQUENCE = 7
    DUPLICATE_SEQUENCE = 8
    TOO_LARGE = 9  # total message size above 1785 bytes
    OTHER = 250


class SessionState(Enum):
    OPEN = "open"
    DONE = "done"
    ABORTED = "aborted"


def _pgn_bytes(pgn: int) -> bytes:
    return bytes([pgn & 0xFF, (pgn >> 8) & 0xFF, (pgn >> 16) & 0xFF])


def cm_pgn(data: bytes) -> int:
    """The PGN of the packeted message, carried in bytes 6..8 of every TP.CM."""
    return data[5] | data[6] << 8 | data[7] << 16


def _reason_name(reason: int) -> str:
    try:
        return AbortReason(reason).name.lower()
    except ValueError:
        return f"reason_{reason}"


def abort_frame(
    source: int, destination: int, reason: int, pgn: int, priority: int = TP_PRIORITY
) -> TimedFrame:
    return TimedFrame(
        0.0,
        frame_id(PGN_TP_CM, source, priority, destination),
        bytes([CM_ABORT, reason, 0xFF, 0xFF, 0xFF]) + _pgn_bytes(pgn),
    )


class _Phase(Enum):
    WAIT_CTS = "wait_cts"  # after the RTS or after a block that was not the last one
    HOLD = "hold"  # the receiver sent CTS(0)
    WAIT_EOMA = "wait_eoma"  # every packet has been sent at least once
    FINISHED = "finished"


class RtsCtsSender:
    """One outgoing connection-mode transfer to one destination.

    DTs of a granted block are returned all at once with delay 0: RTS/CTS has no minimum spacing, and
    the caller paces them if its bus needs it.
    """

    def __init__(
        self,
        pgn: int,
        payload: bytes,
        source: int,
        destination: int,
        priority: int = TP_PRIORITY,
        max_packets_per_cts: int = NO_CTS_LIMIT,
    ) -> None:
        size = len(payload)
        if not MIN_SIZE <= size <= MAX_SIZE:
            raise ValueError(f"RTS/CTS payload of {size} bytes is outside {MIN_SIZE}..{MAX_SIZE}")
        if destination == GLOBAL_ADDRESS:
            raise ValueError("RTS/CTS needs a specific destination; use BAM for the global address")
        if not 1 <= max_packets_per_cts <= 0xFF:
            raise ValueError(f"max packets per CTS {max_packets_per_cts} is outside 1..255")
        self.pgn = pgn
        self.payload = payload
        self.source = source
        self.destination = destination
        self.priority = priority
        self.max_packets_per_cts = max_packets_per_cts
        self.packets = -(-size // 7)
        self.state = SessionState.OPEN
        self.abort_reason: int | None = None
        self._phase = _Phase.WAIT_CTS
        self._deadline = 0.0
        self._highest_sent = 0

    def start(self, now: float) -> list[TimedFrame]:
        size = len(self.payload)
        rts = bytes([CM_RTS, size & 0xFF, size >> 8, self.packets, self.max_packets_per_cts])
        self._deadline = now + T3_S
        return [TimedFrame(0.0, self._cm_id(), rts + _pgn_bytes(self.pgn))]

    def on_cm(self, data: bytes, now: float) -> list[TimedFrame]:
        """A TP.CM from the destination to us about this PGN (the manager checks the PGN)."""
        if self.state is not SessionState.OPEN or len(data) != 8:
            return []
        control = data[0]
        if control == CM_ABORT:
            self._finish(SessionState.ABORTED, data[1])
            return []
        if control == CM_CTS:
            return self._on_cts(data[1], data[2], now)
        if control == CM_EOMA:
            if self._phase is not _Phase.WAIT_EOMA:
                # The receiver claims completion of packets we never sent: the two sides disagree.
                return self._abort(AbortReason.OTHER)
            self._finish(SessionState.DONE, None)
        return []

    def poll(self, now: float) -> list[TimedFrame]:
        if self.state is SessionState.OPEN and now > self._deadline:
            return self._abort(AbortReason.TIMEOUT)
        return []

    def _on_cts(self, count: int, first: int, now: float) -> list[TimedFrame]:
        if count == 0:
            self._phase = _Phase.HOLD
            self._deadline = now + T4_S
            return []
        last = first + count - 1
        if first < 1 or last > self.packets:
            return self._abort(AbortReason.OTHER)
        dt_id = frame_id(PGN_TP_DT, self.source, self.priority, self.destination)
        frames = [
            TimedFrame(0.0, dt_id, bytes([seq]) + self.payload[(seq - 1) * 7 : seq * 7].ljust(7, b"\xff"))
            for seq in range(first, last + 1)
        ]
        self._highest_sent = max(self._highest_sent, last)
        self._phase = _Phase.WAIT_EOMA if self._highest_sent == self.packets else _Phase.WAIT_CTS
        self._deadline = now + T3_S
        return frames

    def _abort(self, reason: AbortReason) -> list[TimedFrame]:
        self._finish(SessionState.ABORTED, reason)
        return [abort_frame(self.source, self.destination, reason, self.pgn, self.priority)]

    def _finish(self, state: SessionState, reason: int | None) -> None:
        self.state = state
        self.abort_reason = reason
        self._phase = _Phase.FINISHED

    def _cm_id(self) -> int:
        return frame_id(PGN_TP_CM, self.source, self.priority, self.destination)


class RtsCtsReceiver:
    """One incoming connection-mode transfer, opened by an RTS the manager has already validated.

    It answers at once (well inside Tr = 200 ms): CTS on start, the next CTS as soon as a block is
    complete, EoMA with the last DT. Any sequence error aborts: retransmission requests would need
    retry bookkeeping no emulated ECU needs.
    """

    def __init__(
        self,
        pgn: int,
        size: int,
        source: int,
        destination: int,
        packets_per_cts: int,
        priority: int = TP_PRIORITY,
    ) -> None:
        self.pgn = pgn
        self.size = size
        self.source = source
        self.destination = destination
        self.packets = -(-size // 7)
        self.packets_per_cts = packets_per_cts
        self.priority = priority
        self.state = SessionState.OPEN
        self.abort_reason: int | None = None
        self.result: Reassembled | None = None
        self._data = bytearray()
        self._next_seq = 1
        self._window_end = 0  # last sequence number the current CTS allows
        self._deadline = 0.0

    def start(self, now: float) -> list[TimedFrame]:
        return [self._cts(now)]

    def on_dt(self, data: bytes, now: float) -> list[TimedFrame]:
        if self.state is not SessionState.OPEN:
            return []
        if len(data) != 8:
            return self._abort(AbortReason.OTHER)
        seq = data[0]
        if seq < self._next_seq:
            return self._abort(AbortReason.DUPLICATE_SEQUENCE)
        if seq > self._next_seq:
            return self._abort(AbortReason.BAD_SEQUENCE)
        self._data += data[1:]
        self._next_seq += 1
        if self._next_seq > self.packets:
            self.state = SessionState.DONE
            self.result = Reassembled(
                self.pgn, self.source, bytes(self._data[: self.size]), now, self.destination
            )
            eoma = bytes([CM_EOMA, self.size & 0xFF, self.size >> 8, self.packets, 0xFF])
            return [TimedFrame(0.0, self._cm_id(), eoma + _pgn_bytes(self.pgn))]
        if self._next_seq > self._window_end:
            return [self._cts(now)]
        self._deadline = now + T1_S
        return []

    def on_abort(self, reason: int) -> None:
        if self.state is SessionState.OPEN:
            self.state = SessionState.ABORTED
            self.abort_reason = reason

    def poll(self, now: float) -> list[TimedFrame]:
        if self.state is SessionState.OPEN and now > self._deadline:
            return self._abort(AbortReason.TIMEOUT)
        return []

    def _cts(self, now: float) -> TimedFrame:
        count = min(self.packets_per_cts, self.packets - self._next_seq + 1)
        self._window_end = self._next_seq + count - 1
        self._deadline = now + T2_S
        cts = bytes([CM_CTS, count, self._next_seq, 0xFF, 0xFF])
        return TimedFrame(0.0, self._cm_id(), cts + _pgn_bytes(self.pgn))

    def _abort(self, reason: AbortReason) -> list[TimedFrame]:
        self.state = SessionState.ABORTED
        self.abort_reason = reason
        return [abort_frame(self.destination, self.source, reason, self.pgn, self.priority)]

    def _cm_id(self) -> int:
        return frame_id(PGN_TP_CM, self.destination, self.priority, self.source)


class TransportBusy(RuntimeError):
    """A transfer was requested while J1939-21's one-session-per-pair rule forbids it."""


class TransportManager:
    """Every transport session of the ECUs at ``addresses``: BAM and RTS/CTS, receive and send.

    Feed it every received frame and call ``poll`` regularly; both return the frames to put on the
    bus. Completed incoming messages queue up until ``take_messages``. Memory is bounded: at most
    ``max_sessions`` incoming RTS/CTS sessions (more are refused with abort reason 2), one BAM per
    source, and every session expires through ``poll``. ``counters`` counts everything abnormal and
    every session outcome (shared with the BAM receiver).
    """

    def __init__(
        self,
        addresses: set[int],
        packets_per_cts: int = 16,
        max_sessions: int = 16,
        priority: int = TP_PRIORITY,
    ) -> None:
        if not 1 <= packets_per_cts <= 0xFF:
            raise ValueError(f"packets per CTS {packets_per_cts} is outside 1..255")
        self.addresses = set(addresses)
        self.packets_per_cts = packets_per_cts
        self.max_sessions = max_sessions
        self.priority = priority
        self._bam = BamReceiver()
        self.counters = self._bam.counters
        self._rx: dict[tuple[int, int], RtsCtsReceiver] = {}  # (peer source, our address)
        self._tx: dict[tuple[int, int], RtsCtsSender] = {}  # (our address, peer destination)
        self._bam_tx_until: dict[int, float] = {}  # our source -> time its last BAM DT goes out
        self._messages: list[Reassembled] = []

    @property
    def open_sessions(self) -> int:
        return len(self._rx) + len(self._tx)

    def take_messages(self) -> list[Reassembled]:
        messages, self._messages = self._messages, []
        return messages

    def send(
        self, pgn: int, payload: bytes, source: int, destination: int, now: float, priority: int | None = None
    ) -> list[TimedFrame]:
        """Start a transfer: BAM for the global address (delays 50 ms apart), RTS/CTS otherwise."""
        prio = self.priority if priority is None else priority
        if destination == GLOBAL_ADDRESS:
            if self._bam_tx_until.get(source, -1.0) >= now:
                raise TransportBusy(f"a BAM from {source:#04x} is still going out")
            frames = bam_frames(pgn, payload, source, prio)
            self._bam_tx_until[source] = now + frames[-1].delay_s
            return frames
        if (source, destination) in self._tx:
            raise TransportBusy(f"an RTS/CTS session {source:#04x} -> {destination:#04x} is open")
        sender = RtsCtsSender(pgn, payload, source, destination, prio)
        self._tx[(source, destination)] = sender
        return sender.start(now)

    def on_frame(self, arbitration_id: int, data: bytes, now: float) -> list[TimedFrame]:
        fid = split_id(arbitration_id)
        if fid.source in self.addresses or fid.pgn not in (PGN_TP_CM, PGN_TP_DT):
            return []  # our own echo, or not transport
        if fid.destination == GLOBAL_ADDRESS:
            if fid.pgn == PGN_TP_CM:
                self._bam.on_cm(fid.source, fid.destination, data, now)
            else:
                done = self._bam.on_dt(fid.source, data, now)
                if done is not None:
                    self._messages.append(done)
            return []
        if fid.destination not in self.addresses:
            return []  # a session between two other nodes
        if fid.pgn == PGN_TP_DT:
            return self._on_dt(fid.source, fid.destination, data, now)
        return self._on_cm(fid.source, fid.destination, data, now)

    def poll(self, now: float) -> list[TimedFrame]:
        frames: list[TimedFrame] = []
        for session in [*self._rx.values(), *self._tx.values()]:
            frames += session.poll(now)
        self._reap()
        self._bam.expire(now)
        self._bam_tx_until = {s: t for s, t in self._bam_tx_until.items() if t >= now}
        return frames

    def _on_dt(self, peer: int, local: int, data: bytes, now: float) -> list[TimedFrame]:
        session = self._rx.get((peer, local))
        if session is None:
            self.counters["tp_dt_without_session"] += 1
            return []
        frames = session.on_dt(data, now)
        self._reap()
        return frames

    def _on_cm(self, peer: int, local: int, data: bytes, now: float) -> list[TimedFrame]:
        if len(data) != 8:
            self.counters["tp_cm_bad_length"] += 1
            return []
        control, pgn = data[0], cm_pgn(data)
        if control == CM_RTS:
            return self._on_rts(peer, local, data, now)
        frames: list[TimedFrame] = []
        if control in (CM_CTS, CM_EOMA):
            sender = self._tx.get((local, peer))
            if sender is None or sender.pgn != pgn:
                self.counters["tp_cm_without_session"] += 1
            else:
                frames = sender.on_cm(data, now)
        elif control == CM_ABORT:
            # An abort names only the PGN, so it may end our receive and our send session alike.
            self.counters[f"tp_abort_received_{_reason_name(data[1])}"] += 1
            sessions: list[RtsCtsReceiver | RtsCtsSender] = [
                s for s in (self._rx.get((peer, local)), self._tx.get((local, peer))) if s and s.pgn == pgn
            ]
            for session in sessions:
                if isinstance(session, RtsCtsReceiver):
                    session.on_abort(data[1])
                else:
                    session.on_cm(data, now)
            if not sessions:
                self.counters["tp_abort_without_session"] += 1
        else:
            self.counters["tp_cm_unknown_control"] += 1
        self._reap()
        return frames

    def _on_rts(self, peer: int, local: int, data: bytes, now: float) -> list[TimedFrame]:
        size, packets, limit, pgn = data[1] | data[2] << 8, data[3], data[4], cm_pgn(data)
        if (peer, local) in self._rx:
            # Reason 1 literally: keep the session in progress, refuse the second one.
            reason = AbortReason.BUSY
        elif size > MAX_SIZE:
            reason = AbortReason.TOO_LARGE
        elif size < MIN_SIZE or packets != -(-size // 7):
            reason = AbortReason.OTHER
        elif len(self._rx) >= self.max_sessions:
            reason = AbortReason.RESOURCES
        else:
            # A limit byte of 0 is meaningless; read it as "no limit" rather than stall the transfer.
            per_cts = min(self.packets_per_cts, limit or NO_CTS_LIMIT)
            session = RtsCtsReceiver(pgn, size, peer, local, per_cts, self.priority)
            self._rx[(peer, local)] = session
            return session.start(now)
        self.counters[f"tp_rts_refused_{reason.name.lower()}"] += 1
        return [abort_frame(local, peer, reason, pgn, self.priority)]

    def _reap(self) -> None:
        """Drop finished sessions, counting how each ended and queueing completed messages."""
        for key, rx in list(self._rx.items()):
            if rx.state is SessionState.DONE and rx.result is not None:
                self._messages.append(rx.result)
                self.counters["tp_rx_done"] += 1
            elif rx.state is SessionState.ABORTED:
                self.counters[f"tp_rx_abort_{_reason_name(rx.abort_reason or 0)}"] += 1
            else:
                continue
            del self._rx[key]
        for key, tx in list(self._tx.items()):
            if tx.state is SessionState.DONE:
                self.counters["tp_tx_done"] += 1
            elif tx.state is SessionState.ABORTED:
                self.counters[f"tp_tx_abort_{_reason_name(tx.abort_reason or 0)}"] += 1
            else:
                continue
            del self._tx[key]
