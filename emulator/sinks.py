"""Where the emulator's frames and ground truth go: a live bus, a bus log, zenoh, JSON Lines, Rerun."""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import time
from pathlib import Path
from typing import Any

import can

from fume_hil.atomic import begin, commit, discard, partial_path
from fume_hil.can_bits import extended_frame_bits
from fume_hil.errors import OutputError
from fume_hil.streams import StreamPublisher
from fume_hil.viz import RerunLog

LOG_SUFFIXES = (".blf", ".asc", ".log", ".csv", ".mf4")
STOPPED = "the run stopped there"  # what a log write that failed does


def _message(timestamp: float, arbitration_id: int, data: bytes) -> can.Message:
    return can.Message(timestamp=timestamp, arbitration_id=arbitration_id, data=data, is_extended_id=True)


class LogWriter:
    """A python-can writer chosen by suffix, as ``can.Logger`` does, in this process; the log is written
    under a temporary name and put in place by ``stop`` (removed when the run did not complete). A write
    that fails (a full disk) raises ``OutputError``."""

    def __init__(self, path: Path) -> None:
        self._path = path
        self._logger = can.Logger(str(begin(path)))

    def write(self, timestamp: float, arbitration_id: int, data: bytes) -> None:
        try:
            self._logger.on_message_received(_message(timestamp, arbitration_id, data))
        except OSError as err:
            raise OutputError.writing(self._path, err, STOPPED) from None

    def stop(self, complete: bool = True) -> None:
        try:
            self._logger.stop()
        except OSError as err:
            discard(partial_path(self._path))
            if complete:
                raise OutputError.writing(self._path, err, STOPPED) from None
            return
        if complete:
            commit(partial_path(self._path), self._path)
        else:
            discard(partial_path(self._path))


class BackgroundLogWriter:
    """The same writer in a process of its own, fed in batches.

    In an as-fast-as-possible run, building and writing log records is a third of the work while
    the machine's second core idles. If the emulator dies, the writer sees the pipe close and
    finishes the file with what it was sent, left under its temporary name (the run never completed).
    If the writer cannot write (a full disk), it says why on its status pipe and ends; the next batch
    sent, or ``stop``, raises that as ``OutputError``.
    """

    BATCH = 4096

    def __init__(self, path: Path) -> None:
        context = multiprocessing.get_context("spawn")  # no fork of a process that runs zenoh and an FMU
        self._path = path
        self._receiver, self._sender = context.Pipe(duplex=False)
        self._status, status = context.Pipe(duplex=False)
        partial = str(begin(path))
        self._process = context.Process(
            target=_write_batches, args=(partial, self._receiver, status), daemon=True
        )
        self._process.start()
        self._batch: list[tuple[float, int, bytes]] = []

    def write(self, timestamp: float, arbitration_id: int, data: bytes) -> None:
        self._batch.append((timestamp, arbitration_id, data))
        if len(self._batch) >= self.BATCH:
            self._send(self._batch)
            self._batch = []

    def _send(self, batch: list[tuple[float, int, bytes]] | None) -> None:
        try:
            self._sender.send(batch)
        except OSError:  # the writer ended: it says why
            self._process.join()
            self._failed()

    def _failed(self) -> None:
        discard(partial_path(self._path))
        problem = self._status.recv() if self._status.poll() else f"exit status {self._process.exitcode}"
        raise OutputError(str(self._path), f"cannot write ({problem}); {STOPPED}")

    def stop(self, complete: bool = True) -> None:
        """Raises the writer's ``OutputError`` only when the run would otherwise have completed."""
        try:
            if self._batch:
                self._send(self._batch)
                self._batch = []
            self._send(None)
            self._sender.close()
            self._process.join()
            if self._process.exitcode != 0:
                self._failed()
        except OutputError:
            if complete:
                raise
            return
        if complete:
            commit(partial_path(self._path), self._path)
        else:
            discard(partial_path(self._path))


def _write_batches(
    path: str, batches: multiprocessing.connection.Connection, status: multiprocessing.connection.Connection
) -> None:
    writer = can.Logger(path)  # the temporary name: the parent renames it once the writer is done
    try:
        while True:
            try:
                batch = batches.recv()
            except EOFError:
                break
            if batch is None:
                break
            for timestamp, arbitration_id, data in batch:
                writer.on_message_received(_message(timestamp, arbitration_id, data))
        writer.stop()
    except OSError as err:
        status.send(err.strerror or str(err))
        raise SystemExit(1) from None


def open_log_writer(path: Path, background: bool = False) -> LogWriter | BackgroundLogWriter:
    """A writer for ``path``; refuses suffixes the agent cannot replay."""
    if path.suffix.lower() not in LOG_SUFFIXES:
        raise ValueError(f"{path}: unsupported bus log suffix (use one of {', '.join(LOG_SUFFIXES)})")
    return BackgroundLogWriter(path) if background else LogWriter(path)


class FrameSink:
    """Frames at simulation time ``t``: onto a live bus (stamped with wall time) and/or into a log."""

    def __init__(self, bus: can.BusABC | None, log: LogWriter | BackgroundLogWriter | None) -> None:
        self.bus = bus
        self.log = log
        self.frames = 0
        self.bits = 0
        self.send_errors = 0

    def emit(self, t_sim: float, arbitration_id: int, data: bytes) -> None:
        timestamp = t_sim
        if self.bus is not None:
            timestamp = time.time()
            message = can.Message(
                timestamp=timestamp, arbitration_id=arbitration_id, data=data, is_extended_id=True
            )
            try:
                self.bus.send(message)
            except can.CanError:
                self.send_errors += 1
        if self.log is not None:
            self.log.write(timestamp, arbitration_id, data)
        self.frames += 1
        self.bits += extended_frame_bits(arbitration_id, data)

    def close(self, complete: bool = True) -> None:
        if self.bus is not None:
            self.bus.shutdown()
        if self.log is not None:
            self.log.stop(complete)


class TruthSink:
    """Ground truth at its own rate: zenoh + JSON Lines through one publisher, and Rerun."""

    def __init__(self, publisher: StreamPublisher, rerun: RerunLog, wall_clock: bool) -> None:
        self.publisher = publisher
        self.rerun = rerun
        self.wall_clock = wall_clock  # live: draw on wall time, where the agent's frames are stamped

    def publish(self, t_sim: float, values: dict[str, float]) -> None:
        if not (self.publisher.active or self.rerun.enabled):
            return  # an --afap run into a log alone: nobody to tell
        for name, value in values.items():
            self.publish_sample(t_sim, name, value)

    def publish_sample(
        self, t_sim: float, name: str, value: float, extra: dict[str, Any] | None = None
    ) -> None:
        """One truth sample, with extra fields beside the value (a fault's kind and onset)."""
        if not (self.publisher.active or self.rerun.enabled):
            return
        sample = self.publisher.publish(name, value, t_sim, **(extra or {}))
        self.rerun.scalar(f"truth/{name}", sample.t_wall if self.wall_clock else t_sim, value)

    def close(self, complete: bool = True) -> None:
        self.publisher.close(complete)
        self.rerun.close(complete)
