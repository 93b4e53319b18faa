"""Listen on a SocketCAN interface through the Linux kernel's own J1939 stack and log what it delivers.

``python -S tools/j1939_peer.py vcan0 OUT.jsonl [--duration S]`` binds a promiscuous ``CAN_J1939`` socket
(no name, no address: it claims nothing and sends nothing) and writes one JSON object per message the
kernel hands up: ``{"t", "pgn", "source", "destination", "source_name", "priority", "data"}``, with ``t``
the kernel's receive time, data in hex and ``source_name`` the NAME the kernel had tied to that address
from its claim (0 before one). Messages over 8 bytes arrive reassembled by the kernel's transport
protocol. Stops on SIGTERM/SIGINT or after ``--duration``. Standard library only, so that it starts
quickly under CPU emulation.
"""

from __future__ import annotations

import argparse
import json
import signal
import socket
import struct
import sys
import time

SOL_CAN_J1939 = 100 + socket.CAN_J1939  # SOL_CAN_BASE + CAN_J1939; Python does not export it
MAX_TP_MESSAGE = 1785  # the transport protocol's largest message (255 packets of 7 bytes)
POLL_S = 0.2
SO_TIMESTAMP = 29  # <asm-generic/socket.h> (also SCM_TIMESTAMP); Python does not export it
TIMEVAL = struct.Struct("@ll")  # struct timeval of SCM_TIMESTAMP


def open_peer(interface: str) -> socket.socket:
    peer = socket.socket(socket.AF_CAN, socket.SOCK_DGRAM, socket.CAN_J1939)
    peer.setsockopt(SOL_CAN_J1939, socket.SO_J1939_PROMISC, 1)
    peer.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMP, 1)  # the kernel's receive time, not ours
    peer.bind((interface, socket.J1939_NO_NAME, socket.J1939_NO_PGN, socket.J1939_NO_ADDR))
    peer.settimeout(POLL_S)
    return peer


def receive(peer: socket.socket) -> dict[str, object]:
    ancillary = socket.CMSG_SPACE(TIMEVAL.size) + socket.CMSG_SPACE(8) + 2 * socket.CMSG_SPACE(1)
    data, cmsgs, _, (_, name, pgn, source) = peer.recvmsg(MAX_TP_MESSAGE, ancillary)
    destination, priority, received = socket.J1939_NO_ADDR, None, time.time()
    for level, kind, value in cmsgs:
        if (level, kind) == (socket.SOL_SOCKET, SO_TIMESTAMP):
            seconds, microseconds = TIMEVAL.unpack(value)
            received = seconds + microseconds * 1e-6
        elif (level, kind) == (SOL_CAN_J1939, socket.SCM_J1939_DEST_ADDR):
            destination = value[0]
        elif (level, kind) == (SOL_CAN_J1939, socket.SCM_J1939_PRIO):
            priority = value[0]
    return {
        "t": received,
        "pgn": pgn,
        "source": source,
        "destination": destination,
        "source_name": name,
        "priority": priority,
        "data": data.hex(),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("interface")
    parser.add_argument("out", help="JSON Lines file to write")
    parser.add_argument("--duration", type=float, help="stop after this many seconds")
    args = parser.parse_args(argv)
    stopping = []
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stopping.append(True))
    deadline = time.monotonic() + args.duration if args.duration else float("inf")
    with open_peer(args.interface) as peer, open(args.out, "w") as out:
        print(f"j1939_peer: listening on {args.interface}", file=sys.stderr, flush=True)
        while not stopping and time.monotonic() < deadline:
            try:
                message = receive(peer)
            except TimeoutError:
                continue
            out.write(json.dumps(message) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
