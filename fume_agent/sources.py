"""Which ECUs the agent hears, and when one falls silent or comes back.

Every group a source address sends (its 29-bit identifier less the priority) gets a period learned
from its own frames. A source is lost when it has sent nothing for LOST_AFTER_PERIODS of its fastest
group's period, and heard again at its next frame; each change is published as
``health/source/<sa>`` (1 lost, 0 heard), with the period, the silence and the last frame's time.

Silence is measured on the frames' own clock: against the newest frame while traffic flows (so a
reader that fell behind is not mistaken for a silent bus), and against that frame's time plus the
time since it was read when the bus is idle.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import can

# Checking at the poll interval (5 ms) on top of twice the period reports a lost source within
# three periods of its fastest group down to 10 ms groups (ETC1, EBC1), with 5 ms to spare.
LOST_AFTER_PERIODS = 2.0
CHECK_INTERVAL_S = 0.005
PERIOD_SMOOTHING = 0.1
# An interval this many periods long is a gap, not a period; one this short is a duplicate or a burst.
GAP_PERIODS = 4.0
MIN_PERIOD_S = 0.002
MAX_GROUPS = 2048  # identifiers tracked; the rest are counted (a flood of made-up ones stays bounded)
TRANSPORT_PF = (0xEB, 0xEC)  # TP.DT, TP.CM
PERIOD_REFRESH_S = 1.0  # a source's fastest period is looked for again this often (periods drift slowly)

Report = Callable[[str, float, float, dict[str, Any]], None]


@dataclass
class _Source:
    groups: dict[int, list[float]] = field(default_factory=dict)  # id → [last time, period]
    last_t: float = -math.inf
    period: float = math.nan  # of its fastest group
    period_t: float = -math.inf  # when that was last looked for
    lost: bool = False
    losses: int = 0

    def refresh_period(self, t: float) -> None:
        self.period = min((p for _, p in self.groups.values() if p == p), default=math.nan)
        self.period_t = t


class SourceWatch:
    def __init__(self, report: Report) -> None:
        self._report = report
        self._sources: dict[int, _Source] = {}
        self.tracked = 0  # identifiers with a period being learned, at most MAX_GROUPS
        self.untracked = 0
        self._newest_t = -math.inf
        self._newest_read = 0.0  # time.monotonic() when the newest frame was read
        self._checked_t = -math.inf

    def on_frame(self, frame: can.Message) -> None:
        if not frame.is_extended_id or frame.is_error_frame:
            return
        t = frame.timestamp
        address = frame.arbitration_id & 0xFF
        source = self._sources.get(address)
        if source is None:
            source = self._sources[address] = _Source()
        key = frame.arbitration_id & 0x03FFFFFF
        group = source.groups.get(key)
        if group is None and (key >> 16) & 0xFF in TRANSPORT_PF:
            pass  # a BAM's packets come 50 ms apart for a second at most: no period to miss
        elif group is None:
            if self.tracked >= MAX_GROUPS:
                self.untracked += 1
            else:
                self.tracked += 1
                source.groups[key] = [t, math.nan]
        else:
            last, period = group
            interval = t - last
            if interval >= MIN_PERIOD_S:
                if period != period:  # NaN: the first interval
                    group[1] = interval
                elif interval < GAP_PERIODS * period:
                    group[1] = period + PERIOD_SMOOTHING * (interval - period)
            if t > last:
                group[0] = t
        if source.period != source.period or t - source.period_t >= PERIOD_REFRESH_S:
            source.refresh_period(t)
        if source.lost:
            source.lost = False
            self._report(f"source/{address:02x}", 0.0, t, {"silent_s": round(t - source.last_t, 4)})
        if t > source.last_t:
            source.last_t = t
        if t > self._newest_t:
            self._newest_t = t
            self._newest_read = time.monotonic()
        if t - self._checked_t >= CHECK_INTERVAL_S:
            self.check(t)

    def on_idle(self) -> None:
        """The bus had nothing to read: the present on the frames' clock is the newest frame's time plus
        the time since it was read."""
        if self._newest_t > -math.inf:
            self.check(self._newest_t + time.monotonic() - self._newest_read)

    def check(self, now: float) -> None:
        self._checked_t = now
        for address, source in self._sources.items():
            if source.lost:
                continue
            period = source.period
            silent = now - source.last_t
            if silent > LOST_AFTER_PERIODS * period:  # False while no period is known (NaN)
                source.lost = True
                source.losses += 1
                extra = {
                    "period_s": round(period, 4),
                    "silent_s": round(silent, 4),
                    "last_frame_t": source.last_t,
                }
                self._report(f"source/{address:02x}", 1.0, now, extra)

    def describe(self) -> str:
        parts = [
            f"{address:#04x} {'LOST' if s.lost else 'heard'} ({s.losses} lost)"
            for address, s in sorted(self._sources.items())
            if s.losses or s.lost
        ]
        heard = len(self._sources)
        return f"sources: {heard} heard" + (f"; {', '.join(parts)}" if parts else ", none lost")
