"""Where the agent's frames come from: a live bus (listen-only) or a recording, as ``can.Message``s."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path

import can

from fume_hil.bus import open_bus
from fume_hil.errors import InputError

READABLE_SUFFIXES = (".blf", ".asc", ".log", ".csv", ".mf4", ".trc")


def live_frames(spec: str | None, stop: threading.Event, poll_s: float = 0.2) -> Iterator[can.Message | None]:
    """Frames as they arrive; yields ``None`` when a poll interval passes without one (so the caller can
    notice a silent bus). The agent only ever reads: it never calls ``send``."""
    bus = open_bus(spec)
    try:
        while not stop.is_set():
            yield bus.recv(timeout=poll_s)
    finally:
        bus.shutdown()


def recorded_frames(path: Path) -> Iterator[can.Message]:
    """Frames of a bus log in file order; the reader is chosen by suffix, as python-can does.

    The file is checked and opened here, before any frame is asked for, so bad input fails early.
    """
    if path.suffix.lower() not in READABLE_SUFFIXES:
        raise InputError(str(path), f"unsupported bus log suffix (readable: {', '.join(READABLE_SUFFIXES)})")
    if not path.is_file():
        raise InputError(str(path), "no such recording")
    try:
        reader = can.LogReader(str(path))
    except (OSError, ValueError) as err:
        raise InputError(str(path), f"cannot open recording ({err})") from None
    return _read_all(path, reader)


def _read_all(path: Path, reader: can.MessageReader) -> Iterator[can.Message]:
    try:
        yield from reader
    except (ValueError, EOFError, IndexError) as err:
        # A log cut short (a recorder killed mid-write) ends where its readable part ends.
        raise InputError(str(path), f"recording is damaged after the readable part ({err})") from None
    finally:
        reader.stop()
