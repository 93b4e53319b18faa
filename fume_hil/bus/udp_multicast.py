"""udp_multicast (``udp_multicast[:group[:port]]``): python-can's CAN over IP multicast, for kernels
without CAN support.

The sockets are pinned to the loopback interface: every node of a bench on one machine sees every
frame and nothing leaves the host. There is no arbitration, ordering guarantee or rate limit.
"""

from __future__ import annotations

import ipaddress
import os
import socket
import struct
import threading
import time
from collections import Counter
from pathlib import Path

import can

from fume_hil.bus import BusSpec, Transport, register

DEFAULT_GROUP = "239.74.163.2"
DEFAULT_PORT = 43113
_LOOPBACK = socket.inet_aton("127.0.0.1")


def _parse(rest: str) -> BusSpec:
    group, _, port_text = rest.partition(":")
    group = group or DEFAULT_GROUP
    try:
        address = ipaddress.IPv4Address(group)
    except ValueError:
        raise ValueError(f"group {group!r} is not an IPv4 address") from None
    if not address.is_multicast:
        raise ValueError(f"group {group} is not a multicast address (224.0.0.0/4)")
    try:
        port = int(port_text) if port_text else DEFAULT_PORT
    except ValueError:
        raise ValueError(f"port {port_text!r} is not a number") from None
    if not 1 <= port <= 65535:
        raise ValueError(f"port {port} is outside 1..65535")
    return BusSpec("udp_multicast", group, {"port": port})


def _open(spec: BusSpec) -> can.BusABC:
    from can.interfaces.udp_multicast import UdpMulticastBus

    class LoopbackUdpMulticastBus(UdpMulticastBus):
        """Does not hand a node its own frames back, as a CAN controller (and SocketCAN) would not.

        Multicast loop delivers every datagram to every member, the sender included, in the order
        sent; frames this bus sent are recognised by content and dropped on the way in.
        """

        def __init__(self) -> None:
            super().__init__(channel=spec.channel, port=spec.options["port"], hop_limit=1, fd=False)
            self._own: Counter[tuple[int, bytes]] = Counter()
            self._own_lock = threading.Lock()

        def send(self, msg: can.Message, timeout: float | None = None) -> None:
            key = (msg.arbitration_id, bytes(msg.data))
            with self._own_lock:
                self._own[key] += 1
            super().send(msg, timeout)

        def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
            deadline = None if timeout is None else time.monotonic() + timeout
            while True:
                remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
                msg, filtered = super()._recv_internal(remaining)
                if msg is None:
                    return msg, filtered
                key = (msg.arbitration_id, bytes(msg.data))
                with self._own_lock:
                    if self._own[key] <= 0:
                        return msg, filtered
                    self._own[key] -= 1
                    if not self._own[key]:
                        del self._own[key]

    bus = LoopbackUdpMulticastBus()
    _pin_to_loopback(bus._multicast._socket, spec.channel)
    return bus


def _pin_to_loopback(sock: socket.socket, group: str) -> None:
    # python-can joins the group on the default-route interface; move membership and sending to lo.
    membership_any = socket.inet_aton(group) + struct.pack("@I", socket.INADDR_ANY)
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_DROP_MEMBERSHIP, membership_any)
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, socket.inet_aton(group) + _LOOPBACK)
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, _LOOPBACK)
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
    # A deep receive buffer absorbs bursts (BAM, start-up) while the reader is busy.
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 * 1024 * 1024)


def _dropped(bus: can.BusABC) -> int | None:
    """The kernel's drop count for the bus's socket (a full receive buffer), from /proc/net/udp."""
    inode = os.fstat(bus._multicast._socket.fileno()).st_ino
    try:
        lines = Path("/proc/net/udp").read_text().splitlines()[1:]
    except OSError:
        return None
    for line in lines:
        fields = line.split()
        if len(fields) >= 13 and fields[9] == str(inode):
            return int(fields[12])  # "drops", the last column
    return None


register(Transport("udp_multicast", _parse, _open, lambda: True, _dropped))
