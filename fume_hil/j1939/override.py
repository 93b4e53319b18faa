"""Commands a bench sends to the engine and its dynamometer: TSC1 (PGN 0) and an absorber load-torque command.

TSC1 follows the project's DBC layout: override control mode (bits 0-1), requested speed control
conditions (2-3), override priority (4-5), requested speed (bytes 1-2, 0.125 rpm/bit), requested torque
(byte 3, 1 %/bit from -125 %), transmission rate and control purpose (byte 4), fractional torque
(byte 5), message counter and checksum (byte 7). The checksum is sent as not available (0xF): the
project has no public statement of its algorithm to build from.

The load-torque command is this project's own proprietary-A layout (the PGN is the sender's choice,
PDU1, so PS names the absorber): bytes 0-1 absorber torque, 1 N·m/bit from -32000 N·m; byte 2 bits 0-1
the absorber mode (00 released, 01 torque control); byte 7 bits 0-3 a message counter. Unused bits are 1.
"""

from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple

from fume_hil.j1939.ids import PDU2_MIN_PF

PGN_TSC1 = 0x0000
DEFAULT_LOAD_PGN = 0xEF00  # proprietary A
TSC1_PERIOD_S = 0.010  # J1939-71: 10 ms while an override is active
COUNTER_MODULO = 8  # TSC1's counter runs 0..7
LOAD_OFFSET_NM = -32000.0


class OverrideMode(IntEnum):
    DISABLED = 0
    SPEED = 1
    TORQUE = 2
    SPEED_TORQUE_LIMIT = 3


class Tsc1(NamedTuple):
    mode: OverrideMode
    speed_rpm: float | None  # None: not available
    torque_pct: float | None
    counter: int
    priority: int = 3  # override control mode priority: 3 is the lowest


class LoadCommand(NamedTuple):
    enabled: bool
    torque_nm: float
    counter: int


def encode_tsc1(command: Tsc1) -> bytes:
    speed = 0xFFFF if command.speed_rpm is None else min(max(round(command.speed_rpm / 0.125), 0), 0xFAFF)
    torque = 0xFF if command.torque_pct is None else min(max(round(command.torque_pct + 125), 0), 250)
    # Speed control conditions 0b11 (not available), priority, mode.
    first = (command.priority & 3) << 4 | 0b11 << 2 | int(command.mode)
    counter = command.counter % COUNTER_MODULO
    return bytes([first, speed & 0xFF, speed >> 8, torque, 0xFF, 0xFF, 0xFF, 0xF0 | counter])


def decode_tsc1(data: bytes) -> Tsc1 | None:
    """None for a frame that is not 8 bytes; not-available fields come back as None."""
    if len(data) != 8:
        return None
    speed = data[1] | data[2] << 8
    return Tsc1(
        OverrideMode(data[0] & 3),
        None if speed > 0xFAFF else speed * 0.125,
        None if data[3] > 250 else data[3] - 125.0,
        data[7] & 0x0F,
        (data[0] >> 4) & 3,
    )


def encode_load(command: LoadCommand) -> bytes:
    raw = min(max(round(command.torque_nm - LOAD_OFFSET_NM), 0), 0xFAFF)
    mode = 0b01 if command.enabled else 0b00
    return bytes([raw & 0xFF, raw >> 8, 0xFC | mode, 0xFF, 0xFF, 0xFF, 0xFF, 0xF0 | (command.counter & 0x0F)])


def decode_load(data: bytes) -> LoadCommand | None:
    """None for a frame that is not 8 bytes or carries no valid torque."""
    if len(data) != 8:
        return None
    raw = data[0] | data[1] << 8
    if raw > 0xFAFF:
        return None
    return LoadCommand((data[2] & 3) == 0b01, raw + LOAD_OFFSET_NM, data[7] & 0x0F)


def check_load_pgn(pgn: int) -> None:
    """The load command goes to one absorber, so it needs a destination-specific (PDU1) PGN."""
    if not 0 <= pgn <= 0x3FFFF or ((pgn >> 8) & 0xFF) >= PDU2_MIN_PF or pgn & 0xFF:
        raise ValueError(f"{pgn:#x} is not a PDU1 PGN (PF below 0xF0, PS 0)")
