"""J1939 decoding: a PGN index over the project's DBC, not-available checks, and BAM reassembly.

Messages are matched on PGN (priority ignored), unpacked raw along the layout cantools loaded from
the DBC, and each raw value is checked against the J1939 ranges before scaling, so not-available and
error codes become ``None``. A group of any length is decoded as far as its bytes go (EC1 grew over the
J1939-71 revisions: 34 bytes on older engines, 40 now; a sender may cut a group short): a parameter
beyond the received length is not available, which is not an error. Malformed traffic is counted by
reason, never raised. Identifiers with the reserved EDP bit set are not J1939.

The decoder decodes every sender alike: which sender to believe is ``source_selection``'s question,
and what is suspicious ``security``'s; address claims go to ``on_claim``.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass
from typing import NamedTuple

import can
import cantools

from bus_profiles import load_database
from fume_hil.j1939.ids import (
    PGN_ADDRESS_CLAIMED,
    PGN_REQUEST,
    PGN_TP_CM,
    PGN_TP_DT,
    split_id,
)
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


@dataclass(frozen=True, slots=True)
class _Layout:
    name: str  # cantools' Message.name and .length are properties: too slow to ask per frame
    length: int
    # name, start bit, mask, scale, offset, largest valid raw value
    signals: tuple[tuple[str, int, int, float, float, int], ...]
    wanted: bool


# What an arbitration id means, worked out once (a bus carries a few hundred distinct ids): layout (None
# for transport, network management, a group the DBC does not know or a refused frame), PGN, source,
# destination, and the counter a refused frame goes to (None when it is not refused).
_Route = tuple[_Layout | None, int, int, int, str | None]
EDP_BIT = 1 << 25  # extended data page: reserved in J1939 (set, the identifier is ISO 15765-3's)


# Decoded's generated __new__ is a Python wrapper around tuple.__new__: the same tuple, made for less
# (one per decoded frame).
_make_decoded = tuple.__new__
_MAX_ROUTES = 4096  # random identifiers (a fuzzed or foreign bus) must not grow the cache without bound
_GOOD = frozenset(
    {
        "frames",
        "decoded",
        "network_management",
        "tp_bam_complete",
        "not_wanted",
        "unknown_pgn",
        "transport",
        "raw_handled",
    }
)
_finite = math.isfinite  # one name to look up per frame, not two


def _rejection(frame: can.Message) -> str:
    if frame.is_error_frame:
        return "error_frames"
    if frame.is_remote_frame or not frame.is_extended_id:
        return "not_j1939"
    return "timestamp_not_finite"  # it would sort nowhere in a history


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
            self._index[pgn] = _Layout(
                message.name,
                message.length,
                signals,
                wanted is None or message.name in wanted,
            )
        self.bam = BamReceiver()
        # --- hook: groups outside the DBC (DM1) go, as payload bytes, to whoever parses them itself.
        self.raw_handlers: dict[int, Callable[[int, float, bytes], None]] = {}
        self._routes: dict[int, _Route] = {}
        # --- hook: told of every address claim (source address, NAME, frame time); a Cannot Claim
        # comes from the null address.
        self.on_claim: Callable[[int, int, float], None] | None = None
        # The per-frame outcomes are plain ints (a Counter update costs more than the rest of a
        # frame's routing); the rare ones go to the Counter. ``counters`` merges them.
        self._frames = 0
        self._decoded = 0
        self._not_wanted = 0
        self._other: Counter[str] = Counter()

    @property
    def counters(self) -> Counter[str]:
        """Frames by outcome (a snapshot; BAM reassembly's own counters are in ``bam.counters``)."""
        counts = self._other.copy()
        for reason, count in (
            ("frames", self._frames),
            ("decoded", self._decoded),
            ("not_wanted", self._not_wanted),
        ):
            if count:
                counts[reason] = count
        return counts

    def feed(self, frame: can.Message) -> Decoded | None:
        """Decode one frame; returns ``None`` for frames that carry no application data (or are bad)."""
        self._frames += 1
        if (
            frame.is_error_frame
            or frame.is_remote_frame
            or not frame.is_extended_id
            or not _finite(frame.timestamp)
        ):
            self._other[_rejection(frame)] += 1
            return None
        route = self._routes.get(frame.arbitration_id) or self._route(frame.arbitration_id)
        layout, pgn, source, destination, refused = route
        data = frame.data
        if layout is not None and layout.wanted and len(data) == layout.length:
            return self._unpack(layout, pgn, source, frame.timestamp, data)
        if layout is not None:
            return self._decode(pgn, source, frame.timestamp, data)  # not wanted, or of another length
        if refused is not None:
            self._other[refused] += 1
            return None
        if pgn == PGN_TP_CM:
            self._other["transport"] += 1
            self.bam.expire(frame.timestamp)  # abandoned sessions go when transport traffic comes
            self.bam.on_cm(source, destination, bytes(data), frame.timestamp)
            return None
        if pgn == PGN_TP_DT:
            self._other["transport"] += 1
            done = self.bam.on_dt(source, bytes(data), frame.timestamp)
            if done is None:
                return None
            return self._decode(done.pgn, done.source, done.timestamp, done.data)
        if pgn == PGN_ADDRESS_CLAIMED:
            self._on_claim(source, data, frame.timestamp)
            return None
        return self._decode(pgn, source, frame.timestamp, data)  # outside the DBC: a raw handler, or counted

    def _route(self, arbitration_id: int) -> _Route:
        fid = split_id(arbitration_id)
        transport = fid.pgn in (PGN_TP_CM, PGN_TP_DT)
        layout = None if transport else self._index.get(fid.pgn)
        refused = None
        if arbitration_id & EDP_BIT:
            layout, refused = None, "reserved_edp_bit"
        route = (layout, fid.pgn, fid.source, fid.destination, refused)
        if len(self._routes) < _MAX_ROUTES:
            self._routes[arbitration_id] = route
        return route

    def _on_claim(self, source: int, data: bytes | bytearray, timestamp: float) -> None:
        if len(data) != 8:
            self._other["bad_length_address_claim"] += 1
            return
        self._other["network_management"] += 1
        if self.on_claim is not None:
            self.on_claim(source, int.from_bytes(data, "little"), timestamp)

    def _decode(self, pgn: int, source: int, timestamp: float, data: bytes | bytearray) -> Decoded | None:
        layout = self._index.get(pgn)
        if layout is None:
            # --- hook: raw_handlers (see __init__)
            raw = self.raw_handlers.get(pgn)
            if raw is not None:
                self._other["raw_handled"] += 1
                raw(source, timestamp, bytes(data))
                return None
            # --- end of hook
            self._other["network_management" if pgn in NETWORK_MANAGEMENT else "unknown_pgn"] += 1
            return None
        if not layout.wanted:
            self._not_wanted += 1
            return None
        # Another length than the DBC's: bytes past the layout are another revision's, and a parameter
        # the received bytes do not reach is not available.
        decoded = self._unpack(layout, pgn, source, timestamp, data[: layout.length])
        present = 8 * len(data)
        if present < 8 * layout.length:
            for name, start, mask, *_ in layout.signals:
                if start + mask.bit_length() > present:
                    decoded.values[name] = None
        return decoded

    def _unpack(
        self, layout: _Layout, pgn: int, source: int, timestamp: float, data: bytes | bytearray
    ) -> Decoded:
        # The layout is the DBC's as cantools loaded it; unpacking it directly is ~4x cheaper than
        # Message.decode and gives the same raw values (tested), which the J1939 ranges need anyway.
        word = int.from_bytes(data, "little")
        values: dict[str, float | None] = {}
        for name, start, mask, scale, offset, largest in layout.signals:
            raw = (word >> start) & mask
            values[name] = raw * scale + offset if raw <= largest else None
        self._decoded += 1
        return _make_decoded(Decoded, (layout.name, pgn, source, timestamp, values))

    def count(self, reason: str) -> int:
        """Frames counted under one of the rare outcomes (a refusal's reason)."""
        return self._other[reason]

    def unaccounted(self) -> int:
        """Frames (and reassembled messages) without exactly one outcome among ``counters``: always 0.

        Every frame ends in one outcome (decoded, not wanted, transport, a reason it was refused...),
        and so does every message reassembled from transport frames."""
        counts = self.counters
        outcomes = sum(count for reason, count in counts.items() if reason != "frames")
        return counts["frames"] + self.bam.counters["tp_bam_complete"] - outcomes

    def malformed(self) -> int:
        """Frames that break the rules."""
        return sum(count for reason, count in self.report().items() if reason not in _GOOD)

    def report(self) -> dict[str, int]:
        counts = dict(self.counters)
        counts.update(self.bam.counters)
        return dict(sorted(counts.items()))
