"""``fume record``: capture a run into a folder: the bus log (listen-only), the truth, estimate, health and
advice streams from zenoh as JSON Lines, and ``metadata.json`` (vehicle, cycle and seed as the emulator
reports them, bus, start and end, versions).

Every file is written under a temporary name and renamed into place when the recording stops (at
``--duration``, SIGINT or SIGTERM), so a folder never holds a half-written file under its final name.
What is buffered goes to the files every FLUSH_INTERVAL_S: a recorder killed outright (SIGKILL, power)
leaves ``bus.part-<pid>.<format>`` and ``*.part-<pid>.jsonl`` readable up to the last second (MF4
excepted: asammdf writes its file at the end). A file that cannot be written (a full disk) stops the
recording with one line and exit status 1; what was written stays under the temporary names.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import importlib.metadata
import importlib.util
import json
import platform
import signal
import sys
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import can

from fume_hil.atomic import AtomicTextFile, begin
from fume_hil.errors import InputError, OutputError
from fume_hil.options import number
from fume_hil.streams import (
    Sample,
    SequenceGaps,
    add_zenoh_arguments,
    open_session_from_args,
)

FORMATS = ("blf", "asc", "log", "mf4")
STREAM_FILES = {
    "truth": "truth.jsonl",
    "estimate": "estimates.jsonl",
    "health": "health.jsonl",
    "advice": "advice.jsonl",
}
METADATA = "metadata.json"
RUN_INFO_KEY = "fume/{vehicle}/run_info"  # the emulator's queryable: its vehicle, cycle, seed, ...
RUN_INFO_RETRY_S = 1.0
VERSIONED = ("python-can", "cantools", "eclipse-zenoh", "rerun-sdk", "fume-hil")
FLUSH_INTERVAL_S = 0.5


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "record", help="capture a run: bus log, zenoh streams, metadata", description=__doc__
    )
    parser.add_argument("--out", type=Path, required=True, help="folder to write the recording into")
    parser.add_argument("--bus", help="bus spec (default: socketcan:vcan0 if present, else udp_multicast)")
    parser.add_argument("--format", choices=FORMATS, default="blf", help="bus log format (default blf)")
    parser.add_argument("--vehicle-id", default="*", help="record this vehicle's streams (default: all)")
    parser.add_argument(
        "--duration", type=number(above=0.0), help="stop after this many seconds (default: at SIGINT)"
    )
    parser.add_argument("--quiet", action="store_true")
    add_zenoh_arguments(parser)
    parser.set_defaults(func=run)


def bus_log_of(folder: Path) -> Path:
    """The bus log inside a recording folder (as ``metadata.json`` names it, else the one ``bus.*``)."""
    metadata = folder / METADATA
    if metadata.is_file():
        try:
            return folder / json.loads(metadata.read_text())["bus_log"]
        except (ValueError, KeyError, TypeError) as err:
            raise InputError(str(metadata), f"no bus_log field ({err})") from None
    logs = sorted(path for path in folder.glob("bus.*") if path.suffix.lstrip(".") in FORMATS)
    if len(logs) != 1:
        names = "|".join(FORMATS)
        raise InputError(str(folder), f"expected one bus.<{names}> in the folder, found {len(logs)}")
    return logs[0]


class _Streams:
    """Zenoh samples into one JSON Lines file per kind, each opened when its first sample arrives."""

    def __init__(self, folder: Path) -> None:
        self._folder = folder
        self._lock = threading.Lock()
        self._files: dict[str, AtomicTextFile] = {}
        self.counts: Counter[str] = Counter()
        self.vehicles: set[str] = set()
        self.malformed = 0
        self.gaps = SequenceGaps()
        self.failed: OutputError | None = None  # the first file that could not be written

    def receive(self, zsample: Any) -> None:
        parts = str(zsample.key_expr).split("/")
        kind = parts[2] if len(parts) > 2 else ""
        line = zsample.payload.to_string()
        if kind not in STREAM_FILES:
            return  # run_info replies and anything else under fume/<vehicle>/ are not streams
        try:
            sample = Sample.from_json(line)
        except (ValueError, KeyError, TypeError):
            with self._lock:
                self.malformed += 1
            return
        with self._lock:
            if self.failed is not None:
                return
            self.gaps.observe(f"{parts[1]}/{kind}/{sample.name}", sample.seq)
            try:
                file = self._files.get(kind)
                if file is None:
                    file = self._files[kind] = AtomicTextFile(self._folder / STREAM_FILES[kind])
                file.write_line(line)
            except OSError as err:  # an OutputError, or the file could not be created
                self.failed = OutputError.writing(self._folder / STREAM_FILES[kind], err)
                return
            self.counts[kind] += 1
            self.vehicles.add(parts[1])

    def flush(self) -> None:
        with self._lock:
            for file in self._files.values():
                try:
                    file.flush()
                except OutputError as err:
                    self.failed = self.failed or err
        if self.failed is not None:
            raise self.failed

    def close(self, complete: bool = True) -> None:
        """``complete=False`` (a write failed): every file stays under its temporary name."""
        with self._lock:
            for file in self._files.values():
                if complete:
                    file.close()
                else:
                    file.keep()


def _flush_log(writer: can.io.generic.MessageWriter) -> None:
    """Puts what the bus log writer holds into its file."""
    if isinstance(writer, can.BLFWriter):
        # python-can writes a BLF container only once 128 KiB are buffered, and the file header (with the
        # start time the frames' ticks count from) only at stop: write both now, as stop would.
        writer._flush()
        end = writer.file.tell()
        writer.file.seek(0)
        writer._write_header(end)
        writer.file.seek(end)
    if isinstance(writer, can.io.generic.FileIOMessageWriter):
        writer.file.flush()


class _RunInfo:
    """Asks the emulator for its run's description until one answers."""

    def __init__(self, session: Any, vehicle_id: str) -> None:
        self._session = session
        self._selector = RUN_INFO_KEY.format(vehicle=vehicle_id)
        self._asked_at = -float("inf")
        self.info: dict[str, Any] | None = None

    def poll(self) -> None:
        if self._session is None or self.info is not None:
            return
        if time.monotonic() - self._asked_at >= RUN_INFO_RETRY_S:
            self._asked_at = time.monotonic()
            self._session.get(self._selector, self._reply)

    def _reply(self, reply: Any) -> None:
        if reply.ok is None:
            return
        with contextlib.suppress(ValueError):  # an answer that is not JSON leaves the run undescribed
            self.info = json.loads(reply.ok.payload.to_string())


def _versions() -> dict[str, str]:
    versions = {"python": platform.python_version()}
    for package in VERSIONED:
        try:
            versions[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return versions


def _check(args: argparse.Namespace) -> None:
    if args.duration is not None and args.duration <= 0:
        raise InputError("--duration", f"{args.duration} is not positive")
    if args.format == "mf4" and importlib.util.find_spec("asammdf") is None:
        raise InputError("--format mf4", "python-can writes MF4 only with asammdf installed")
    if args.out.exists() and not args.out.is_dir():
        raise InputError(str(args.out), "exists and is not a folder")


def run(args: argparse.Namespace) -> int:
    from fume_hil.bus import Receiver, default_spec, open_bus

    _check(args)
    spec = args.bus or default_spec()
    bus = open_bus(spec)
    receiver = Receiver(bus)  # a datagram that is no frame is counted, and the recording goes on
    stop = threading.Event()

    def request_stop(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, request_stop)
    signal.signal(signal.SIGINT, request_stop)
    args.out.mkdir(parents=True, exist_ok=True)
    log_path = args.out / f"bus.{args.format}"
    partial = begin(log_path)
    streams = _Streams(args.out)
    session = subscriber = None
    frames = 0
    started = time.time()
    complete = False
    try:
        session = open_session_from_args(args)
        if session is not None:
            subscriber = session.declare_subscriber(f"fume/{args.vehicle_id}/**", streams.receive)
        run_info = _RunInfo(session, args.vehicle_id)
        writer = can.Logger(str(partial))
        if not args.quiet:
            print(f"recording {spec} into {args.out}/ (SIGINT to stop)", file=sys.stderr, flush=True)
        deadline = None if args.duration is None else time.monotonic() + args.duration
        flushed_at = time.monotonic()
        try:
            while not stop.is_set() and (deadline is None or time.monotonic() < deadline):
                run_info.poll()
                frame = receiver.recv(0.1)
                try:
                    if frame is not None:
                        writer.on_message_received(frame)
                        frames += 1
                    if time.monotonic() - flushed_at >= FLUSH_INTERVAL_S:
                        flushed_at = time.monotonic()
                        _flush_log(writer)
                except OSError as err:
                    raise OutputError.writing(log_path, err) from None
                streams.flush()
            complete = True
        finally:
            try:
                writer.stop()
            except OSError as err:
                complete = False
                raise OutputError.writing(log_path, err) from None
            finally:
                if complete:
                    partial.replace(log_path)
    finally:
        bus.shutdown()
        if subscriber is not None:
            subscriber.undeclare()
        if session is not None:
            session.close()
        streams.close(complete and streams.failed is None)
    ended = time.time()
    metadata = {
        "vehicle_id": args.vehicle_id,
        "vehicles_heard": sorted(streams.vehicles),
        "run": run_info.info,  # vehicle, cycle, seed, ... from the emulator; null if none answered
        "bus": spec,
        "bus_log": log_path.name,
        "frames": frames,
        "streams": {STREAM_FILES[kind]: count for kind, count in sorted(streams.counts.items())},
        "malformed_samples": streams.malformed,
        "unreadable_bus_messages": receiver.unreadable,
        "stream_gaps": streams.gaps.report(),  # samples lost on the way, counted by sequence number
        "started": datetime.datetime.fromtimestamp(started, datetime.UTC).isoformat(),
        "started_unix": started,
        "duration_s": round(ended - started, 3),
        "versions": _versions(),
    }
    file = AtomicTextFile(args.out / METADATA)
    file.write_line(json.dumps(metadata, indent=1))
    file.close()
    if not args.quiet:
        counts = ", ".join(f"{count} {name}" for name, count in metadata["streams"].items()) or "no streams"
        took = ended - started
        lost = metadata["stream_gaps"]
        print(
            f"recorded {frames} frames into {log_path} in {took:.1f} s; {counts}; "
            f"{lost['missing_samples']} samples missing in {lost['gaps']} gaps",
            file=sys.stderr,
        )
    return 0
