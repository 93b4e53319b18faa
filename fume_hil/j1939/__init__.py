"""SAE J1939 data-link pieces both sides of the bus need: identifiers, not-available values, transport,
DM1, NAME and address claiming, requests."""

from fume_hil.j1939.claim import AddressClaimer
from fume_hil.j1939.dm1 import Dtc, Lamps, decode_dm1, encode_dm1
from fume_hil.j1939.ids import (
    GLOBAL_ADDRESS,
    NULL_ADDRESS,
    FrameId,
    frame_id,
    pgn_of,
    split_id,
)
from fume_hil.j1939.name import Name
from fume_hil.j1939.raw import raw_is_valid
from fume_hil.j1939.request import ack_frame, parse_request, request_frame
from fume_hil.j1939.transport import (
    AbortReason,
    BamReceiver,
    Reassembled,
    RtsCtsReceiver,
    RtsCtsSender,
    SessionState,
    TimedFrame,
    TransportManager,
    bam_frames,
)

__all__ = [
    "GLOBAL_ADDRESS",
    "NULL_ADDRESS",
    "AbortReason",
    "AddressClaimer",
    "BamReceiver",
    "Dtc",
    "FrameId",
    "Lamps",
    "Name",
    "Reassembled",
    "RtsCtsReceiver",
    "RtsCtsSender",
    "SessionState",
    "TimedFrame",
    "TransportManager",
    "ack_frame",
    "bam_frames",
    "decode_dm1",
    "encode_dm1",
    "frame_id",
    "parse_request",
    "pgn_of",
    "raw_is_valid",
    "request_frame",
    "split_id",
]
