"""Address claiming (J1939-81): claim, defend, move (if arbitrary-address capable) or give up.

A pure state machine: ``start(now)`` and ``on_frame(arbitration_id, data, now)`` return the frames to
send as ``(arbitration_id, data)``. Arbitration compares the 64-bit NAME values: the lower one wins.
"""

from __future__ import annotations

from fume_hil.j1939.ids import GLOBAL_ADDRESS, NULL_ADDRESS, PGN_ADDRESS_CLAIMED, frame_id, pgn_of
from fume_hil.j1939.name import Name
from fume_hil.j1939.request import parse_request

CLAIM_PRIORITY = 6
CONTENTION_WAIT_S = 0.250  # an address from the arbitrary range is usable after this long uncontested
ARBITRARY_RANGE = range(128, 248)
MAX_CLAIMABLE = 253


def usable_immediately(address: int) -> bool:
    """0-127 and 248-253 are preferred/non-arbitrary and used at once (as can-j1939 does)."""
    return address < ARBITRARY_RANGE.start or ARBITRARY_RANGE.stop <= address <= MAX_CLAIMABLE


class AddressClaimer:
    """One controller application's claim. ``address`` is None before ``start`` and after losing."""

    def __init__(self, name: Name, preferred_address: int) -> None:
        if not 0 <= preferred_address <= MAX_CLAIMABLE:
            raise ValueError(f"preferred address {preferred_address} is outside 0..{MAX_CLAIMABLE}")
        self.name = name
        self.preferred_address = preferred_address
        self.address: int | None = None
        self.cannot_claim = False
        self.table: dict[int, int] = {}  # address -> NAME value of every other claimant seen
        self._claimed_at = 0.0

    def start(self, now: float) -> list[tuple[int, bytes]]:
        return self._claim(self.preferred_address, now)

    def can_transmit(self, now: float) -> bool:
        if self.address is None:
            return False
        return usable_immediately(self.address) or now - self._claimed_at >= CONTENTION_WAIT_S

    def on_frame(self, arbitration_id: int, data: bytes, now: float) -> list[tuple[int, bytes]]:
        request = parse_request(arbitration_id, data)
        if request is not None:
            return self._on_request(request.destination, request.pgn)
        if pgn_of(arbitration_id) != PGN_ADDRESS_CLAIMED or len(data) != 8:
            return []
        source = arbitration_id & 0xFF
        other = int.from_bytes(data, "little")
        ours = self.name.value
        if source == NULL_ADDRESS or other == ours:
            return []  # someone else's Cannot Claim, or our own claim echoed back
        # A NAME lives at one address: a claim elsewhere means it moved.
        self.table = {a: n for a, n in self.table.items() if n != other}
        if source != self.address:
            self.table[source] = other
            return []
        if ours < other:
            return self._claim_frames(self.address)  # we win: defend
        self.table[source] = other
        if not self.name.arbitrary_address_capable:
            return self._give_up()
        free = next((a for a in ARBITRARY_RANGE if a not in self.table), None)
        return self._give_up() if free is None else self._claim(free, now)

    def _on_request(self, destination: int, pgn: int) -> list[tuple[int, bytes]]:
        if pgn != PGN_ADDRESS_CLAIMED:
            return []
        if self.cannot_claim:
            # Only a global request reaches a node without an address.
            return self._claim_frames(NULL_ADDRESS) if destination == GLOBAL_ADDRESS else []
        if self.address is None or destination not in (GLOBAL_ADDRESS, self.address):
            return []
        return self._claim_frames(self.address)

    def _claim(self, address: int, now: float) -> list[tuple[int, bytes]]:
        self.address = address
        self.cannot_claim = False
        self._claimed_at = now
        return self._claim_frames(address)

    def _give_up(self) -> list[tuple[int, bytes]]:
        self.address = None
        self.cannot_claim = True
        return self._claim_frames(NULL_ADDRESS)

    def _claim_frames(self, source: int) -> list[tuple[int, bytes]]:
        return [(frame_id(PGN_ADDRESS_CLAIMED, source, CLAIM_PRIORITY, GLOBAL_ADDRESS), self.name.to_bytes())]
