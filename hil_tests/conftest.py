"""Fixtures for tests that cross process boundaries: a private bus and a zenoh hub per test."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from fume_hil.streams import StreamCollector
from tools import processes
from tools.processes import Bench


@pytest.fixture
def bench() -> Bench:
    """A udp_multicast group and port no other test uses, and a loopback zenoh endpoint."""
    return Bench.private()


@pytest.fixture
def hub(bench: Bench) -> Iterator[StreamCollector]:
    """A zenoh peer listening on the bench endpoint (scouting off), collecting every fume/** sample."""
    with processes.hub(bench) as collector:
        yield collector
