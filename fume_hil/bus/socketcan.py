"""SocketCAN (``socketcan:vcan0``, ``socketcan:can0``): the transport of a Linux kernel with CAN support."""

from __future__ import annotations

import os
import socket

import can

from fume_hil.bus import BusSpec, Transport, register


def _parse(rest: str) -> BusSpec:
    channel = rest or "vcan0"
    if not channel.isprintable() or "/" in channel:
        raise ValueError(f"bad interface name {channel!r}")
    return BusSpec("socketcan", channel)


def _available() -> bool:
    return hasattr(socket, "AF_CAN") and os.path.exists("/sys/class/net/vcan0")


def _open(spec: BusSpec) -> can.BusABC:
    # J1939 is classical CAN only (J1939-11/-14/-15), so FD stays off.
    return can.Bus(interface="socketcan", channel=spec.channel, fd=False)


register(Transport("socketcan", _parse, _open, _available))
