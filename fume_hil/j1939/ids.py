"""The 29-bit J1939 identifier: priority, EDP, DP, PF, PS (destination or group extension), SA."""

from __future__ import annotations

from typing import NamedTuple

GLOBAL_ADDRESS = 0xFF
NULL_ADDRESS = 0xFE
PDU2_MIN_PF = 240

PGN_REQUEST = 0xEA00
PGN_TP_DT = 0xEB00
PGN_TP_CM = 0xEC00
PGN_ADDRESS_CLAIMED = 0xEE00
PGN_DM1 = 0xFECA


class FrameId(NamedTuple):
    priority: int
    pgn: int
    source: int
    destination: int  # GLOBAL_ADDRESS for PDU2 groups


def frame_id(pgn: int, source: int, priority: int = 6, destination: int = GLOBAL_ADDRESS) -> int:
    """Build the identifier; for PDU1 groups the destination goes into PS."""
    if not 0 <= priority <= 7:
        raise ValueError(f"priority {priority} is outside 0..7")
    pf = (pgn >> 8) & 0xFF
    if pf < PDU2_MIN_PF:
        pgn = (pgn & 0x3FF00) | (destination & 0xFF)
    return (priority << 26) | ((pgn & 0x3FFFF) << 8) | (source & 0xFF)


def pgn_of(arbitration_id: int) -> int:
    """The PGN of an identifier: PS belongs to it only for PDU2 (PF >= 240)."""
    pgn = (arbitration_id >> 8) & 0x3FFFF
    if ((pgn >> 8) & 0xFF) < PDU2_MIN_PF:
        pgn &= 0x3FF00
    return pgn


def split_id(arbitration_id: int) -> FrameId:
    pgn = pgn_of(arbitration_id)
    pf = (pgn >> 8) & 0xFF
    destination = (arbitration_id >> 8) & 0xFF if pf < PDU2_MIN_PF else GLOBAL_ADDRESS
    return FrameId((arbitration_id >> 26) & 0x7, pgn, arbitration_id & 0xFF, destination)
