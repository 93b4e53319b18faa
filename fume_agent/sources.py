"""Which ECUs the agent hears, and when one falls silent or comes back.

Every group a source address sends (its 29-bit identifier less the priority) gets a period learned
from its own frames. A source is lost when it has sent nothing for LOST_AFTER_PERIODS of its fastest
group's period, and heard again at its next frame; each change is published as
``health/source/<sa>`` (1 lost, 0 heard), with the period, the silence and the last frame's time.

Silence is measured on the frames' own clock: against the newest frame while traffic flows (so a
reader that fell behind is not mistaken for a silent bus), and against that frame's time plus the
time since it was read when the bus is idle.

Frames missing by schedule: the slots of a scheduled group's grid (one period apart) that no frame
filled never arrived (lost on the way, dropped by the receiver, or never sent); they are counted, per
source and in all. Over the last LOSS_WINDOW_S the share of scheduled frames missing is
``loss_share``; above DEGRADED_SHARE the agent's estimates are published as degraded
(fume_agent.outputs), and ``health/bus/degraded`` says when that starts (1) and ends (0), looked at
every half window.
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
# The period follows the intervals of one slot (a gap or a burst teaches it nothing).
PERIOD_SMOOTHING = 0.1
MIN_PERIOD_S = 0.002  # an interval this short is a duplicate or a burst
MAX_GROUPS = 2048  # identifiers tracked; the rest are counted (a flood of made-up ones stays bounded)
TRANSPORT_PF = (0xEB, 0xEC)  # TP.DT, TP.CM
PERIOD_REFRESH_S = 1.0  # a source's fastest period is looked for again this often (periods drift slowly)
# Frames missing by schedule are counted on each group's grid of slots, one period apart and kept at
# its earliest frames (a sender is late, never early): a frame up to (1 - EARLY_SLOTS) of a period late
# still fills its own slot, so a late frame and the next one on time are one slot apart each.
EARLY_SLOTS = 0.25
GRID_FOLLOW = 0.02  # of a late frame's lateness the grid follows (oscillators drift)
# A group counts as scheduled after LEARN_INTERVALS intervals, of which at least MIN_ON_TIME_SHARE came
# within ON_TIME_SLOTS of their slot's start. Random traffic (a stress profile's filler) is on time
# 30 % of the time and its misses would be made up; a schedule, loaded host or not, mostly.
LEARN_INTERVALS = 50
ON_TIME_SLOTS = 0.15
MIN_ON_TIME_SHARE = 0.6
# Groups sent while a need lasts, whose pauses are no missed frames: TSC1 (sent only while overriding
# the engine, as a transmission does during a shift), Acknowledgement, Request, Address Claimed.
ON_DEMAND_PF = (0x00, 0xE8, 0xEA, 0xEE)
LOSS_WINDOW_S = 5.0
DEGRADED_SHARE = 0.02

Report = Callable[[str, float, float, dict[str, Any]], None]


@dataclass
class _Source:
    # id → [last time, period, its grid's slot for the last frame, intervals, intervals on time]
    groups: dict[int, list[float]] = field(default_factory=dict)
    last_t: float = -math.inf
    period: float = math.nan  # of its fastest group
    period_t: float = -math.inf  # when that was last looked for
    lost: bool = False
    losses: int = 0
    missing: int = 0  # frames missing by schedule

    def refresh_period(self, t: float) -> None:
        self.period = min(
            (group[1] for group in self.groups.values() if group[1] == group[1]), default=math.nan
        )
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
        self.missing = 0  # frames missing by schedule, all sources
        self.received = 0  # frames of groups with a known period
        # [start of the window's newer half, missing and received in it, and in the older half]
        self._window = [-math.inf, 0, 0, 0, 0]
        self._reported_degraded = False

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
                source.groups[key] = [t, math.nan, t, 0, 0]
        else:
            last, period, grid, intervals, on_time = group
            interval = t - last
            if interval >= MIN_PERIOD_S:
                if period != period:  # NaN: the first interval
                    group[1], group[2] = interval, t
                else:
                    slots = (t - grid) / period  # from the previous frame's slot
                    filled = math.floor(slots + EARLY_SLOTS)
                    late = slots - filled
                    if filled == 1:
                        group[1] = period + PERIOD_SMOOTHING * (interval - period)
                    group[2] = grid + (filled + (late if late < 0 else GRID_FOLLOW * late)) * period
                    group[3] = intervals = intervals + 1
                    if abs(late) < ON_TIME_SLOTS:
                        group[4] = on_time = on_time + 1
                    if (
                        intervals > LEARN_INTERVALS
                        and on_time >= MIN_ON_TIME_SHARE * intervals
                        and (key >> 16) & 0xFF not in ON_DEMAND_PF
                    ):
                        self._count(source, t, max(filled - 1, 0))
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

    def _count(self, source: _Source, t: float, missed: int) -> None:
        window = self._window
        if t - window[0] >= LOSS_WINDOW_S / 2:  # the newer half becomes the older one
            window[:] = [t, 0, 0, window[1], window[2]] if t - window[0] < LOSS_WINDOW_S else [t, 0, 0, 0, 0]
            if self.degraded != self._reported_degraded:
                self._reported_degraded = not self._reported_degraded
                extra = {"missing_share": round(self.loss_share, 4), "missing_frames": self.missing}
                self._report("bus/degraded", float(self._reported_degraded), t, extra)
        window[1] += missed
        window[2] += 1
        self.received += 1
        if missed:
            source.missing += missed
            self.missing += missed

    @property
    def loss_share(self) -> float:
        """The share of scheduled frames missing over the last LOSS_WINDOW_S (the last half-window
        or two of frames)."""
        _, missing, received, older_missing, older_received = self._window
        missing += older_missing
        expected = missing + received + older_received
        return missing / expected if expected else 0.0

    @property
    def newest_t(self) -> float:
        """The newest frame's time (0 before any)."""
        return self._newest_t if self._newest_t > -math.inf else 0.0

    @property
    def degraded(self) -> bool:
        return self.loss_share > DEGRADED_SHARE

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
            f"{address:#04x} {'LOST' if s.lost else 'heard'} ({s.losses} lost, {s.missing} frames missing)"
            for address, s in sorted(self._sources.items())
            if s.losses or s.lost or s.missing
        ]
        heard = len(self._sources)
        expected = self.received + self.missing
        share = 100 * self.missing / expected if expected else 0.0
        line = f"sources: {heard} heard" + (f"; {', '.join(parts)}" if parts else ", none lost")
        return f"{line}; frames missing by schedule {self.missing} ({share:.2f} % of {expected})"
