"""Which sender of a group the consumers hear, parameter by parameter (J1939 as a real truck has it).

On a real bus one group often comes from several ECUs with different content (real-tractor-bus.md: the
cab's CCVS1 without wheel speed, the engine's EBC1 all not available). For each parameter the
consumers read, the sender is chosen by

- availability: a sender whose latest value is not available never shadows one that has it;
- function: a sender whose function (its NAME's, else its preferred address's) is the group's own
  (EXPECTED_FUNCTION: the engine for EEC1, the brakes for EBC1 ...) comes before one that is not;
- incumbency: among equals the chosen one stays until it is lost (silent for LOST_PERIODS of its own
  period, at least LOST_MIN_S) or its value goes unavailable while another's is there; first heard
  wins a tie.

Consumers take whole ``Decoded`` groups, so each group reaches them at one sender's cadence, the lead's
(the sender most of its parameters are chosen from): a parameter chosen from another sender carries that
sender's latest value, never a ``None`` put there because another sender was chosen. Frames of the other
senders only keep their latest values. No choice is suspicious: several senders is normal traffic.
"""

from __future__ import annotations

from fume_agent.address_book import (
    BRAKES,
    DRIVELINE_RETARDER,
    ENGINE,
    ENGINE_RETARDER,
    TRANSMISSION,
    AddressBook,
)
from fume_agent.decoder import Decoded

LOST_PERIODS = 3.0
LOST_MIN_S = 0.1
LOST_UNKNOWN_S = 10.0  # heard once: its period is not known yet (EC1 comes every 5 s)

EXPECTED_FUNCTION: dict[str, frozenset[int]] = {
    **dict.fromkeys(
        ("EEC1", "EEC2", "EEC3", "EC1", "LFE1", "ET1", "EFL_P1", "HOURS", "LFC1", "CCVS1"),
        frozenset({ENGINE}),
    ),
    **dict.fromkeys(("ETC1", "ETC2"), frozenset({TRANSMISSION})),
    **dict.fromkeys(("EBC1", "EBC2", "VDC2"), frozenset({BRAKES})),
    "ERC1": frozenset({ENGINE_RETARDER, DRIVELINE_RETARDER}),
}


class _Sender:
    __slots__ = ("count", "first_t", "group", "heard", "last_t", "merge", "rank", "source", "values", "watch")

    def __init__(self, group: _Group, source: int, rank: int, heard: int, t: float) -> None:
        self.group = group
        self.source = source
        self.rank = rank  # 0: the group's own function, 1: another or unknown
        self.heard = heard  # the order senders were first heard in, for ties
        self.first_t = self.last_t = t
        self.count = 0
        self.values: dict[str, float | None] = {}
        # As the lead: the parameters chosen from it that another sender could take over (empty: not the
        # lead, or the only sender), and the (parameter, sender) pairs chosen from others. ``merge`` None:
        # not the lead, its frames are not delivered.
        self.watch: tuple[str, ...] = ()
        self.merge: tuple[tuple[str, _Sender], ...] | None = None

    def lost(self, t: float) -> bool:
        if self.count < 2:
            return t - self.last_t > LOST_UNKNOWN_S
        period = (self.last_t - self.first_t) / (self.count - 1)
        return t - self.last_t > max(LOST_PERIODS * period, LOST_MIN_S)

    def order(self) -> tuple[int, int]:
        return self.rank, self.heard


class _Group:
    __slots__ = ("chosen", "lead", "name", "senders", "wanting")

    def __init__(self, name: str) -> None:
        self.name = name
        self.senders: list[_Sender] = []
        self.chosen: dict[str, _Sender | None] = {}
        self.lead: _Sender | None = None
        self.wanting = False  # some parameter has no sender with its value available


class SourceSelection:
    def __init__(self, book: AddressBook | None = None) -> None:
        self.book = book if book is not None else AddressBook()
        self._senders: dict[int, _Sender] = {}  # PGN << 8 | source address
        self._groups: dict[str, _Group] = {}
        self.switches = 0  # choices changed after the first (a sender lost or gone unavailable)

    def select(self, group: Decoded) -> Decoded | None:
        """The group as the consumers should hear it, or None when it is not the chosen senders' to tell."""
        sender = self._senders.get(group.pgn << 8 | group.source)
        if sender is None:
            sender = self._new_sender(group)
        t, values = group.timestamp, group.values
        sender.values, sender.last_t = values, t
        sender.count += 1
        state = sender.group
        merge = sender.merge
        if merge is None:  # not the lead: a reason to choose again only if it has what is missing
            lead = state.lead
            if (state.wanting and any(v is not None for v in values.values())) or (
                lead is not None and lead.lost(t)
            ):
                self._choose(state, t)
                merge = sender.merge
            if merge is None:
                return None
        for name in sender.watch:
            if values[name] is None:
                self._choose(state, t)
                if sender.merge is None:
                    return None
                merge = sender.merge
                break
        if not merge:
            return group
        merged = dict(values)
        stale = False
        for name, other in merge:
            if other.lost(t):  # its value is old: the lead's own stands, and the choice is made again
                stale = True
                continue
            value = other.values.get(name)
            if value is not None:
                merged[name] = value
        if stale:
            self._choose(state, t)
        return Decoded(group.name, group.pgn, group.source, t, merged)

    def _new_sender(self, group: Decoded) -> _Sender:
        state = self._groups.get(group.name)
        if state is None:
            state = self._groups[group.name] = _Group(group.name)
        function = self.book.function(group.source)
        expected = EXPECTED_FUNCTION.get(group.name, frozenset())
        rank = 0 if function in expected else 1
        sender = _Sender(state, group.source, rank, len(self._senders), group.timestamp)
        sender.values = group.values
        self._senders[group.pgn << 8 | group.source] = sender
        state.senders.append(sender)
        self._choose(state, group.timestamp)
        return sender

    def _choose(self, state: _Group, t: float) -> None:
        live = [s for s in state.senders if s.count == 0 or not s.lost(t)] or state.senders
        params = {name for s in state.senders for name in s.values}
        chosen: dict[str, _Sender | None] = {}
        for name in sorted(params):
            having = [s for s in live if s.values.get(name) is not None]
            incumbent = state.chosen.get(name)
            best = min(having, key=_Sender.order, default=None)
            if incumbent in having and best is not None and incumbent.rank <= best.rank:
                best = incumbent
            chosen[name] = best
        if state.chosen and chosen != state.chosen:
            self.switches += 1
        state.chosen = chosen
        state.wanting = any(s is None for s in chosen.values())
        tally: dict[int, int] = {}
        for s in chosen.values():
            if s is not None:
                tally[s.heard] = tally.get(s.heard, 0) + 1
        # The lead: the most parameters, then the group's function, then the one leading already.
        lead = min(
            live,
            key=lambda s: (-tally.get(s.heard, 0), s.rank, s is not state.lead, s.heard),
        )
        state.lead = lead
        several = len(state.senders) > 1
        for s in state.senders:
            s.merge, s.watch = None, ()
        lead.merge = tuple((name, s) for name, s in chosen.items() if s is not None and s is not lead)
        lead.watch = tuple(name for name, s in chosen.items() if s is lead) if several else ()

    def chosen(self) -> dict[str, dict[str, int | None]]:
        """Each group's parameters and the source address each is taken from (None: nobody has it)."""
        return {
            name: {p: None if s is None else s.source for p, s in state.chosen.items()}
            for name, state in sorted(self._groups.items())
        }

    def from_address(self, address: int) -> list[str]:
        """The ``GROUP.parameter`` taken from ``address``."""
        return [
            f"{name}.{p}"
            for name, state in sorted(self._groups.items())
            for p, s in state.chosen.items()
            if s is not None and s.source == address
        ]
