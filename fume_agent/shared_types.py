"""The types the agent's parts share: what the chain is told about the truck (AgentConfig, filled from
an installation), what it publishes (Estimate) and what it keeps between drives (LearnedState).

They live apart from the algorithms so that outputs, health, economy and checkpoints read them without
importing the estimation chain.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fume_agent.estimators.mass import ParameterState
from fume_agent.estimators.offset import InclinometerOffset, OrientationCheck
from fume_agent.estimators.payload import FilterKind
from fume_agent.tvr import Method


@dataclass(frozen=True)
class AgentConfig:
    driveline_efficiency: float = 0.90
    wheel_rotating_mass_kg: float = (
        0.0  # J_w / r²: the force balance sees it as mass; reported mass excludes it
    )
    prior_mass_kg: float = 10_000.0
    # The tyres' rolling-resistance coefficient from their specification, and how well it is known:
    # the reference that separates an accelerometer's mounting offset from rolling drag.
    tyre_crr: float = 0.008
    tyre_crr_sigma: float = 0.002
    # The hottest a working cooling system holds the coolant at any load it can reject: the wax
    # thermostat regulates from 82 °C to fully open at 92 °C, then the viscous fan clutch engages above
    # 95 °C and holds it there; ET1 reads whole kelvin. The health monitor's over-temperature edge.
    coolant_regulated_max_c: float = 96.0
    # The coolest it holds a warm engine at: the thermostat's start-to-open. Below it the thermostat is
    # shut and only a long unfuelled descent cools the engine further, slowly, through the block; a
    # thermostat stuck open takes it well below at speed. The under-temperature edge.
    coolant_regulated_min_c: float = 82.0
    # The engine-friction check idles at a standstill (below this wheel-based speed) with the brake
    # pedal at least this far down (the transmission frees the engine): installation settings, which a
    # real truck must calibrate (fume_agent/installations.py). The defaults are the emulated trucks'.
    standstill_kph: float = 0.5
    idle_brake_pct: float = 5.2
    # Lighter regularisation than TVR's RMS-optimal default: a derivative that rounds off the
    # peaks after each shift is correlated with the tractive force and biases the mass high
    # (+3 % at α = 0.01 on the transient cycle, +0.6 % at 0.001); the extra noise only averages out.
    tvr_alpha: float = 0.001
    # Speed samples per TVR solve. Live, every sample is solved at once (latency); over a recording,
    # one solve per 20 samples (2 s) does a twentieth of the TVR work and a tenth of the batch
    # overheads, for the same accuracy (mass and grade errors within 0.1 % of one solve per 5).
    speed_batch: int = 20
    # Each window starts from the last one's solution, so a looser stop than the batch default
    # costs nothing in accuracy and bounds the tail of the solve time (latency).
    tvr_tol: float = 1e-6
    # Live, Newton's quadratic convergence from those warm starts: the same estimates with a third of
    # lagged diffusivity's tail (p99 2.7 -> 1.0 ms per solve), which is the latency's tail. Over a
    # recording lagged diffusivity's cheaper iterations win (68,000 against 63,000 frames/s).
    tvr_method: Method = "lagged_diffusivity"
    # The filter whose estimates are published as mass_kg, c1_n, ...; the other's mass goes out
    # as mass_kg/<kind> for comparison. Without an accelerometer only the Kalman filter can follow
    # the grade, so it is used whatever this says.
    mass_filter: FilterKind = "kalman"
    # A stop this long may have been for loading or unloading (see estimators/payload.py). Short,
    # because a stop without a change costs only a candidate filter that is dropped again.
    payload_stop_s: float = 20.0
    # False: estimate grade jointly with mass even where VDC2 is on the bus (for comparison).
    use_accelerometer: bool = True
    # The lightest and heaviest the truck can plausibly be (the installation's curb mass to curb plus 1.5
    # rated payloads): the joint grade filter's mass stays inside it. None: half to twice the prior.
    mass_range_kg: tuple[float, float] | None = None
    # The gain k of the tractive force F = k · F_computed, as one sigma relative to 1: what the engine's
    # torque report, the driveline efficiency and the tyres' rolling radius leave unknown in the force the
    # agent computes from spec sheets. From driving alone only k/m is identified, so k's uncertainty is
    # part of the mass interval until a calibration drive (``calibration``) has measured k.
    tractive_gain_sigma: float = 0.0
    # The truck's total mass on this drive when it is known (a weigh ticket, or empty at curb mass): the
    # drive is then a calibration drive, which learns k and the rolling resistance instead of the mass.
    calibration_mass_kg: float | None = None
    calibration_mass_sigma_kg: float = 0.0  # a weigh ticket's is small; a curb mass's is the spec sheet's
    # k and the rolling resistance learned by an earlier calibration drive of this truck.
    calibration: Calibration | None = None


@dataclass(frozen=True)
class Calibration:
    """What a drive at known mass learned: the tractive gain k (true wheel force over the computed one)
    and the rolling resistance, each with one sigma, and what they were learned from."""

    tractive_gain: float
    tractive_gain_sigma: float
    crr: float
    crr_sigma: float
    mass_kg: float  # the known mass of the calibration drive
    valid_excitation_s: float  # driving that taught it


@dataclass(frozen=True)
class Estimate:
    name: str
    value: float
    t_sim: float  # timestamp of the newest frame used
    t_ref: float  # the instant the value describes
    ci95: tuple[float, float] | None = None


@dataclass(frozen=True)
class LearnedState:
    joint_grade: bool | None
    filters: dict[FilterKind, tuple[ParameterState, np.ndarray, int]]  # state, drift, changes adopted
    samples: int
    accepted: int
    reference_torque_nm: float | None
    engine_inertia_kgm2: float
    friction_points: list[tuple[float, float]]
    inclinometer: InclinometerOffset
    orientation: OrientationCheck
    calibration: Calibration | None = None  # in force: from an earlier drive, or learned on this one
