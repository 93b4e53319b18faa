"""``fume replay``: put a recording back on a bus, with the frames' original spacing scaled by ``--speed``
(1× by default) or as fast as possible (``--afap``), and report what was sent and how late.

A recording is a bus log (``.blf``, ``.asc``, candump ``.log``, ...) or a ``fume record`` folder. Frames
are sent on absolute deadlines from the first one, so lateness does not accumulate.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path

import can
import numpy as np

from fume_agent.bus_input import recorded_frames
from fume_hil.errors import InputError
from fume_hil.options import number
from tools.record import bus_log_of

PROGRESS_EVERY_S = 0.25
BAR_WIDTH = 30


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("replay", help="put a recording back on a bus", description=__doc__)
    parser.add_argument("recording", type=Path, help="bus log or `fume record` folder")
    parser.add_argument("--bus", help="bus spec (default: socketcan:vcan0 if present, else udp_multicast)")
    pace = parser.add_mutually_exclusive_group()
    pace.add_argument(
        "--speed", type=number(above=0.0), default=1.0, help="time scale: 2 plays twice as fast (default 1)"
    )
    pace.add_argument("--afap", action="store_true", help="as fast as possible")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def recording_log(path: Path) -> Path:
    """The bus log of a recording given as a log file or as a ``fume record`` folder."""
    return bus_log_of(path) if path.is_dir() else path


class Progress:
    """A one-line progress bar on stderr, redrawn at most every ``PROGRESS_EVERY_S``."""

    def __init__(self, total: int, label: str, enabled: bool) -> None:
        self.total = max(total, 1)
        self.label = label
        self.enabled = enabled
        self._drawn_at = -float("inf")

    def update(self, done: int, force: bool = False) -> None:
        now = time.monotonic()
        if not self.enabled or (not force and now - self._drawn_at < PROGRESS_EVERY_S):
            return
        self._drawn_at = now
        share = min(done / self.total, 1.0)
        filled = round(BAR_WIDTH * share)
        bar = "#" * filled + "-" * (BAR_WIDTH - filled)
        print(f"\r{self.label} [{bar}] {100 * share:5.1f} % {done}/{self.total}", end="", file=sys.stderr)

    def close(self, done: int) -> None:
        self.update(done, force=True)
        if self.enabled:
            print(file=sys.stderr, flush=True)


def scan(log: Path) -> tuple[int, float, float]:
    """Frames, first and last timestamp of a log (one reading pass, so the bar knows its end)."""
    count, first, last = 0, 0.0, 0.0
    for frame in recorded_frames(log):
        if count == 0:
            first = frame.timestamp
        last = frame.timestamp
        count += 1
    return count, first, last


def run(args: argparse.Namespace) -> int:
    from fume_hil.bus import default_spec, open_bus

    log = recording_log(args.recording)
    total, first, last = scan(log)
    if total == 0:
        raise InputError(str(log), "holds no frames")
    spec = args.bus or default_spec()
    bus = open_bus(spec)
    signal.signal(signal.SIGTERM, _raise_interrupt)
    scale = 0.0 if args.afap else 1.0 / args.speed
    progress = Progress(total, f"replay {log.name}", enabled=not args.quiet)
    lateness: list[float] = []
    sent = send_errors = 0
    started = time.perf_counter()
    try:
        for frame in recorded_frames(log):
            due = started + (frame.timestamp - first) * scale
            if scale:
                wait = due - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
                lateness.append(time.perf_counter() - due)
            message = can.Message(
                timestamp=time.time(),
                arbitration_id=frame.arbitration_id,
                is_extended_id=frame.is_extended_id,
                is_remote_frame=frame.is_remote_frame,
                dlc=frame.dlc,
                data=frame.data,
            )
            try:
                bus.send(message)
                sent += 1
            except can.CanError:
                send_errors += 1
            progress.update(sent + send_errors)
    except KeyboardInterrupt:
        pass  # stopping early is a normal way to end a replay: report what went out
    finally:
        progress.close(sent + send_errors)
        bus.shutdown()
    elapsed = time.perf_counter() - started
    pace = "as fast as possible" if args.afap else f"at {args.speed:g}×"
    line = (
        f"sent {sent} of {total} frames ({send_errors} send errors) on {spec} {pace} in {elapsed:.2f} s "
        f"(recording spans {last - first:.2f} s)"
    )
    if lateness:
        late_ms = 1e3 * np.asarray(lateness)
        line += (
            f"; lateness p50 {np.percentile(late_ms, 50):.2f} ms, p99 {np.percentile(late_ms, 99):.2f} ms, "
            f"max {late_ms.max():.2f} ms"
        )
    print(line, file=sys.stderr)
    return 0 if send_errors == 0 else 1


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt
