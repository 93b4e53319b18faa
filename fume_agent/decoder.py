"""J1939 decoding: a PGN index over the project's DBC, not-available checks, and BAM reassembly.

Messages are matched on PGN alone (priority and source address ignored), unpacked raw along the
layout cantools loaded from the DBC, and each raw value is checked against the J1939 ranges before
scaling, so not-available and error codes become ``None``. Malformed traffic is counted by reason,
never raised.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import can
import cantools

from bus_profiles import load_database
from fume_hil.j1939.ids import PGN_ADDRESS_CLAIMED, PGN_REQUEST, PGN_TP_CM, PGN_TP_DT, split_id
from fume_hil.j1939.raw import valid_max
from fume_hil.j1939.transport import BamReceiver

NETWORK_MANAGEMENT = {PGN_ADDRESS_CLAIMED, PGN_REQUEST, 0xE800}


class Decoded(NamedTuple):
    """One decoded group (a tuple: one is made for every frame the agent reads)."""

    name: str
    pgn: int
    source: int
    timestamp: float
    values: dict[str, float | None]


@dataclass(frozen=True)
class _Layout:
    message: cantools.database.Message
    # name, start bit, mask, scale, offset, largest valid raw value
    signals: tuple[tuple[str, int, int, float, float, int], ...]
    wanted: bool


# A bus carries a few hundred distinct identifiers: remember their split instead of redoing it per frame.
_split_id = lru_cache(maxsize=4096)(split_id)


class J1939Decoder:
    """``wanted`` names the groups to unpack (default: all), or maps each to the signals to unpack;
    other groups are still length-checked and counted, so a consumer that reads a few signals does
    not pay for decoding the rest."""

    def __init__(
        self,
        database: cantools.database.Database | None = None,
        wanted: Collection[str] | Mapping[str, Collection[str]] | None = None,
    ) -> None:
        database = database or load_database()
        self._index: dict[int, _Layout] = {}
        for message in database.messages:
            pgn = split_id(message.frame_id).pgn
            for signal in message.signals:
                if signal.byte_order != "little_endian" or signal.is_signed or signal.is_float:
                    raise ValueError(
                        f"{message.name}.{signal.name}: only little-endian unsigned signals unpack"
                    )
            signals = tuple(
                (
                    signal.name,
                    signal.start,
                    (1 << signal.length) - 1,
                    float(signal.scale),
                    float(signal.offset),
                    valid_max(signal.length),
                )
                for signal in message.signals
                if not isinstance(wanted, Mapping) or signal.name in wanted.get(message.name, ())
            )
            self._index[pgn] = _Layout(message, signals, wanted is None or message.name in wanted)
        self.bam = BamReceiver()
        self.counters: Counter[str] = Counter()
        # --- hook: groups outside the DBC (DM1) go, as payload bytes, to whoever parses them itself.
        self.raw_handlers: dict[int, Callable[[int, float, bytes], None]] = {}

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
        fid = _split_id(frame.arbitration_id)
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
            # --- hook: raw_handlers (see __init__)
            raw = self.raw_handlers.get(pgn)
            if raw is not None:
                raw(source, timestamp, data)
                return None
            # --- end of hook
            self.counters["network_management" if pgn in NETWORK_MANAGEMENT else "unknown_pgn"] += 1
            return None
        if len(data) != layout.message.length:
            self.counters[f"bad_length_{layout.message.name}"] += 1
            return None
        if not layout.wanted:
            self.counters["not_wanted"] += 1
            return None
        # The layout is the DBC's as cantools loaded it; unpacking it directly is ~4x cheaper than
        # Message.decode and gives the same raw values (tested), which the J1939 ranges need anyway.
        word = int.from_bytes(data, "little")
        values: dict[str, float | None] = {}
        for name, start, mask, scale, offset, largest in layout.signals:
            raw = (word >> start) & mask
            values[name] = raw * scale + offset if raw <= largest else None
        self.counters["decoded"] += 1
        return Decoded(layout.message.name, pgn, source, timestamp, values)

    def malformed(self) -> int:
        good = ("frames", "decoded", "network_management", "tp_bam_complete", "not_wanted")
        counts = dict(self.counters)
        counts.update(self.bam.counters)
        return sum(
            count for reason, count in counts.items() if reason not in good and reason != "unknown_pgn"
        )

    def report(self) -> dict[str, int]:
        counts = dict(self.counters)
        counts.update(self.bam.counters)
        return dict(sorted(counts.items()))
