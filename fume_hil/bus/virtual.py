"""virtual (``virtual:<name>``): python-can's in-process bus, for unit tests and single-process benches."""

from __future__ import annotations

import can

from fume_hil.bus import BusSpec, Transport, register


def _parse(rest: str) -> BusSpec:
    return BusSpec("virtual", rest or "fume")


def _open(spec: BusSpec) -> can.BusABC:
    return can.Bus(interface="virtual", channel=spec.channel)


register(Transport("virtual", _parse, _open, lambda: True))
