"""Fuel-economy advice for the driver model: received on ``fume/<vehicle>/advice``, applied by the loop.

The zenoh callback only queues what arrives; the emulation loop drains the queue at its own ticks
and applies each advice at that simulation time, so the drive depends only on which advice was
applied when, and the summary lists exactly that.
"""

from __future__ import annotations

import math
import queue
from typing import Any

from emulator.driver import Driver
from fume_hil.streams import Sample, key_for

# What the driver model can honour, by advice kind: the advice field it reads and how it acts.
HONOURED = {"cruise_speed": "speed_mps", "harsh_acceleration": "max_accel_mps2"}


class AdviceListener:
    def __init__(self, session: Any, vehicle_id: str) -> None:
        self._queue: queue.SimpleQueue[Sample] = queue.SimpleQueue()
        self.malformed = 0
        self._subscriber = session.declare_subscriber(key_for(vehicle_id, "advice", ""), self._receive)

    def _receive(self, zsample: Any) -> None:
        try:
            self._queue.put(Sample.from_json(zsample.payload.to_string()))
        except (ValueError, KeyError, TypeError):
            self.malformed += 1

    def drain(self) -> list[Sample]:
        samples = []
        while True:
            try:
                samples.append(self._queue.get_nowait())
            except queue.Empty:
                return samples

    def close(self) -> None:
        self._subscriber.undeclare()


def apply_advice(driver: Driver, sample: Sample) -> tuple[str, float] | None:
    """Hand one advice to the driver; (kind, value) if it changed what the driver does, else None."""
    field = HONOURED.get(sample.name)
    value = sample.extra.get(field) if field else None
    if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
        return None
    if sample.name == "cruise_speed":
        if value == driver.speed_cap_mps:
            return None
        driver.follow(speed_cap_mps=float(value))
    else:
        if value == driver.accel_limit_mps2:
            return None
        driver.follow(accel_limit_mps2=float(value))
    return sample.name, float(value)
