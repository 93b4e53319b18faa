"""Where the agent's estimates go: zenoh, a JSON Lines file and Rerun, all through one sink."""

from __future__ import annotations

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
