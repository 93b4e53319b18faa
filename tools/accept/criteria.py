"""Pass criteria: what each one measures, from which streams, and its verdict against the suite's limit.

Every criterion is ``value ≤ limit`` (``mass_error_pct`` on the magnitude). A value the run cannot give
is "not measured", which does not fail the case but is reported as such: latency outside live runs,
alarms when the agent published no health stream, a payload re-acquisition without a payload change.

Health contract, for ``false_alarms`` and ``detection_delay_s``: the agent's health stream (zenoh
``fume/<vehicle>/health/<alarm>``, or its ``--health`` JSON Lines file) carries each alarm as samples named
``<alarm>`` with value 1 while it is raised and 0 while clear, timed by ``t_ref`` (else ``t_sim``); names
with a slash (``residual/...``, ``dtc/...``, ``lamp/...``) are other health figures, not alarms. Faults
are the truth's ``fault/<name>`` streams, whose samples carry the simulation time it began as ``onset_s``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from fume_hil.streams import Sample
from tools.scoring import grade_rms_pct, mass_error_at_excitation, payload_changes, reacquisition_s

Streams = dict[str, list[Sample]]

PASS, FAIL, NOT_MEASURED = "pass", "fail", "not measured"


@dataclass(frozen=True)
class CaseData:
    """What one case's run left to judge; None where the run could not give it."""

    truth: Streams
    estimates: Streams
    health: Streams | None  # None: the agent published no health stream
    emulator_frames: int | None
    agent_frames: int | None
    latency_p99_ms: float | None  # live runs only


@dataclass(frozen=True)
class Criterion:
    name: str
    limit: float
    options: dict[str, Any]


@dataclass(frozen=True)
class Verdict:
    criterion: str
    status: str
    value: float | None
    limit: float
    unit: str
    note: str = ""

    def describe(self) -> str:
        """``grade_rms_pct 0.095 % > 0.0001 %`` (with its note in brackets)."""
        if self.value is None:
            return f"{self.criterion} {self.status}: {self.note}"
        note = f" ({self.note})" if self.note else ""
        relation = "≤" if self.status == PASS else ">"
        return (
            f"{self.criterion} {format_value(self.criterion, self.value)} {self.unit} {relation} "
            f"{self.limit:g} {self.unit}{note}"
        )


Measure = Callable[[CaseData, dict[str, Any]], tuple[float | None, str]]


@dataclass(frozen=True)
class Kind:
    unit: str
    options: dict[str, type]  # option name → float, str or list (of str)
    measure: Measure
    signed: bool = False  # judged on the magnitude, shown with its sign


def _mass_error(data: CaseData, options: dict[str, Any]) -> tuple[float | None, str]:
    if "mass_kg" not in data.estimates:
        return math.nan, "the agent published no mass estimate"
    at = options.get("at_excitation_s")
    if at is None:
        final = data.estimates["mass_kg"][-1]
        truth = data.truth["mass_kg"]
        true = np.interp(
            float(final.extra.get("t_ref", final.t_sim)), [s.t_sim for s in truth], [s.value for s in truth]
        )
        return 100 * (final.value / true - 1), "final"
    (error,) = mass_error_at_excitation(data.truth, data.estimates, (at,))
    if math.isnan(error):
        reached = data.estimates["valid_excitation_s"][-1].value
        return math.nan, f"valid excitation reached only {reached:.0f} s of {at:g} s"
    return error, f"at {at:g} s of valid excitation"


def _grade_rms(data: CaseData, options: dict[str, Any]) -> tuple[float | None, str]:
    if "grade" not in data.estimates:
        return math.nan, "the agent published no grade estimate"
    return grade_rms_pct(data.truth, data.estimates), ""


def _lost_frames(data: CaseData, options: dict[str, Any]) -> tuple[float | None, str]:
    if data.emulator_frames is None or data.agent_frames is None:
        return None, "a frame count is missing"
    return float(data.emulator_frames - data.agent_frames), (
        f"{data.emulator_frames} sent, {data.agent_frames} decoded"
    )


def _latency(data: CaseData, options: dict[str, Any]) -> tuple[float | None, str]:
    if data.latency_p99_ms is None:
        return None, "live runs only, with --live"
    return data.latency_p99_ms, "frame to estimate"


def alarm_names(health: Streams) -> list[str]:
    return sorted(name for name in health if "/" not in name)


def raised_at(samples: list[Sample]) -> list[float]:
    """The instants an alarm went from clear to raised."""
    times, on = [], False
    for sample in samples:
        if sample.value >= 0.5 and not on:
            times.append(float(sample.extra.get("t_ref", sample.t_sim)))
        on = sample.value >= 0.5
    return times


def faults(truth: Streams) -> dict[str, float]:
    """Each fault that began, by name, with its onset (simulation seconds)."""
    return {
        name.removeprefix("fault/"): float(samples[0].extra["onset_s"])
        for name, samples in truth.items()
        if name.startswith("fault/") and samples
    }


def _false_alarms(data: CaseData, options: dict[str, Any]) -> tuple[float | None, str]:
    if data.health is None:
        return None, "the agent published no health stream"
    onsets = faults(data.truth)
    before = min(onsets.values(), default=math.inf)
    counts = {
        name: sum(t < before for t in raised_at(data.health.get(name, [])))
        for name in options.get("alarms") or alarm_names(data.health)
    }
    where = f"before the first fault at {before:.0f} s" if onsets else "over the whole run"
    raised = ", ".join(f"{name} x{count}" for name, count in counts.items() if count)
    return float(sum(counts.values())), where + (f": {raised}" if raised else "")


def _detection_delay(data: CaseData, options: dict[str, Any]) -> tuple[float | None, str]:
    if data.health is None:
        return None, "the agent published no health stream"
    onsets = faults(data.truth)
    fault = options.get("fault")
    if fault is None:
        if not onsets:
            return None, "no fault in this case"
        fault = min(onsets, key=onsets.__getitem__)
    if fault not in onsets:
        return math.inf, f"fault {fault} never began"
    onset = onsets[fault]
    first = min(
        (
            (t, name)
            for name in options.get("alarms") or alarm_names(data.health)
            for t in raised_at(data.health.get(name, []))
            if t >= onset
        ),
        default=None,
    )
    if first is None:
        return math.inf, f"no alarm raised after {fault} at {onset:.0f} s"
    return first[0] - onset, f"{first[1]} after {fault} at {onset:.0f} s"


def _payload_reacquire(data: CaseData, options: dict[str, Any]) -> tuple[float | None, str]:
    changes = payload_changes(data.truth)
    if not changes:
        return None, "no payload change in this case"
    if "mass_kg" not in data.estimates:
        return math.inf, "the agent published no mass estimate"
    tolerance = options.get("tolerance_pct", 5.0)
    worst = max(reacquisition_s(change, data.estimates, tolerance / 100) for change in changes)
    return worst, f"driving until within {tolerance:g} %, worst of {len(changes)} change(s)"


KINDS: dict[str, Kind] = {
    "mass_error_pct": Kind("%", {"at_excitation_s": float}, _mass_error, signed=True),
    "grade_rms_pct": Kind("%", {}, _grade_rms),
    "lost_frames": Kind("frames", {}, _lost_frames),
    "latency_p99_ms": Kind("ms", {}, _latency),
    "false_alarms": Kind("alarms", {"alarms": list}, _false_alarms),
    "detection_delay_s": Kind("s", {"fault": str, "alarms": list}, _detection_delay),
    "payload_reacquire_s": Kind("s", {"tolerance_pct": float}, _payload_reacquire),
}


def format_value(criterion: str, value: float) -> str:
    kind = KINDS[criterion]
    if not math.isfinite(value):
        return str(value)
    if kind.signed:
        return f"{value:+.2f}"
    if kind.unit in ("frames", "alarms"):
        return f"{value:.0f}"
    return f"{value:.3f}" if kind.unit == "%" else f"{value:.1f}"


def judge(criterion: Criterion, data: CaseData) -> Verdict:
    kind = KINDS[criterion.name]
    value, note = kind.measure(data, criterion.options)
    if value is None:
        status = NOT_MEASURED
    else:
        status = PASS if (abs(value) if kind.signed else value) <= criterion.limit else FAIL
    return Verdict(criterion.name, status, value, criterion.limit, kind.unit, note)
