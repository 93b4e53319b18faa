"""Exact bit length of a classical CAN 2.0B data frame on the wire, with CRC-15 and bit stuffing.

Bus load is bits on the wire over bit rate, and J1939 payloads (full of 0xFF and 0x00 not-available
bytes) stuff heavier than random data, so the emulator counts the real bits of every frame.
"""

from __future__ import annotations

from functools import lru_cache

CRC15_POLY = 0x4599  # x^15 + x^14 + x^10 + x^8 + x^7 + x^4 + x^3 + 1
TRAILER_BITS = 13  # CRC delimiter, ACK slot, ACK delimiter, 7 EOF, 3 intermission: never stuffed


def _crc15(bits: str) -> int:
    crc = 0
    for bit in bits:
        feedback = (crc >> 14) ^ (bit == "1")
        crc = (crc << 1) & 0x7FFF
        if feedback:
            crc ^= CRC15_POLY
    return crc


def _stuff_bits(bits: str) -> int:
    """Stuff bits a transmitter inserts: after five equal bits, one of the opposite level, which
    itself counts towards the next run."""
    inserted = 0
    run_level, run_length = "", 0
    for bit in bits:
        if bit == run_level:
            run_length += 1
        else:
            run_level, run_length = bit, 1
        if run_length == 5:
            inserted += 1
            run_level = "1" if bit == "0" else "0"
            run_length = 1
    return inserted


@lru_cache(maxsize=16384)
def extended_frame_bits(arbitration_id: int, data: bytes) -> int:
    """Bits on the wire, SOF to intermission, of an extended-identifier data frame."""
    dlc = len(data)
    head = (
        "0"  # SOF
        + format(arbitration_id >> 18, "011b")  # base identifier
        + "11"  # SRR, IDE (recessive)
        + format(arbitration_id & 0x3FFFF, "018b")  # identifier extension
        + "000"  # RTR, r1, r0
        + format(dlc, "04b")
        + (format(int.from_bytes(data, "big"), f"0{8 * dlc}b") if dlc else "")
    )
    stuffed_region = head + format(_crc15(head), "015b")
    return len(stuffed_region) + _stuff_bits(stuffed_region) + TRAILER_BITS


def frames_per_second_at_load(bitrate: int, load: float, bits_per_frame: float) -> float:
    return bitrate * load / bits_per_frame
