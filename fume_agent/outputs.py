"""Where the agent's estimates and health samples go: zenoh, a JSON Lines file and Rerun, one sink each."""

from __future__ import annotations

from typing import Any

from fume_agent.pipeline import Estimate
from fume_hil.streams import StreamPublisher
from fume_hil.viz import RerunLog


class EstimateSink:
    def __init__(self, publisher: StreamPublisher, rerun: RerunLog) -> None:
        self.publisher = publisher
        self.rerun = rerun
        self.latest: dict[str, Estimate] = {}

    def __call__(self, estimate: Estimate) -> None:
        extra: dict[str, object] = {"t_ref": estimate.t_ref}
        if estimate.ci95 is not None:
            extra["ci95"] = list(estimate.ci95)
        self.publisher.publish(estimate.name, estimate.value, estimate.t_sim, **extra)
        self.rerun.scalar(f"estimate/{estimate.name}", estimate.t_ref, estimate.value)
        self.latest[estimate.name] = estimate

    def close(self) -> None:
        self.publisher.close()
        self.rerun.close()


class HealthSink:
    """Alarms, residuals, trouble codes and lamps, as ``health/<name>`` samples."""

    def __init__(self, publisher: StreamPublisher, rerun: RerunLog) -> None:
        self.publisher = publisher
        self.rerun = rerun

    def __call__(self, name: str, value: float, t_sim: float, extra: dict[str, Any]) -> None:
        self.publisher.publish(name, value, t_sim, **extra)
        self.rerun.scalar(f"health/{name}", extra.get("t_ref", t_sim), value)

    def close(self) -> None:
        self.publisher.close()
