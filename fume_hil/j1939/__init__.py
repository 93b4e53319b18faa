"""SAE J1939 data-link pieces both sides of the bus need: identifiers, not-available values, transport."""

from fume_hil.j1939.ids import (
    GLOBAL_ADDRESS,
    NULL_ADDRESS,
    FrameId,
    frame_id,
    pgn_of,
    split_id,
)
from fume_hil.j1939.raw import raw_is_valid

__all__ = [
    "GLOBAL_ADDRESS",
    "NULL_ADDRESS",
    "FrameId",
    "frame_id",
    "pgn_of",
    "raw_is_valid",
    "split_id",
]
