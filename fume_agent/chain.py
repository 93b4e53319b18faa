"""The agent's processing chain, without its outputs: one decoder for every consumer's groups, the
choice of sender for each parameter, the estimation pipeline, and the economy and health monitors fed
from the chosen groups and from the estimates; beside them the security monitor, fed every frame and
every address claim.

``fume-agent run`` and ``replay`` put their sinks (zenoh, files, Rerun) on its three outputs; the
benchmarks run it bare.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import can

from bus_profiles import load_database
from fume_agent.address_book import AddressBook
from fume_agent.decoder import J1939Decoder
from fume_agent.economy.advisors import Advice
from fume_agent.economy.monitor import WANTED_GROUPS as ECONOMY_GROUPS
from fume_agent.economy.monitor import EconomyMonitor, TripSummary
from fume_agent.health import WANTED_GROUPS as HEALTH_GROUPS
from fume_agent.health import HealthConfig, HealthMonitor, merge_wanted
from fume_agent.pipeline import WANTED_GROUPS, Pipeline
from fume_agent.security import SecurityMonitor, SecurityReport
from fume_agent.shared_types import AgentConfig, Estimate
from fume_agent.source_selection import SourceSelection
from fume_agent.vehicle_state import VehicleState
from fume_hil.j1939.ids import PGN_DM1, split_id


def _discard(*_: Any) -> None:
    return None


class AgentChain:
    def __init__(
        self,
        config: AgentConfig,
        on_estimate: Callable[[Estimate], None] = _discard,
        on_advice: Callable[[Advice], None] = _discard,
        on_health: Callable[[str, float, float, dict[str, Any]], None] = _discard,
        on_security: Callable[[SecurityReport], None] = _discard,
    ) -> None:
        self._on_estimate = on_estimate
        # One decoded state that every part reads; the decoder unpacks what it is asked to hold.
        self.state = VehicleState(merge_wanted(WANTED_GROUPS, ECONOMY_GROUPS, HEALTH_GROUPS))
        self.economy = EconomyMonitor(config.driveline_efficiency, on_advice, self.state)
        self.health = HealthMonitor(on_health, HealthConfig.of(config), self.state)
        database = load_database()
        self.decoder = J1939Decoder(database, self.state.wanted)
        self.decoder.raw_handlers[PGN_DM1] = self.health.on_dm1
        book = AddressBook()
        self.selection = SourceSelection(book)
        names = {split_id(message.frame_id).pgn: message.name for message in database.messages}
        self.security = SecurityMonitor(on_security, book, names)
        self.decoder.on_claim = self.security.on_claim
        self.pipeline = Pipeline(self._emit, config, self.state)

    def _emit(self, estimate: Estimate) -> None:
        self._on_estimate(estimate)
        self.economy.on_estimate(estimate)
        self.health.on_estimate(estimate)

    def feed(self, frame: can.Message) -> None:
        self.security.on_frame(frame)
        group = self.decoder.feed(frame)
        if group is not None:
            group = self.selection.select(group)
        if group is not None:
            self.state.feed(group)  # then each part is told of it, in this order
            self.pipeline.on_group(group)
            self.economy.on_group(group)
            self.health.on_group(group)

    def finish(self) -> TripSummary:
        """The end of the input: the last estimates out, and the trip's fuel summary."""
        self.pipeline.finish()
        return self.economy.finish()
