"""The dynamometer's absorber, as the bench emulates it: a torque on the crankshaft, set by a speed loop
(TSC1 speed control), taken as commanded (a load-torque command), or ramped off when released.

Explicit state (scipy style): ``step`` takes the command in force and the engine's speed and net torque,
and returns the absorber torque for the next step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

RPM_TO_RADPS = math.pi / 30.0


class AbsorberMode(Enum):
    RELEASED = "released"
    SPEED = "speed"
    TORQUE = "torque"


@dataclass(frozen=True)
class AbsorberSettings:
    inertia_kgm2: float  # what the speed loop accelerates: the engine's rotating parts and the dyno rotor
    speed_tau_s: float = 0.05  # closed-loop speed time constant
    release_ramp_nm_per_s: float = 2000.0  # released: torque falls to zero at this rate
    max_torque_nm: float = 5000.0


class Absorber:
    def __init__(self, settings: AbsorberSettings) -> None:
        self.settings = settings
        self.mode = AbsorberMode.RELEASED
        self.torque_nm = 0.0  # applied to the crankshaft, positive when it loads the engine

    def step(
        self,
        dt: float,
        mode: AbsorberMode,
        engine_rpm: float,
        engine_torque_nm: float,
        speed_rpm: float | None = None,
        torque_nm: float | None = None,
    ) -> float:
        """``speed_rpm`` is the request in SPEED mode, ``torque_nm`` in TORQUE mode."""
        s = self.settings
        self.mode = mode
        if mode is AbsorberMode.SPEED and speed_rpm is not None:
            # Feed-forward of the engine's torque, plus what takes the speed error away in speed_tau_s.
            error = (engine_rpm - speed_rpm) * RPM_TO_RADPS
            target = engine_torque_nm + s.inertia_kgm2 * error / s.speed_tau_s
        elif mode is AbsorberMode.TORQUE and torque_nm is not None:
            target = torque_nm
        else:
            step = s.release_ramp_nm_per_s * dt
            target = self.torque_nm - max(-step, min(step, self.torque_nm))
        self.torque_nm = max(-s.max_torque_nm, min(s.max_torque_nm, target))
        return self.torque_nm
