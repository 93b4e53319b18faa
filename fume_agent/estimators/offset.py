"""The longitudinal accelerometer's mounting offset.

An accelerometer pitched by δ on its bracket reads a_s = dv/dt + g·sin α + b with b ≈ g·δ. The grade
filter cannot tell b from road (it integrates a_s against wheel speed, and b is as steady as a long
grade), and in the force balance b sits beside rolling resistance: fed the filter's grade, the mass
filter's C1/m comes out as C_rr·g − b. Mass is unaffected; grade and C1 are not. Two references
separate b:

- an inclinometer (SSI pitch, where the bus has one): b is the filter's g·sin α less g·sin(pitch),
  averaged over :data:`INCLINOMETER_TIME_S`;
- the tyres' rolling-resistance coefficient, known from their specification to ±σ: b is
  C_rr·g − C1/m, weighted by how well the specification and the identified C1/m are known.

Grade and C1 are published with b taken off; the mass filter keeps the uncorrected grade, so its
C1/m stays the observation of C_rr·g − b that the second reference reads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

G = 9.80665
INCLINOMETER_TIME_S = 120.0
# The offset's prior: the bracket and the frame rail it sits on are square to about ±1° (two sigma),
# and an automotive MEMS accelerometer's zero-g offset over temperature is about ±0.05 m/s² (one
# sigma) after its ECU's trim [U].
MOUNTING_SIGMA_MPS2 = math.hypot(G * math.radians(0.5), 0.05)


@dataclass(frozen=True)
class InclinometerOffset:
    offset_mps2: float = 0.0
    t: float = -math.inf
    weight: float = 0.0  # seconds of averaging so far, saturating at INCLINOMETER_TIME_S


def inclinometer_update(
    state: InclinometerOffset, t: float, filter_specific_grade_mps2: float, pitch_deg: float
) -> InclinometerOffset:
    """Fold in one comparison at time t of the grade filter's g·sin α with the inclinometer's pitch."""
    difference = filter_specific_grade_mps2 - G * math.sin(math.radians(pitch_deg))
    dt = 0.0 if not math.isfinite(state.t) else max(t - state.t, 0.0)
    weight = min(state.weight + dt, INCLINOMETER_TIME_S)
    share = 1.0 if state.weight == 0.0 else dt / max(weight, 1e-9)
    return InclinometerOffset(state.offset_mps2 + share * (difference - state.offset_mps2), t, weight)


def offset_from_rolling_resistance(
    c1_per_mass: float, c1_per_mass_var: float, crr: float, crr_sigma: float
) -> tuple[float, float]:
    """Offset and its standard deviation from the identified C1/m against the tyres' C_rr.

    The identified C1/m = C_rr·g − b; with b ~ N(0, MOUNTING_SIGMA²) and C_rr ~ N(crr, crr_sigma²) a
    priori, this is b's posterior mean and deviation."""
    prior_var = MOUNTING_SIGMA_MPS2**2
    rolling_var = (crr_sigma * G) ** 2 + max(c1_per_mass_var, 0.0)
    share = prior_var / (prior_var + rolling_var)
    return share * (crr * G - c1_per_mass), math.sqrt(share * rolling_var)


# Orientation: an accelerometer along the direction of travel reads dv/dt plus gravity's share, so
# regressed on the speed derivative its slope is about 1 (the road's grade is nearly uncorrelated with
# the truck's accelerations); pitched by δ it is cos δ, sideways 0, backwards −1.
MIN_ORIENTATION_ACCEL_MPS2 = 0.15  # only clear accelerations say anything about the slope
ORIENTATION_SAMPLES = 300
MIN_ORIENTATION_SLOPE = 0.5  # below: pitched more than 60°, sideways or backwards


@dataclass(frozen=True)
class OrientationCheck:
    cross: float = 0.0  # Σ a·a_s
    square: float = 0.0  # Σ a²
    samples: int = 0


def orientation_update(state: OrientationCheck, accel: float, specific_force: float) -> OrientationCheck:
    """Fold in one instant's speed derivative ``accel`` and accelerometer reading (m/s²)."""
    if abs(accel) < MIN_ORIENTATION_ACCEL_MPS2:
        return state
    return OrientationCheck(
        state.cross + accel * specific_force, state.square + accel * accel, state.samples + 1
    )


def misoriented(state: OrientationCheck) -> bool:
    """Whether enough clear accelerations show the accelerometer not measuring along the travel."""
    return state.samples >= ORIENTATION_SAMPLES and state.cross < MIN_ORIENTATION_SLOPE * state.square
