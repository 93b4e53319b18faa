"""Score estimate streams against truth: mass error, grade RMS, convergence time, gaps and latency.

Live streams are aligned on wall-clock time (truth ``t_wall``; an estimate's ``t_ref``, a receive
timestamp); replayed ones on simulation time (truth ``t_sim``; ``t_ref`` from frame timestamps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fume_hil.streams import Sample

MASS_TOLERANCE = 0.05
GRADE_WARMUP_S = 10.0


@dataclass(frozen=True)
class Score:
    final_mass_error_pct: float
    mass_converged_after_s: float  # since the first estimate; inf if never within tolerance to the end
    mass_within_2pct_after_s: float
    grade_rms_pct: float  # in percent grade, after GRADE_WARMUP_S
    max_estimate_gap_s: float
    estimates: int
    latency_p50_ms: float
    latency_p99_ms: float

    def describe(self) -> str:
        return (
            f"final mass error {self.final_mass_error_pct:+.2f} %, "
            f"mass within {100 * MASS_TOLERANCE:.0f} % from {self.mass_converged_after_s:.1f} s on "
            f"(within 2 % from {self.mass_within_2pct_after_s:.1f} s), "
            f"grade RMS error {self.grade_rms_pct:.3f} % grade, "
            f"longest gap between estimates {self.max_estimate_gap_s:.2f} s, "
            f"frame-to-estimate latency p50 {self.latency_p50_ms:.1f} ms / p99 {self.latency_p99_ms:.1f} ms"
        )


def _truth_series(samples: list[Sample], live: bool) -> tuple[np.ndarray, np.ndarray]:
    t = np.array([s.t_wall if live else s.t_sim for s in samples])
    v = np.array([s.value for s in samples])
    order = np.argsort(t, kind="stable")
    return t[order], v[order]


def _estimate_series(samples: list[Sample]) -> tuple[np.ndarray, np.ndarray]:
    t = np.array([float(s.extra.get("t_ref", s.t_sim)) for s in samples])
    v = np.array([s.value for s in samples])
    return t, v


def convergence_time(t: np.ndarray, relative_error: np.ndarray, tolerance: float) -> float:
    """Time from the first sample after which the error stays within tolerance to the end."""
    outside = np.flatnonzero(~(np.abs(relative_error) <= tolerance))
    if outside.size == 0:
        return 0.0
    if outside[-1] == len(t) - 1:
        return math.inf
    return float(t[outside[-1] + 1] - t[0])


def score(truth: dict[str, list[Sample]], estimates: dict[str, list[Sample]], live: bool) -> Score:
    """``truth`` and ``estimates`` map stream names to samples; needs mass_kg and grade in both."""
    mass_t, mass_est = _estimate_series(estimates["mass_kg"])
    truth_mass_t, truth_mass = _truth_series(truth["mass_kg"], live)
    mass_true = np.interp(mass_t, truth_mass_t, truth_mass)
    mass_error = (mass_est - mass_true) / mass_true
    grade_t, grade_est = _estimate_series(estimates["grade"])
    truth_grade_t, truth_grade = _truth_series(truth["grade"], live)
    inside = (grade_t >= grade_t[0] + GRADE_WARMUP_S) & (grade_t <= truth_grade_t[-1])
    grade_error = grade_est[inside] - np.interp(grade_t[inside], truth_grade_t, truth_grade)
    # Gaps between consecutive estimates while truth was flowing: wall time live, data time replayed.
    truth_end = max(s.t_wall if live else s.t_sim for s in truth["mass_kg"])
    arrival = sorted(
        s.t_wall if live else float(s.extra.get("t_ref", s.t_sim))
        for stream in estimates.values()
        for s in stream
    )
    arrival = [t for t in arrival if t <= truth_end]
    gaps = np.diff(arrival) if len(arrival) > 1 else np.array([math.inf])
    latency = (
        np.array([1e3 * (s.t_wall - s.t_sim) for s in estimates["grade"]]) if live else np.array([math.nan])
    )
    return Score(
        final_mass_error_pct=100 * float(mass_error[-1]),
        mass_converged_after_s=convergence_time(mass_t, mass_error, MASS_TOLERANCE),
        mass_within_2pct_after_s=convergence_time(mass_t, mass_error, 0.02),
        grade_rms_pct=100 * float(np.sqrt(np.mean(grade_error**2))) if grade_error.size else math.nan,
        max_estimate_gap_s=float(gaps.max()),
        estimates=sum(len(stream) for stream in estimates.values()),
        latency_p50_ms=float(np.percentile(latency, 50)),
        latency_p99_ms=float(np.percentile(latency, 99)),
    )


def by_name(samples: list[Sample]) -> dict[str, list[Sample]]:
    streams: dict[str, list[Sample]] = {}
    for sample in samples:
        streams.setdefault(sample.name, []).append(sample)
    return streams


def _values(samples: list[Sample]) -> tuple[np.ndarray, np.ndarray]:
    return _estimate_series(samples)


def mass_error_at_excitation(
    truth: dict[str, list[Sample]],
    estimates: dict[str, list[Sample]],
    marks_s: tuple[float, ...],
    name: str = "mass_kg",
    since_s: float = -math.inf,
) -> list[float]:
    """Mass error (%) of ``name`` when the agent's valid excitation, counted from ``since_s`` (simulation
    time), first reaches each mark; NaN where it never does. Replayed streams."""
    truth_t, truth_mass = _truth_series(truth["mass_kg"], live=False)
    excitation_t, excitation = _values(estimates["valid_excitation_s"])
    after = excitation_t >= since_s
    if not after.any():
        return [math.nan] * len(marks_s)
    excitation_t, excitation = excitation_t[after], excitation[after] - excitation[after][0]
    mass_t, mass = _values(estimates[name])
    errors = []
    for mark in marks_s:
        reached = np.flatnonzero(excitation >= mark)
        if reached.size == 0:
            errors.append(math.nan)
            continue
        at = excitation_t[reached[0]]
        i = min(np.searchsorted(mass_t, at), len(mass_t) - 1)
        true = np.interp(mass_t[i], truth_t, truth_mass)
        errors.append(100 * float(mass[i] / true - 1))
    return errors


def grade_rms_pct(
    truth: dict[str, list[Sample]], estimates: dict[str, list[Sample]], at: str = "t_ref"
) -> float:
    """RMS grade error (percent grade) after GRADE_WARMUP_S, replayed streams, each estimate against the
    truth at the time it refers to (``at="t_ref"``) or at the time it was published (``"t_sim"``: what a
    live user of the estimate gets, the filter's lag included)."""
    ref_t, grade = _values(estimates["grade"])
    grade_t = ref_t if at == "t_ref" else np.array([s.t_sim for s in estimates["grade"]])
    truth_t, true = _truth_series(truth["grade"], live=False)
    inside = ref_t >= ref_t[0] + GRADE_WARMUP_S
    return 100 * float(np.sqrt(np.mean((grade[inside] - np.interp(grade_t[inside], truth_t, true)) ** 2)))


def publish_lag_s(estimates: dict[str, list[Sample]], name: str = "grade") -> float:
    """Median time from the instant an estimate refers to (``t_ref``) to its publication (``t_sim``)."""
    ref_t, _ = _values(estimates[name])
    return float(np.median(np.array([s.t_sim for s in estimates[name]]) - ref_t))


def interval_at_excitation(
    truth: dict[str, list[Sample]],
    estimates: dict[str, list[Sample]],
    mark_s: float | None = None,
    name: str = "mass_kg",
) -> tuple[bool, float]:
    """Whether the published 95 % interval of ``name`` covers the true mass, and its half-width in % of
    the truth, when valid excitation first reaches ``mark_s`` (None: the last estimate). Replayed streams;
    (False, NaN) when the mark is never reached or the estimate carries no interval."""
    samples = estimates[name]
    index = len(samples) - 1
    if mark_s is not None:
        excitation_t, excitation = _values(estimates["valid_excitation_s"])
        reached = np.flatnonzero(excitation - excitation[0] >= mark_s)
        if reached.size == 0:
            return False, math.nan
        mass_t, _ = _values(samples)
        index = min(int(np.searchsorted(mass_t, excitation_t[reached[0]])), index)
    sample = samples[index]
    ci95 = sample.extra.get("ci95")
    if ci95 is None:
        return False, math.nan
    truth_t, truth_mass = _truth_series(truth["mass_kg"], live=False)
    true = float(np.interp(float(sample.extra.get("t_ref", sample.t_sim)), truth_t, truth_mass))
    low, high = float(ci95[0]), float(ci95[1])
    return low <= true <= high, 100 * (high - low) / 2 / true


@dataclass(frozen=True)
class PayloadChange:
    changed_s: float
    moved_off_s: float
    mass_kg: float


def payload_changes(truth: dict[str, list[Sample]]) -> list[PayloadChange]:
    """Each change of the true mass, with when the truck moved off again afterwards."""
    truth_t, truth_mass = _truth_series(truth["mass_kg"], live=False)
    speed_t, speed = _truth_series(truth["speed_mps"], live=False)
    changes = []
    for index in np.flatnonzero(np.diff(truth_mass)) + 1:
        moving = np.flatnonzero((speed_t > truth_t[index]) & (speed > 0.5))
        if moving.size:
            changes.append(
                PayloadChange(float(truth_t[index]), float(speed_t[moving[0]]), float(truth_mass[index]))
            )
    return changes


def reacquisition_s(
    change: PayloadChange, estimates: dict[str, list[Sample]], tolerance: float, name: str = "mass_kg"
) -> float:
    """Seconds of driving from moving off after ``change`` until the estimate stays within ``tolerance``
    of the new mass to the end of the run; inf if it never does."""
    mass_t, mass = _values(estimates[name])
    inside = mass_t >= change.moved_off_s
    if not inside.any():
        return math.inf
    error = mass[inside] / change.mass_kg - 1
    return convergence_time(mass_t[inside], error, tolerance) + float(mass_t[inside][0] - change.moved_off_s)
