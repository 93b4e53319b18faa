"""J1939 decoding: a PGN index over the project's DBC, not-available checks, and BAM reassembly.

Messages are matched on PGN alone (priority and source address ignored), decoded raw with
cantools, and each raw value is checked against the J1939 ranges before scaling, so not-available
and error codes become ``None``. Malformed traffic is counted by reason, never raised.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import can
import cantools

from bus_profiles import load_database
from fume_hil.j1939.ids import PGN_ADDRESS_CLAIMED, PGN_REQUEST, PGN_TP_CM, PGN_TP_DT, split_id
from fume_hil.j1939.raw import valid_max
from fume_hil.j1939.transport import BamReceiver

NETWORK_MANAGEMENT = {PGN_ADDRESS_CLAIMED, PGN_REQUEST, 0xE800}


@dataclass(frozen=True)
class Decoded:
    name: str
    pgn: int
    source: int
    timestamp: float
    values: dict[str, float | None]


@dataclass(frozen=True)
class _Layout:
    message: cantools.database.Message
    signals: tuple[tuple[str, float, float, int], ...]  # name, scale, offset, largest valid raw


class J1939Decoder:
    def __init__(self, database: cantools.database.Database | None = None) -> None:
        database = database or load_database()
        self._index: dict[int, _Layout] = {}
        for message in database.messages:
            pgn = split_id(message.frame_id).pgn
            signals = tuple(
                (signal.name, float(signal.scale), float(signal.offset), valid_max(signal.length))
                for signal in message.signals
            )
            self._index[pgn] = _Layout(message, signals)
        self.bam = BamReceiver()
        self.counters: Counter[str] = Counter()

    def names(self) -> list[str]:
        return sorted(layout.message.name for layout in self._index.values())

    def feed(self, frame: can.Message) -> Decoded | None:
        """Decode one frame; returns ``None`` for frames that carry no application data (or are bad)."""
        counters = self.counters
        counters["frames"] += 1
        if frame.is_error_frame:
            counters["error_frames"] += 1
            return None
        if not frame.is_extended_id or frame.is_remote_frame:
            counters["not_j1939"] += 1
            return None
        fid = split_id(frame.arbitration_id)
        pgn = fid.pgn
        data = bytes(frame.data)
        if pgn == PGN_TP_CM:
            self.bam.on_cm(fid.source, fid.destination, data, frame.timestamp)
            return None
        if pgn == PGN_TP_DT:
            done = self.bam.on_dt(fid.source, data, frame.timestamp)
            return None if done is None else self._decode(done.pgn, done.source, done.timestamp, done.data)
        return self._decode(pgn, fid.source, frame.timestamp, data)

    def _decode(self, pgn: int, source: int, timestamp: float, data: bytes) -> Decoded | None:
        layout = self._index.get(pgn)
        if layout is None:
            self.counters["network_management" if pgn in NETWORK_MANAGEMENT else "unknown_pgn"] += 1
            return None
        if len(data) != layout.message.length:
            self.counters[f"bad_length_{layout.message.name}"] += 1
            return None
        raw = layout.message.decode(data, decode_choices=False, scaling=False)
        values: dict[str, float | None] = {}
        for name, scale, offset, largest in layout.signals:
            value = raw[name]
            values[name] = value * scale + offset if 0 <= value <= largest else None
        self.counters["decoded"] += 1
        return Decoded(layout.message.name, pgn, source, timestamp, values)

    def malformed(self) -> int:
        good = ("frames", "decoded", "network_management", "tp_bam_complete")
        counts = dict(self.counters)
        counts.update(self.bam.counters)
        return sum(
            count for reason, count in counts.items() if reason not in good and reason != "unknown_pgn"
        )

    def report(self) -> dict[str, int]:
        counts = dict(self.counters)
        counts.update(self.bam.counters)
        return dict(sorted(counts.items()))
