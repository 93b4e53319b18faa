"""Residuals of the engine's torque: against the learned road load, and against friction when unloaded.

Friction wear (accessories, bearings, hub) makes the engine burn more indicated torque (EEC1 SPN 513)
for the same wheel force, while EEC3's nominal friction (SPN 514) is the ECU's calibration and does
not know about it. Both residuals are in percent of the reference torque, the unit EEC1 reports in.

``force_balance``: the torque EEC1 reports, less nominal friction, against what the road load asks
for, (m + m_rot)·a + C1 + C2·v + C3·v² + m·g·sin α through the driveline, plus the engine's own
inertia. The mass and resistance come from the agent's estimator, frozen once it has learned enough:
the estimator itself keeps adapting and would slowly take any wear into C1. The accelerometer's
mounting offset is frozen with them: the published grade has the current offset estimate taken out
and the published C1 the same offset put in, so a frozen C1 against a current grade would be off by
m·Δoffset, and the offset estimate drifts as it, too, takes in wear (more torque for the same
motion looks like a downhill bias).

Where the bus has a slope sensor (SSI), its pitch is the grade instead: the accelerometer's grade
carries the accelerometer's noise and vibration, which make up much of a block's spread. On the
MRAP's VECTO regional drives the calibrated block standard deviation falls from 0.23-0.38 % of
reference torque to 0.19-0.25 %. The slope sensor's grade has no accelerometer offset in it, so none
is taken out (offset 0). Against the frozen load that leaves C1 − m·b_L: C1 less the mass times the
accelerometer's true offset when the load was learned. That is a constant the calibration
absorbs, and one that a later offset estimate, or a later accelerometer fault, does not move.

``engine_friction``: standing still on the brake, with the accelerator up, the transmission lets the
engine idle free, so indicated torque is the friction (and accessories) alone: EEC1 against EEC3
directly, with no vehicle model in between.

The learned mass and C1 are known to within their confidence intervals, and the channel's
calibration only absorbs their error where it calibrated: :func:`force_balance_sensitivity` gives
the channel the residual's sensitivity to each, so that it can widen a block's healthy spread by how
far the block's grade, acceleration and gear are from the calibration's.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from fume_agent.estimators.road_load import G, RoadLoad


class ForceSample(NamedTuple):
    """What one force-balance sample was computed from, kept for re-judging under a new reference."""

    t: float
    accel: float
    speed: float
    grade: float
    torque_pct: float
    rpm: float
    reference_nm: float
    engine_inertia_kgm2: float
    accel_offset_mps2: float


def force_balance_residual(
    load: RoadLoad,
    accel: float,
    speed: float,
    grade: float,
    torque_pct: float,
    friction_pct: float,
    rpm: float,
    reference_nm: float,
    engine_inertia_kgm2: float,
    efficiency: float,
    rotating_kg: float,
    accel_offset_mps2: float = 0.0,
) -> float:
    """Reported net torque less the torque the road load asks for, in percent of reference torque.

    Locked in gear the engine turns at ω = k·v (k = ω/v), so wheel force F = T·k·η less J_e·k²·a."""
    ratio = rpm * (2 * math.pi / 60) / speed
    force = load.force(speed, grade, accel, rotating_kg, accel_offset_mps2)
    force += engine_inertia_kgm2 * ratio * ratio * accel
    required_pct = 100.0 * force / (ratio * efficiency * reference_nm)
    return torque_pct - friction_pct - required_pct


def force_balance_sensitivity(
    accel: float, speed: float, grade: float, rpm: float, reference_nm: float, efficiency: float
) -> np.ndarray:
    """How much the residual moves per kilogram of mass error and per newton of constant-force error
    (C1, or the accelerometer offset times the mass), in percent of reference torque: the directions
    in which the learned road load is least certain."""
    wheel_force_per_pct = rpm * (2 * math.pi / 60) / speed * efficiency * reference_nm / 100.0
    inertial_and_weight = accel + G * math.sin(math.atan(grade))
    return np.array([inertial_and_weight, 1.0]) / wheel_force_per_pct


def engine_friction_residual(torque_pct: float, friction_pct: float) -> float:
    """Indicated torque of the free-idling engine less its nominal friction, in percent."""
    return torque_pct - friction_pct
