"""A scenario played against a run: each event triggers at its time or distance and acts on the truck.

The timeline is stepped once per plant step, before the step. It tells the emulation what changes
through :class:`FaultTargets`, and what is happening as truth: every event that has begun is a
``fault/<name>`` sample at each truth tick, valued at its current severity (a ramp's value so far),
with its kind and onset time.

A ramp runs from the value its target had at the onset to the event's severity over ``ramp_s``. When a
later event takes over the same target (a second friction step), the earlier one stops acting on it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from emulator.scenarios import KINDS, STOPPED_MPS, Event, Scenario
from emulator.sensors import SensorFault


@dataclass
class FaultTargets:
    """What the events act on, supplied by the emulation."""

    set_payload: Callable[[float], None]
    set_parameter: Callable[[str, float], None]
    """A tunable plant parameter, mid-run."""
    sensor_faults: Mapping[str, SensorFault]
    """Signal -> its sensor's fault, for every signal a sensor event of the scenario acts on."""
    silence: Callable[[frozenset[str]], None]
    """The parameter groups that must stay off the bus now."""


def sensor_signals(scenario: Scenario) -> set[str]:
    """The signals a scenario's sensor faults act on (each needs a SensorFault in FaultTargets)."""
    return {KINDS[event.kind].sensor[0] for event in scenario.events if KINDS[event.kind].sensor}


def _target(event: Event) -> str | None:
    """What a ramp or step writes: a plant parameter, or ``<signal>.<SensorFault field>``."""
    kind = KINDS[event.kind]
    if kind.sensor is not None:
        return ".".join(kind.sensor)
    return None if event.kind == "payload_change" else kind.parameter  # a payload has its own path


@dataclass
class _Running:
    event: Event
    target: str | None  # what a ramp or step writes (see _target)
    armed_s: float | None = None  # trigger reached (payload_change then waits for a stop)
    stopped_since: float | None = None
    onset_s: float | None = None
    start: float = 0.0  # the target's value at the onset
    value: float = 0.0  # the target's value now


class FaultTimeline:
    def __init__(self, scenario: Scenario, targets: FaultTargets, parameters: Mapping[str, float]) -> None:
        """``parameters``: the plant parameters the run started with (where the ramps start from)."""
        self.scenario = scenario
        self.targets = targets
        self._running = [_Running(event, _target(event)) for event in scenario.events]
        # A sensor starts healthy; a plant parameter at what the run started with.
        self._values = {run.target: parameters.get(run.target, 0.0) for run in self._running if run.target}
        self._owner: dict[str, _Running] = {}  # target -> the event acting on it
        self._ramping: list[_Running] = []
        self._dropouts: list[_Running] = []  # begun and not yet over

    def update(self, t: float, state: Mapping[str, float]) -> None:
        for run in self._running:
            event = run.event
            if run.onset_s is not None:
                continue
            if run.armed_s is None:
                reached = t >= event.at_s if event.at_s is not None else state["distance_m"] >= event.at_m
                if not reached:
                    continue
                run.armed_s = t
            if event.kind == "payload_change" and not self._stood_long_enough(run, t, state):
                continue
            run.onset_s = t
            self._begin(run)
        if self._ramping:
            self._ramp(t)
        if self._dropouts:
            self._end_dropouts(t)

    def _stood_long_enough(self, run: _Running, t: float, state: Mapping[str, float]) -> bool:
        """The load changes only once the truck has stood still for the event's stop_s."""
        if state["speed_mps"] >= STOPPED_MPS:
            run.stopped_since = None
            return False
        if run.stopped_since is None:
            run.stopped_since = t
        return t - run.stopped_since >= run.event.stop_s - 1e-9

    def _begin(self, run: _Running) -> None:
        event = run.event
        if event.kind == "payload_change":
            run.value = event.severity
            self.targets.set_payload(event.severity)
            return
        if event.kind == "dropout":
            run.value = 1.0
            self._dropouts.append(run)
            self._silence()
            return
        target = run.target
        self._owner[target] = run
        run.start = run.value = self._values[target]
        if event.ramp_s > 0:
            self._ramping.append(run)
        else:
            self._write(run, event.severity)

    def _ramp(self, t: float) -> None:
        for run in list(self._ramping):
            if self._owner[run.target] is not run:
                self._ramping.remove(run)  # taken over by a later event
                continue
            share = min((t - run.onset_s) / run.event.ramp_s, 1.0)
            self._write(run, run.start + (run.event.severity - run.start) * share)
            if share >= 1.0:
                self._ramping.remove(run)

    def _end_dropouts(self, t: float) -> None:
        over = [run for run in self._dropouts if t >= run.onset_s + run.event.severity - 1e-9]
        for run in over:
            run.value = 0.0
            self._dropouts.remove(run)
        if over:
            self._silence()

    def _silence(self) -> None:
        self.targets.silence(frozenset(group for run in self._dropouts for group in run.event.groups))

    def _write(self, run: _Running, value: float) -> None:
        run.value = self._values[run.target] = value
        signal, _, field = run.target.partition(".")
        if field:
            setattr(self.targets.sensor_faults[signal], field, value)
        else:
            self.targets.set_parameter(run.target, value)

    def truth(self) -> list[tuple[str, float, dict[str, Any]]]:
        """(stream name, value, extra fields) of every event that has begun."""
        return [
            (f"fault/{run.event.name}", run.value, {"kind": run.event.kind, "onset_s": round(run.onset_s, 6)})
            for run in self._running
            if run.onset_s is not None
        ]

    def pending(self) -> list[Event]:
        """Events that never began (a payload change that found no stop, a trigger beyond the run)."""
        return [run.event for run in self._running if run.onset_s is None]
