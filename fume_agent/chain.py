"""The agent's processing chain, without its outputs: one decoder for every consumer's groups, the
estimation pipeline, and the economy and health monitors fed from the groups and from the estimates.

``fume-agent run`` and ``replay`` put their sinks (zenoh, files, Rerun) on its three outputs; the
benchmarks run it bare.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import can

from fume_agent.decoder import J1939Decoder
from fume_agent.economy.advisors import Advice
from fume_agent.economy.monitor import WANTED_GROUPS as ECONOMY_GROUPS
from fume_agent.economy.monitor import EconomyMonitor, TripSummary
from fume_agent.health import WANTED_GROUPS as HEALTH_GROUPS
from fume_agent.health import HealthConfig, HealthMonitor, merge_wanted
from fume_agent.pipeline import WANTED_GROUPS, Pipeline
from fume_agent.shared_types import AgentConfig, Estimate
from fume_hil.j1939.ids import PGN_DM1


def _discard(*_: Any) -> None:
    return None


class AgentChain:
    def __init__(
        self,
        config: AgentConfig,
        on_estimate: Callable[[Estimate], None] = _discard,
        on_advice: Callable[[Advice], None] = _discard,
        on_health: Callable[[str, float, float, dict[str, Any]], None] = _discard,
    ) -> None:
        self._on_estimate = on_estimate
        self.economy = EconomyMonitor(config.driveline_efficiency, on_advice)
        self.health = HealthMonitor(on_health, HealthConfig.of(config))
        self.decoder = J1939Decoder(wanted=merge_wanted(WANTED_GROUPS, ECONOMY_GROUPS, HEALTH_GROUPS))
        self.decoder.raw_handlers[PGN_DM1] = self.health.on_dm1
        self.pipeline = Pipeline(self._emit, config)

    def _emit(self, estimate: Estimate) -> None:
        self._on_estimate(estimate)
        self.economy.on_estimate(estimate)
        self.health.on_estimate(estimate)

    def feed(self, frame: can.Message) -> None:
        group = self.decoder.feed(frame)
        if group is not None:
            self.pipeline.on_group(group)
            self.economy.on_group(group)
            self.health.on_group(group)

    def finish(self) -> TripSummary:
        """The end of the input: the last estimates out, and the trip's fuel summary."""
        self.pipeline.finish()
        return self.economy.finish()
