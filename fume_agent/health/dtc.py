"""Active trouble codes from DM1 (PGN 65226): per source address, the DTC list, lamps and occurrence counts.

Each ECU sends its DM1 every second and on a change, as one frame for up to one DTC and by BAM for
more: every DM1 is that ECU's whole active list, so a code missing from the next one has cleared. A
DM1 is read as far as its length goes (a DTC cut off by it is not available); one that breaks the
rules (a legacy conversion method) is counted and otherwise ignored (the previous list stands).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

from fume_hil.j1939.dm1 import Lamps, decode_dm1

LAMP_NAMES = ("mil", "red_stop", "amber_warning", "protect")


@dataclass(frozen=True)
class ActiveDtc:
    source: int
    spn: int
    fmi: int
    occurrence: int
    since_s: float  # when it was first seen active this time

    @property
    def name(self) -> str:
        return f"dtc/{self.source:02x}/{self.spn}.{self.fmi}"


@dataclass(frozen=True)
class DtcChange:
    dtc: ActiveDtc
    active: bool  # False: it cleared at this DM1
    lamps: Lamps


class DtcTracker:
    def __init__(self) -> None:
        self.active: dict[tuple[int, int, int], ActiveDtc] = {}
        self.lamps: dict[int, Lamps] = {}
        self.counters: Counter[str] = Counter()

    def on_dm1(self, source: int, timestamp: float, data: bytes) -> list[DtcChange]:
        """The changes this DM1 brings: codes that became active, changed count, or cleared."""
        self.counters["dm1"] += 1
        if len(data) < 2:  # not even the lamps: nothing said, the list stands
            self.counters["dm1_without_lamps"] += 1
            return []
        try:
            # A DM1 of any length: a DTC the length cuts off is not available, not an error.
            lamps, dtcs = decode_dm1(data[: 2 + (len(data) - 2) // 4 * 4])
        except ValueError:
            self.counters["dm1_malformed"] += 1
            return []
        self.lamps[source] = lamps
        changes = []
        now = {(source, d.spn, d.fmi): d for d in dtcs}
        for key, dtc in now.items():
            before = self.active.get(key)
            if before is not None and before.occurrence == dtc.occurrence:
                continue
            since = timestamp if before is None else before.since_s
            active = ActiveDtc(source, dtc.spn, dtc.fmi, dtc.occurrence, since)
            self.active[key] = active
            changes.append(DtcChange(active, True, lamps))
        for key in [key for key in self.active if key[0] == source and key not in now]:
            changes.append(DtcChange(self.active.pop(key), False, lamps))
        return changes

    def lit(self) -> dict[str, bool]:
        """Each lamp: on (steady or flashing) in any ECU's latest DM1."""
        return {name: any(getattr(lamps, name) == 1 for lamps in self.lamps.values()) for name in LAMP_NAMES}
