"""An ECU's own diagnostics: the trouble codes it raises from what its sensors show (J1939-73 DM1).

Each monitor (a bus profile's ``[[ecus.<name>.monitors]]``) watches one signal the ECU measures against
a threshold, possibly engine-speed dependent, with a debounce either way and a hysteresis to clear.
An ECU raises codes only for what it can see itself: a coolant over-temperature or a low oil pressure,
never a friction, fuel-map, rolling-resistance or payload fault, which show in no sensor of its own.
A monitor reads the true value of its signal: the ECU's own sensor, ahead of the bus profile's noise.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable, Mapping

from bus_profiles import MonitorProfile
from fume_hil.j1939.dm1 import OCCURRENCE_MAX, Dtc

State = Mapping[str, float]


class Monitor:
    def __init__(self, profile: MonitorProfile, source: Callable[[State], float | None]) -> None:
        self.profile = profile
        self._source = source
        self._rpm = [rpm for rpm, _ in profile.threshold]
        self._values = [value for _, value in profile.threshold]
        self.active = False
        self.occurrences = 0  # times it became active; kept while inactive (J1939-73 OC)
        self._since: float | None = None  # when the condition that would flip `active` began

    def threshold(self, rpm: float) -> float:
        xs, ys = self._rpm, self._values
        i = bisect.bisect_right(xs, rpm)
        if i == 0:
            return ys[0]
        if i == len(xs):
            return ys[-1]
        return ys[i - 1] + (ys[i] - ys[i - 1]) * (rpm - xs[i - 1]) / (xs[i] - xs[i - 1])

    def update(self, t: float, state: State) -> bool:
        """Look at the signal now; True when the DTC became active or inactive."""
        value = self._source(state)
        if value is None:
            return False
        p = self.profile
        limit = self.threshold(state["engine_speed_rpm"])
        margin = (value - limit) if p.above else (limit - value)  # > 0: beyond the threshold
        flipping = margin <= -p.hysteresis if self.active else margin > 0
        if not flipping:
            self._since = None
            return False
        if self._since is None:
            self._since = t
        if t - self._since < p.debounce_s - 1e-9:
            return False
        self._since = None
        self.active = not self.active
        if self.active:
            self.occurrences = min(self.occurrences + 1, OCCURRENCE_MAX - 1)  # 0x7F means "not available"
        return True

    def dtc(self) -> Dtc:
        return Dtc(self.profile.spn, self.profile.fmi, self.occurrences)
