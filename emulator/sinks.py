"""Where the emulator's frames and ground truth go: a live bus, a bus log, zenoh, JSON Lines, Rerun."""

from __future__ import annotations

import time
from pathlib import Path

import can

from fume_hil.can_bits import extended_frame_bits
from fume_hil.streams import StreamPublisher
from fume_hil.viz import RerunLog

LOG_SUFFIXES = (".blf", ".asc", ".log", ".csv", ".mf4")


def open_log_writer(path: Path) -> can.Listener:
    """A python-can writer chosen by suffix, as ``can.Logger`` does; refuses suffixes it cannot replay."""
    if path.suffix.lower() not in LOG_SUFFIXES:
        raise ValueError(f"{path}: unsupported bus log suffix (use one of {', '.join(LOG_SUFFIXES)})")
    return can.Logger(str(path))


class FrameSink:
    """Frames at simulation time ``t``: onto a live bus (stamped with wall time) and/or into a log."""

    def __init__(self, bus: can.BusABC | None, log: can.Listener | None) -> None:
        self.bus = bus
        self.log = log
        self.frames = 0
        self.bits = 0
        self.send_errors = 0

    def emit(self, t_sim: float, arbitration_id: int, data: bytes) -> None:
        message = can.Message(
            timestamp=time.time() if self.bus is not None else t_sim,
            arbitration_id=arbitration_id,
            data=data,
            is_extended_id=True,
        )
        if self.bus is not None:
            try:
                self.bus.send(message)
            except can.CanError:
                self.send_errors += 1
        if self.log is not None:
            self.log.on_message_received(message)
        self.frames += 1
        self.bits += extended_frame_bits(arbitration_id, data)

    def close(self) -> None:
        if self.log is not None:
            self.log.stop()
        if self.bus is not None:
            self.bus.shutdown()


class TruthSink:
    """Ground truth at its own rate: zenoh + JSON Lines through one publisher, and Rerun."""

    def __init__(self, publisher: StreamPublisher, rerun: RerunLog, wall_clock: bool) -> None:
        self.publisher = publisher
        self.rerun = rerun
        self.wall_clock = wall_clock  # live: draw on wall time, where the agent's frames are stamped

    def publish(self, t_sim: float, values: dict[str, float]) -> None:
        for name, value in values.items():
            sample = self.publisher.publish(name, value, t_sim)
            self.rerun.scalar(f"truth/{name}", sample.t_wall if self.wall_clock else t_sim, value)

    def close(self) -> None:
        self.publisher.close()
        self.rerun.close()
