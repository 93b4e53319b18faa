"""Fixtures for tests that cross process boundaries: a private bus and a zenoh hub per test."""

from __future__ import annotations

import random
import socket
from collections.abc import Iterator

import pytest
import zenoh

from fume_hil.streams import StreamCollector, zenoh_config
from tools.processes import Bench, free_tcp_port


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture
def bench() -> Bench:
    """A udp_multicast group and port no other test uses, and a loopback zenoh endpoint."""
    group = f"239.74.{random.randint(1, 254)}.{random.randint(1, 254)}"
    return Bench(f"udp_multicast:{group}:{_free_udp_port()}", f"tcp/127.0.0.1:{free_tcp_port()}")


@pytest.fixture
def hub(bench: Bench) -> Iterator[StreamCollector]:
    """A zenoh peer listening on the bench endpoint (scouting off), collecting every fume/** sample."""
    session = zenoh.open(zenoh_config(listen=[bench.zenoh_endpoint]))
    collector = StreamCollector(session, bench.vehicle_id)
    yield collector
    collector.close()
    session.close()
