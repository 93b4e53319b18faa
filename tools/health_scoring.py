"""Score the health monitor's alarms against the truth stream: detection delay after a fault's onset,
in seconds of simulation and of driving, and false alarms (alarms raised where nothing was wrong)."""

from __future__ import annotations

import math

import numpy as np

from fume_agent.health.monitor import CHANNELS, FALSE_ALARM_MARGIN, HORIZON_S
from fume_hil.streams import Sample

ALARMS = tuple(spec.name for spec in CHANNELS)
DRIVING_MPS = 0.5  # the truck counts as driving above this (truth speed)


def raises(health: dict[str, list[Sample]], name: str) -> list[Sample]:
    """The samples at which alarm ``name`` went from off to on."""
    out, on = [], False
    for sample in health.get(name, []):
        if sample.value >= 0.5 and not on:
            out.append(sample)
        on = sample.value >= 0.5
    return out


def alarm_time(sample: Sample) -> float:
    return float(sample.extra.get("t_ref", sample.t_sim))


def fault_onset_s(truth: dict[str, list[Sample]], fault: str) -> float:
    return float(truth[f"fault/{fault}"][0].extra["onset_s"])


def driving_seconds(truth: dict[str, list[Sample]], start: float, end: float) -> float:
    """Seconds in [start, end] the truck was moving, from the truth speed stream (10 Hz)."""
    samples = truth["speed_mps"]
    t = np.array([s.t_sim for s in samples])
    v = np.array([s.value for s in samples])
    inside = (t >= start) & (t < end)
    dt = np.diff(t, append=t[-1])
    return float(np.sum(dt[inside & (v > DRIVING_MPS)]))


def detection(
    truth: dict[str, list[Sample]], health: dict[str, list[Sample]], fault: str, alarms: tuple[str, ...]
) -> tuple[float, float, str]:
    """(delay in s, delay in s of driving, which alarm) of the first of ``alarms`` raised at or after the
    fault's onset; infinities and "" if none was."""
    onset = fault_onset_s(truth, fault)
    first = min(
        ((alarm_time(s), name) for name in alarms for s in raises(health, name) if alarm_time(s) >= onset),
        default=None,
    )
    if first is None:
        return math.inf, math.inf, ""
    return first[0] - onset, driving_seconds(truth, onset, first[0]), first[1]


def false_alarms(health: dict[str, list[Sample]], before_s: float = math.inf) -> dict[str, int]:
    """Alarms raised before ``before_s`` (the whole run for a healthy one), per alarm."""
    return {name: sum(alarm_time(s) < before_s for s in raises(health, name)) for name in ALARMS}


def information_bound(
    truth: dict[str, list[Sample]], health: dict[str, list[Sample]], onset: float, alarms: tuple[str, ...]
) -> float:
    """Lorden's lower bound on the detection delay, in seconds of driving, of any detector with the
    monitor's false-alarm rate that sees the residuals of ``alarms`` (the least over them); inf when
    none shifted in the fault's direction after ``onset``.

    Per block, a shift of δ block standard deviations carries δ²/2 nats of Kullback-Leibler information,
    and no detector whose in-control run length is ARL0 blocks can find the shift in fewer than
    ln(ARL0) / (δ²/2) blocks on average (Lorden 1971; the CUSUM attains it as ARL0 grows). δ is the mean
    of the channel's own block z-scores after onset, so the bound holds for the residual as the monitor
    forms it (its sensors, its model's errors, its qualifying rule); blocks are turned into driving
    seconds at the drive's rate of qualifying blocks after onset. No detector on blocks can answer
    before the first block after onset closes, so the bound is never less than one block. For a fault
    that drifts (a stuck thermostat's temperature) rather than steps it is a step's bound at the drift's
    mean, not a limit on the drift's own time to show."""
    spec_of = {spec.name: spec for spec in CHANNELS}
    end = truth["speed_mps"][-1].t_sim
    driving = driving_seconds(truth, onset, end)
    best = math.inf
    for name in alarms:
        z = [s.value for s in health.get(f"residual/{name}", []) if alarm_time(s) >= onset]
        shift = float(np.mean(z)) if z else 0.0
        if shift <= 0 or driving <= 0:
            continue
        spec = spec_of[name]
        arl0_blocks = FALSE_ALARM_MARGIN * len(CHANNELS) * HORIZON_S / spec.block_s
        blocks = max(math.log(arl0_blocks) / (shift * shift / 2), 1.0)
        best = min(best, blocks * driving / len(z))
    return best
