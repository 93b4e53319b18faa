"""DM1 (PGN 65226, active diagnostic trouble codes): lamp bytes plus 4-byte DTCs (J1939-73).

The encoder always produces conformant lengths: 8 bytes for zero or one DTC (padded with 0xFF), and
2 + 4n bytes for n >= 2, which the caller sends with BAM. The decoder also accepts the short 2- and
6-byte frames can-j1939 sends.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

from fume_hil.j1939.transport import MAX_SIZE

NO_FLASH = 0b11  # flash bits 11: no flash (or not available)
SPN_MAX = 0x7FFFF
FMI_MAX = 31
OCCURRENCE_MAX = 0x7F  # 0x7F also means "count not available"
MAX_DTCS = (MAX_SIZE - 2) // 4  # what fits in one transport message
_NA_DTC = (SPN_MAX, FMI_MAX)  # SPN 0x7FFFF with FMI 31 is the "not available" DTC


@dataclass(frozen=True)
class Lamps:
    """Byte 1 (lamp status) and byte 2 (flash), each lamp 2 bits: 00 off, 01 on, 10 error, 11 n/a.

    Flash: 00 slow (1 Hz), 01 fast (2 Hz), 11 none. "Lamp on, steady" is lamp 01 with flash 11.
    """

    mil: int = 0
    red_stop: int = 0
    amber_warning: int = 0
    protect: int = 0
    mil_flash: int = NO_FLASH
    red_stop_flash: int = NO_FLASH
    amber_warning_flash: int = NO_FLASH
    protect_flash: int = NO_FLASH

    def __post_init__(self) -> None:
        for f in fields(self):
            if not 0 <= getattr(self, f.name) <= 3:
                raise ValueError(f"lamp field {f.name}={getattr(self, f.name)} is not a 2-bit value")

    def to_bytes(self) -> bytes:
        # Both bytes share the bit order: MIL in bits 8-7, red stop 6-5, amber 4-3, protect 2-1.
        status = self.mil << 6 | self.red_stop << 4 | self.amber_warning << 2 | self.protect
        flash = (
            self.mil_flash << 6
            | self.red_stop_flash << 4
            | self.amber_warning_flash << 2
            | self.protect_flash
        )
        return bytes([status, flash])

    @classmethod
    def from_bytes(cls, status: int, flash: int) -> Lamps:
        return cls(
            (status >> 6) & 3,
            (status >> 4) & 3,
            (status >> 2) & 3,
            status & 3,
            (flash >> 6) & 3,
            (flash >> 4) & 3,
            (flash >> 2) & 3,
            flash & 3,
        )


@dataclass(frozen=True)
class Dtc:
    """One trouble code; the conversion method bit is always 0 (the current, Intel-order SPN layout)."""

    spn: int
    fmi: int
    occurrence: int = 1

    def __post_init__(self) -> None:
        if not 0 <= self.spn <= SPN_MAX:
            raise ValueError(f"SPN {self.spn} is outside 0..{SPN_MAX}")
        if not 0 <= self.fmi <= FMI_MAX:
            raise ValueError(f"FMI {self.fmi} is outside 0..{FMI_MAX}")
        if not 0 <= self.occurrence <= OCCURRENCE_MAX:
            raise ValueError(f"occurrence count {self.occurrence} is outside 0..{OCCURRENCE_MAX}")

    def to_bytes(self) -> bytes:
        # SPN bits 18..16 sit above the FMI in byte 3; byte 4 is CM (0) << 7 | OC.
        return bytes(
            [self.spn & 0xFF, (self.spn >> 8) & 0xFF, (self.spn >> 16) << 5 | self.fmi, self.occurrence]
        )


def encode_dm1(lamps: Lamps, dtcs: Sequence[Dtc]) -> bytes:
    """8 bytes for 0 or 1 DTC (zero DTC is the all-zero filler), 2 + 4n bytes for n >= 2."""
    if len(dtcs) > MAX_DTCS:
        raise ValueError(f"{len(dtcs)} DTCs do not fit one transport message (at most {MAX_DTCS})")
    head = lamps.to_bytes()
    if not dtcs:
        return head + bytes(4) + b"\xff\xff"
    body = b"".join(dtc.to_bytes() for dtc in dtcs)
    return head + body + (b"\xff\xff" if len(dtcs) == 1 else b"")


def decode_dm1(data: bytes) -> tuple[Lamps, list[Dtc]]:
    """Lamps and the active DTCs, skipping the 0/0/0 "no DTC" filler and the n/a DTC (0x7FFFF/31).

    Trailing bytes that do not make a whole DTC must be 0xFF padding (that is how the 8-byte
    single-DTC frame ends); anything else there means a truncated DTC and raises ValueError, as
    does a frame shorter than the two lamp bytes or a DTC using a legacy conversion method.
    """
    if len(data) < 2:
        raise ValueError(f"DM1 of {len(data)} bytes has no lamp status")
    whole = 2 + (len(data) - 2) // 4 * 4
    if any(b != 0xFF for b in data[whole:]):
        raise ValueError(f"DM1 of {len(data)} bytes ends in a truncated DTC: {data[whole:].hex(' ')}")
    dtcs: list[Dtc] = []
    for i in range(2, whole, 4):
        b0, b1, b2, b3 = data[i : i + 4]
        spn = b0 | b1 << 8 | (b2 >> 5) << 16
        fmi = b2 & 0x1F
        if (spn, fmi) == _NA_DTC or not any((b0, b1, b2, b3)):
            continue
        if b3 & 0x80:
            raise ValueError(
                f"DTC at byte {i + 1} uses a legacy conversion method (CM=1); only CM=0 is decoded"
            )
        dtcs.append(Dtc(spn, fmi, b3 & 0x7F))
    return Lamps.from_bytes(data[0], data[1]), dtcs
