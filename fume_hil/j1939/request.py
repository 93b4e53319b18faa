"""Request (PGN 59904) and Acknowledgement (PGN 59392) frames, J1939-21."""

from __future__ import annotations

from typing import NamedTuple

from fume_hil.j1939.ids import GLOBAL_ADDRESS, PGN_REQUEST, frame_id, split_id

PGN_ACKNOWLEDGEMENT = 0xE800
ACK = 0
NACK = 1
ACCESS_DENIED = 2
CANNOT_RESPOND = 3
REQUEST_PRIORITY = 6


class Request(NamedTuple):
    requester: int
    destination: int
    pgn: int


def request_frame(
    pgn: int, source: int, destination: int = GLOBAL_ADDRESS, priority: int = REQUEST_PRIORITY
) -> tuple[int, bytes]:
    """``18EA<DA><SA>`` with the requested PGN as 3 little-endian bytes."""
    if not 0 <= pgn <= 0x3FFFF:
        raise ValueError(f"PGN {pgn:#x} is outside 18 bits")
    return frame_id(PGN_REQUEST, source, priority, destination), pgn.to_bytes(3, "little")


def parse_request(arbitration_id: int, data: bytes) -> Request | None:
    """The request a frame carries, or None when it is not one.

    Longer data is accepted (some senders pad the 3 bytes to 8 with 0xFF); shorter is not a request.
    """
    fid = split_id(arbitration_id)
    if fid.pgn != PGN_REQUEST or len(data) < 3:
        return None
    return Request(fid.source, fid.destination, int.from_bytes(data[:3], "little"))


def ack_frame(
    control: int, pgn: int, source: int, requester: int, priority: int = REQUEST_PRIORITY
) -> tuple[int, bytes]:
    """ACKM to the global address naming the requester: control, group function, 2 x 0xFF, address, PGN.

    control: 0 ACK, 1 NACK, 2 access denied, 3 cannot respond.
    """
    if control not in (ACK, NACK, ACCESS_DENIED, CANNOT_RESPOND):
        raise ValueError(f"acknowledgement control byte {control} is not 0..3")
    data = bytes([control, 0xFF, 0xFF, 0xFF, requester]) + pgn.to_bytes(3, "little")
    return frame_id(PGN_ACKNOWLEDGEMENT, source, priority, GLOBAL_ADDRESS), data
