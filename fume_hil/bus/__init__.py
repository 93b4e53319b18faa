"""Open a python-can bus from one channel spec, whatever the transport.

A spec is ``<transport>[:<rest>]``: ``socketcan:vcan0``, ``udp_multicast:239.74.163.2:43113``,
``virtual:bench``. Each transport lives in its own module and registers itself here, the way
python-can finds its interfaces; nothing above this seam knows which transport it is on.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import can

from fume_hil.errors import InputError


@dataclass(frozen=True)
class BusSpec:
    transport: str
    channel: str
    options: dict[str, Any] = field(default_factory=dict)

    def __str__(self) -> str:
        return f"{self.transport}:{self.channel}"


def _no_counter(bus: can.BusABC) -> int | None:
    return None


@dataclass(frozen=True)
class Transport:
    """How one transport turns the rest of a spec into a bus; ``dropped``: the kernel's count of what it
    dropped on the way to that bus's reader (a counter that only grows), None where it keeps none."""

    name: str
    parse: Callable[[str], BusSpec]
    open: Callable[[BusSpec], can.BusABC]
    available: Callable[[], bool]
    dropped: Callable[[can.BusABC], int | None] = _no_counter


_TRANSPORTS: dict[str, Transport] = {}


def register(transport: Transport) -> None:
    _TRANSPORTS[transport.name] = transport


def _load_builtin_transports() -> None:
    # Imported lazily so that the registry is filled before first use without import cycles.
    from fume_hil.bus import socketcan, udp_multicast, virtual  # noqa: F401


def parse_spec(spec: str) -> BusSpec:
    """Parse ``transport[:rest]``; raises :class:`InputError` naming the spec when it is wrong."""
    _load_builtin_transports()
    name, _, rest = spec.strip().partition(":")
    transport = _TRANSPORTS.get(name)
    if transport is None:
        known = ", ".join(sorted(_TRANSPORTS))
        raise InputError(f"bus spec {spec!r}", f"unknown transport {name!r} (known: {known})")
    try:
        return transport.parse(rest)
    except ValueError as err:
        raise InputError(f"bus spec {spec!r}", str(err)) from None


def default_spec() -> str:
    """SocketCAN ``vcan0`` where the kernel has it, else udp_multicast on its default group."""
    _load_builtin_transports()
    if _TRANSPORTS["socketcan"].available():
        return "socketcan:vcan0"
    return "udp_multicast"


def open_bus(spec: str | BusSpec | None = None) -> can.BusABC:
    """Open the bus a spec names (the default bus when ``None``)."""
    parsed = spec if isinstance(spec, BusSpec) else parse_spec(spec or default_spec())
    bus = _TRANSPORTS[parsed.transport].open(parsed)
    bus.fume_transport = parsed.transport  # for kernel_drops
    return bus


def kernel_drops(bus: can.BusABC) -> int | None:
    """What the kernel dropped on the way to this bus's reader so far (its transport's counter), or
    None where the transport keeps none."""
    transport = _TRANSPORTS.get(getattr(bus, "fume_transport", ""))
    return None if transport is None else transport.dropped(bus)


class Receiver:
    """``bus.recv`` for a listener that must not die of bad traffic: what the transport cannot turn into
    a frame (on udp_multicast, a datagram that is no packed CAN frame) is skipped and counted in
    ``unreadable``. A failing interface (an OSError underneath) still raises."""

    def __init__(self, bus: can.BusABC) -> None:
        self.bus = bus
        self.unreadable = 0

    def recv(self, timeout: float) -> can.Message | None:
        try:
            return self.bus.recv(timeout=timeout)
        except can.CanOperationError as err:
            if isinstance(err.__cause__, OSError):
                raise
            self.unreadable += 1
            return None
