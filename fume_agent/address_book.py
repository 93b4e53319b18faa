"""Who holds which source address: the NAMEs heard claiming it (J1939-81), and what each sender is.

A sender's function is its NAME's function field (bits 40-47) once its claim was heard, else the one
the J1939 preferred-address table gives its address (j1939-facts.md §1, real-tractor-bus.md). When two
NAMEs claim one address, arbitration gives it to the lower NAME: that one holds it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

# NAME function codes (industry-group independent, j1939-facts.md).
ENGINE = 0
TRANSMISSION = 3
BRAKES = 9
ENGINE_RETARDER = 12
DRIVELINE_RETARDER = 13
CRUISE_CONTROL = 14
INSTRUMENT_CLUSTER = 19
BODY_CONTROLLER = 26

# Preferred addresses and the function of the ECU that takes them, where no claim was heard.
PREFERRED_FUNCTION: dict[int, int] = {
    0x00: ENGINE,
    0x03: TRANSMISSION,
    0x0B: BRAKES,
    0x0F: ENGINE_RETARDER,
    0x10: DRIVELINE_RETARDER,
    0x11: CRUISE_CONTROL,
    0x17: INSTRUMENT_CLUSTER,
    0x21: BODY_CONTROLLER,
    0x29: ENGINE_RETARDER,  # retarder, exhaust/engine #1
}


def name_function(name: int) -> int:
    return (name >> 40) & 0xFF


@dataclass
class AddressBook:
    claims: dict[int, set[int]] = field(default_factory=dict)  # address -> every NAME that claimed it

    def holder(self, address: int) -> int | None:
        """The NAME arbitration gives the address to (the lowest that claimed it), None if unclaimed."""
        names = self.claims.get(address)
        return min(names) if names else None

    def function(self, address: int) -> int | None:
        holder = self.holder(address)
        return PREFERRED_FUNCTION.get(address) if holder is None else name_function(holder)

    def claim(self, address: int, name: int) -> bool:
        """Records a claim; True when it is a NAME new to an address another NAME claims (a NAME
        claiming another address has moved: it no longer claims its old one)."""
        for other_address, names in self.claims.items():
            if other_address != address:
                names.discard(name)
        names = self.claims.setdefault(address, set())
        contest = name not in names and bool(names)
        names.add(name)
        return contest

    def give_up(self, name: int) -> list[int]:
        """A Cannot Claim from ``name``: the addresses it no longer claims."""
        lost = [address for address, names in self.claims.items() if name in names]
        for address in lost:
            self.claims[address].discard(name)
        return lost
