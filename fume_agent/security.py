"""What on the bus is suspicious, as reports with time, address and NAME(s): fed every frame and every
address claim the decoder sees.

Several senders of one group is normal J1939 traffic (real-tractor-bus.md) and not reported. What is:

- ``address_contested``: a second NAME claims an address. Arbitration gives it to the lower NAME, whose
  frames stay decoded: a listener cannot tell the two nodes' frames apart, so they are judged by content
  (the rate check below) instead of being refused.
- ``address_takeover``: a holder answers a competing claim with Cannot Claim (a claim from the null
  address) and so goes silent; the report names who took which address and the groups it had sent.
- ``interleaved_stream``: a group from one address arriving well above the schedule learned for it in
  its first LEARN_S (a second stream woven into the sender's): in a WINDOW_S window, RATE_FACTOR times
  as many frames as its period gives for the time it was sending (pauses of GAP_PERIODS or more, TSC1
  between shifts, do not count), MIN_SHORT of them less than SHORT_PERIODS of a period after the last.
  A second stream doubles the rate; jitter and the odd answer to a Request do not move it, and a
  filler that sends what a load target leaves (mrap_stress) only ever sends fewer.
- ``foreign_tsc1``: TSC1 to an engine from an address whose function has no business commanding it.
- ``request_burst``: REQUEST_BURST Requests or more within a second from one address (a cab controller
  asks about once a second; a flood makes every ECU answer at once).

Each is reported once per episode: again only after a window in which it was not seen.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import can

from fume_agent.address_book import (
    BRAKES,
    CRUISE_CONTROL,
    DRIVELINE_RETARDER,
    ENGINE,
    ENGINE_RETARDER,
    TRANSMISSION,
    AddressBook,
)
from fume_hil.j1939.ids import NULL_ADDRESS, PGN_ADDRESS_CLAIMED, PGN_REQUEST, PGN_TP_CM, PGN_TP_DT

LEARN_S = 20.0
WINDOW_S = 5.0
SHORT_PERIODS = 0.6
RATE_FACTOR = 1.5
MIN_SHORT = 3
MIN_INTERVAL_S = 0.001
GAP_PERIODS = 4.0  # an interval this many periods long is a pause (TSC1 between shifts), not a period
REQUEST_BURST = 10
# Functions that command an engine's torque or speed (J1939-71 TSC1: transmission, brakes/ABS-EBS,
# retarders; cruise control where it is its own ECU).
ENGINE_COMMANDERS = frozenset({TRANSMISSION, BRAKES, ENGINE_RETARDER, DRIVELINE_RETARDER, CRUISE_CONTROL})
PGN_TSC1 = 0x0000
PGN_ACKNOWLEDGEMENT = 0xE800
# Not judged by rate: bursty by nature (transport) or judged otherwise (claims, requests).
_NOT_RATED = frozenset({PGN_TP_CM, PGN_TP_DT, PGN_ADDRESS_CLAIMED, PGN_REQUEST, PGN_ACKNOWLEDGEMENT})

_RATED, _UNRATED, _REQUEST = 0, 1, 2


@dataclass(frozen=True)
class SecurityReport:
    kind: str
    t: float
    address: int
    names: tuple[int, ...]  # the NAMEs involved, the address's holder first where there is one
    detail: dict[str, Any] = field(default_factory=dict)

    def fields(self) -> dict[str, Any]:
        """For a JSON sample: addresses and NAMEs in hex, as J1939 tools print them."""
        return {
            "address": f"0x{self.address:02x}",
            "names": [f"0x{n:016x}" for n in self.names],
            **self.detail,
        }

    def describe(self) -> str:
        names = ", ".join(f"{n:016x}" for n in self.names) or "no claim heard"
        extra = ", ".join(f"{key} {value}" for key, value in self.detail.items())
        return f"{self.kind} at {self.t:.3f} s from 0x{self.address:02x} (NAME {names}): {extra}"


class _Stream:
    """One identifier's timing (priority masked): its schedule while learning, then its short intervals."""

    __slots__ = (
        "active",
        "flagged",
        "gap_limit",
        "intervals",
        "kind",
        "last_t",
        "learn_until",
        "period",
        "short_limit",
        "shorts",
    )

    def __init__(self, kind: int, t: float) -> None:
        self.kind = kind
        self.last_t = t
        self.period = math.nan
        self.learn_until = t + LEARN_S
        self.short_limit = -math.inf  # nothing is short, nor counted, before the schedule is learned
        self.gap_limit = -math.inf
        self.intervals = 0
        self.shorts = 0
        self.active = 0.0  # time it was sending in this window: the intervals counted, added up
        self.flagged = False


class SecurityMonitor:
    def __init__(
        self,
        report: Callable[[SecurityReport], None],
        book: AddressBook | None = None,
        group_names: Mapping[int, str] | None = None,
    ) -> None:
        """``group_names``: PGN → name, for the reports (groups outside it are named by PGN)."""
        self._report = report
        self.book = book if book is not None else AddressBook()
        self._names = dict(group_names or {})
        self._streams: dict[int, _Stream] = {}
        self._window_end = -math.inf
        # source -> [window start, Requests in it, whether this burst (of consecutive windows) was reported]
        self._requests: dict[int, list[Any]] = {}
        self._incumbent: dict[int, int] = {}  # contested address -> the NAME that held it before
        self._sent: dict[int, set[int]] = {}  # address -> PGNs heard from it, for a takeover's report
        self.reports: list[SecurityReport] = []

    # --- frames ---------------------------------------------------------------------------------

    def on_frame(self, frame: can.Message) -> None:
        if not frame.is_extended_id or frame.is_error_frame or frame.is_remote_frame:
            return
        t = frame.timestamp
        key = frame.arbitration_id & 0x03FFFFFF  # without the priority: at another one, the same stream
        stream = self._streams.get(key)
        if stream is None:
            self._streams[key] = self._first(key, t)
        elif stream.kind == _RATED:
            interval = t - stream.last_t
            stream.last_t = t
            if t < stream.learn_until:
                self._learn(stream, interval)
            elif interval < stream.gap_limit:
                stream.intervals += 1
                stream.active += interval
                if interval < stream.short_limit:
                    stream.shorts += 1
        elif stream.kind == _REQUEST:
            self._on_request(key & 0xFF, t, bytes(frame.data))
        if t >= self._window_end:
            self._close_window(t)

    def _first(self, key: int, t: float) -> _Stream:
        pf, ps, source = (key >> 16) & 0xFF, (key >> 8) & 0xFF, key & 0xFF
        pgn = (key >> 8) & 0x3FFFF if pf >= 0xF0 else (key >> 8) & 0x3FF00
        self._sent.setdefault(source, set()).add(pgn)
        if pgn == PGN_TSC1:
            self._judge_tsc1(source, ps, t)
        if pgn == PGN_REQUEST:
            return _Stream(_REQUEST, t)
        return _Stream(_UNRATED if pgn in _NOT_RATED else _RATED, t)

    @staticmethod
    def _learn(stream: _Stream, interval: float) -> None:
        if interval < MIN_INTERVAL_S:  # frames stamped alike (a logger's resolution): no period in it
            return
        period = stream.period
        if period != period or interval < 0.5 * period:  # the first, or a faster schedule than thought
            stream.period = interval
        elif interval < GAP_PERIODS * period:
            stream.period = period + 0.1 * (interval - period)
        stream.short_limit = SHORT_PERIODS * stream.period
        stream.gap_limit = GAP_PERIODS * stream.period

    def _close_window(self, t: float) -> None:
        for key, stream in self._streams.items():
            if stream.kind != _RATED or t < stream.learn_until:
                continue
            surge = (
                stream.shorts >= MIN_SHORT and stream.intervals * stream.period >= RATE_FACTOR * stream.active
            )
            if surge and not stream.flagged:
                self._interleaved(key, stream, t)
            stream.flagged = surge
            stream.intervals = stream.shorts = 0
            stream.active = 0.0
        self._window_end = t + WINDOW_S

    def _interleaved(self, key: int, stream: _Stream, t: float) -> None:
        pf, source = (key >> 16) & 0xFF, key & 0xFF
        pgn = (key >> 8) & 0x3FFFF if pf >= 0xF0 else (key >> 8) & 0x3FF00
        self._emit(
            "interleaved_stream",
            t,
            source,
            self._holder(source),
            group=self._group(pgn),
            pgn=pgn,
            schedule_ms=round(stream.period * 1e3, 2),
            rate_hz=round(stream.intervals / stream.active, 1),
            schedule_hz=round(1.0 / stream.period, 1),
            short_intervals=stream.shorts,
            window_s=WINDOW_S,
        )

    def _judge_tsc1(self, source: int, destination: int, t: float) -> None:
        commander = self.book.function(source)
        if self.book.function(destination) == ENGINE and commander not in ENGINE_COMMANDERS:
            self._emit(
                "foreign_tsc1",
                t,
                source,
                self._holder(source),
                destination=f"0x{destination:02x}",
                function=commander,
            )

    def _on_request(self, source: int, t: float, data: bytes) -> None:
        window = self._requests.get(source)
        if window is None or t - window[0] >= 1.0:
            ongoing = window is not None and window[1] >= REQUEST_BURST  # the burst goes on: reported
            window = self._requests[source] = [t, 0, ongoing]
        window[1] += 1
        if window[1] >= REQUEST_BURST and not window[2]:
            window[2] = True
            pgn = int.from_bytes(data[:3], "little") if len(data) >= 3 else None
            self._emit(
                "request_burst", t, source, self._holder(source), requests_in_1s=REQUEST_BURST, last_pgn=pgn
            )

    # --- address claims -------------------------------------------------------------------------

    def on_claim(self, source: int, name: int, t: float) -> None:
        """An Address Claimed (from the null address: a Cannot Claim)."""
        book = self.book
        if source == NULL_ADDRESS:
            for address in book.give_up(name):
                if self._incumbent.get(address) == name:  # the holder yielded (a contender lost: no news)
                    self._takeover(address, name, t)
            return
        if source > NULL_ADDRESS:
            return
        before = book.holder(source)
        if book.claim(source, name):
            holder = book.holder(source)
            if before is not None and holder != before:
                self._incumbent[source] = before
            others = sorted(n for n in book.claims[source] if n != holder)
            self._emit(
                "address_contested",
                t,
                source,
                (holder, *others),
                holder=f"0x{holder:016x}",
                claimant=f"0x{name:016x}",
            )

    def _takeover(self, address: int, name: int, t: float) -> None:
        del self._incumbent[address]
        holder = self.book.holder(address)
        lost = sorted(self._group(pgn) for pgn in self._sent.get(address, ()) if pgn not in _NOT_RATED)
        self._sent.pop(address, None)  # what comes from it from now on is the new holder's
        self._emit(
            "address_takeover",
            t,
            address,
            (name,) if holder is None else (holder, name),
            taken_by=None if holder is None else f"0x{holder:016x}",
            gave_up=f"0x{name:016x}",
            lost_groups=lost,
        )

    # --- reporting ------------------------------------------------------------------------------

    def _holder(self, address: int) -> tuple[int, ...]:
        holder = self.book.holder(address)
        return () if holder is None else (holder,)

    def _group(self, pgn: int) -> str:
        return self._names.get(pgn, f"PGN{pgn}")

    def _emit(self, kind: str, t: float, address: int, names: tuple[int, ...], **detail: Any) -> None:
        report = SecurityReport(kind, t, address, names, detail)
        self.reports.append(report)
        self._report(report)

    def describe(self) -> str:
        if not self.reports:
            return "security: nothing suspicious"
        kinds = Counter(report.kind for report in self.reports)
        return (
            f"security: {len(self.reports)} suspicious ("
            + ", ".join(f"{k} {n}" for k, n in kinds.items())
            + ")"
        )
