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
