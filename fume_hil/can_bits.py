"""Exact bit length of a classical CAN 2.0B data frame on the wire, with CRC-15 and bit stuffing.

Bus load is bits on the wire over bit rate, and J1939 payloads (full of 0xFF and 0x00 not-available
bytes) stuff heavier than random data, so the emulator counts the real bits of every frame.
"""

from __future__ import annotations

import re
from functools import lru_cache

CRC15_POLY = 0x4599  # x^15 + x^14 + x^10 + x^8 + x^7 + x^4 + x^3 + 1
TRAILER_BITS = 13  # CRC delimiter, ACK slot, ACK delimiter, 7 EOF, 3 intermission: never stuffed


def _crc15_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 7
        for _ in range(8):
            crc = ((crc << 1) ^ CRC15_POLY) if crc & 0x4000 else crc << 1
            crc &= 0x7FFF
        table.append(crc)
    return tuple(table)


_CRC15_TABLE = _crc15_table()


def _crc15(bits: str) -> int:
    """CAN's CRC-15 of a bit string: the leading bits one at a time, then a byte at a time by table."""
    head = len(bits) % 8
    crc = 0
    for bit in bits[:head]:
        crc = ((crc << 1) ^ CRC15_POLY if ((crc >> 14) ^ (bit == "1")) else crc << 1) & 0x7FFF
    body = int(bits[head:], 2) if len(bits) > head else 0
    for byte in body.to_bytes((len(bits) - head) // 8, "big") if len(bits) > head else b"":
        crc = ((crc << 8) & 0x7FFF) ^ _CRC15_TABLE[((crc >> 7) ^ byte) & 0xFF]
    return crc


_RUNS = re.compile("0+|1+")


def _stuff_bits(bits: str) -> int:
    """Stuff bits a transmitter inserts: after five equal bits, one of the opposite level.

    Worked run by run: a run of E equal bits takes E // 5 stuff bits, and when E is a multiple of
    five the last stuff bit has the next run's level, so it counts as that run's first bit.
    """
    inserted = 0
    carry = 0
    for run in _RUNS.findall(bits):
        effective = len(run) + carry
        inserted += effective // 5
        carry = 1 if effective % 5 == 0 else 0
    return inserted


def _header_bits(arbitration_id: int, dlc: int) -> str:
    return (
        "0"  # SOF
        + format(arbitration_id >> 18, "011b")  # base identifier
        + "11"  # SRR, IDE (recessive)
        + format(arbitration_id & 0x3FFFF, "018b")  # identifier extension
        + "000"  # RTR, r1, r0
        + format(dlc, "04b")
    )


def reference_frame_bits(arbitration_id: int, data: bytes) -> int:
    """The definition, bit string by bit string; ``extended_frame_bits`` must agree (tested)."""
    head = _header_bits(arbitration_id, len(data)) + "".join(format(byte, "08b") for byte in data)
    stuffed_region = head + format(_crc15(head), "015b")
    return len(stuffed_region) + _stuff_bits(stuffed_region) + TRAILER_BITS


# --- the same count a byte at a time ---------------------------------------------------------------
# The transmitter's stuffing state is (level of the last bit sent, length of its run, 1..4): a run
# of five is broken at once. Tables map (state, byte) to (next state, stuff bits inserted), so the
# data field costs one lookup per byte; the header, fixed per identifier and length, is cached.

_STATES = [(level, run) for level in (0, 1) for run in range(1, 5)]
_STATE_INDEX = {state: index for index, state in enumerate(_STATES)}


def _advance(state: tuple[int, int], bits: str) -> tuple[tuple[int, int], int]:
    level, run = state
    inserted = 0
    for char in bits:
        bit = char == "1"
        run = run + 1 if bit == level else 1
        level = bit
        if run == 5:
            inserted += 1
            level, run = (not bit), 1
    return (int(level), run), inserted


def _stuff_table(width: int) -> list[list[tuple[int, int]]]:
    return [
        [
            (_STATE_INDEX[next_state], inserted)
            for next_state, inserted in (
                _advance(state, format(value, f"0{width}b")) for value in range(1 << width)
            )
        ]
        for state in _STATES
    ]


_STUFF_8 = _stuff_table(8)
_STUFF_7 = _stuff_table(7)


@lru_cache(maxsize=4096)
def _header_state(arbitration_id: int, dlc: int) -> tuple[int, int, int]:
    """(CRC register, stuffing state index, stuff bits) after the header of this identifier and length."""
    head = _header_bits(arbitration_id, dlc)
    # SOF is dominant after an idle (recessive) bus, so it opens a run of its own.
    (state, inserted) = _advance((1, 1), head)
    return _crc15(head), _STATE_INDEX[state], inserted


@lru_cache(maxsize=16384)
def extended_frame_bits(arbitration_id: int, data: bytes) -> int:
    """Bits on the wire, SOF to intermission, of an extended-identifier data frame."""
    crc, state, inserted = _header_state(arbitration_id, len(data))
    stuff8 = _STUFF_8
    for byte in data:
        crc = ((crc << 8) & 0x7FFF) ^ _CRC15_TABLE[((crc >> 7) ^ byte) & 0xFF]
        state, extra = stuff8[state][byte]
        inserted += extra
    state, extra = _STUFF_7[state][crc >> 8]  # the CRC's 15 bits: 7, then 8
    inserted += extra
    inserted += _STUFF_8[state][crc & 0xFF][1]
    return 54 + 8 * len(data) + inserted + TRAILER_BITS
