"""SocketCAN (``socketcan:vcan0``, ``socketcan:can0``): the transport of a Linux kernel with CAN support."""

from __future__ import annotations

import errno
import os
import socket
from pathlib import Path

import can

from fume_hil.bus import BusSpec, Transport, register
from fume_hil.errors import InputError


def _parse(rest: str) -> BusSpec:
    channel = rest or "vcan0"
    if not channel.isprintable() or "/" in channel:
        raise ValueError(f"bad interface name {channel!r}")
    return BusSpec("socketcan", channel)


def _available() -> bool:
    return hasattr(socket, "AF_CAN") and os.path.exists("/sys/class/net/vcan0")


def _open(spec: BusSpec) -> can.BusABC:
    try:
        # J1939 is classical CAN only (J1939-11/-14/-15), so FD stays off.
        return can.Bus(interface="socketcan", channel=spec.channel, fd=False)
    except OSError as err:
        where = f"bus spec {str(spec)!r}"
        if err.errno == errno.EAFNOSUPPORT:
            raise InputError(
                where, "this kernel has no SocketCAN (no AF_CAN): use udp_multicast, or a kernel with CAN"
            ) from None
        if err.errno == errno.ENODEV:
            raise InputError(
                where,
                f"no CAN interface {spec.channel!r} (for a virtual one: ip link add dev {spec.channel} type "
                f"vcan && ip link set up {spec.channel})",
            ) from None
        raise


# The interface's own counters of frames the kernel or the controller could not take in.
DROP_COUNTERS = ("rx_dropped", "rx_over_errors", "rx_fifo_errors")


def _dropped(bus: can.BusABC) -> int | None:
    folder = Path("/sys/class/net") / str(bus.channel) / "statistics"
    try:
        return sum(int((folder / name).read_text()) for name in DROP_COUNTERS)
    except (OSError, ValueError):
        return None


register(Transport("socketcan", _parse, _open, _available, _dropped))
