"""A driver model: speed-trace feedforward plus PI on the speed error, giving pedal and brake commands.

The driver knows the nominal vehicle (mass, resistance, driveline) and sees the road ahead, as a
professional test driver would; what it cannot do is react instantly, so the pedals are rate limited.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from emulator.cycles import DriveCycle

G = 9.80665


@dataclass(frozen=True)
class DriverGains:
    kp: float = 0.8  # (m/s²) per (m/s) of speed error
    ki: float = 0.15  # (m/s²) per (m) of integrated error
    preview_s: float = 0.6  # look ahead on the trace, like a driver reading the road
    pedal_rate_per_s: float = 2.5
    brake_rate_per_s: float = 3.0
    standstill_brake: float = 0.25
    brake_deadband_g: float = 0.015


@dataclass(frozen=True)
class NominalVehicle:
    mass_kg: float
    c1_n: float
    c2_n_per_mps: float
    c3_n_per_mps2: float
    max_brake_force_n: float


class Driver:
    def __init__(self, cycle: DriveCycle, vehicle: NominalVehicle, gains: DriverGains | None = None) -> None:
        self.cycle = cycle
        self.vehicle = vehicle
        self.gains = gains or DriverGains()
        self._integral = 0.0
        self.pedal = 0.0
        self.brake = 0.0

    def command(
        self, t: float, dt: float, speed: float, grade: float, max_wheel_force_n: float
    ) -> tuple[float, float]:
        """Pedal and brake (each 0..1) for the next step, given the current speed and the road."""
        g, veh = self.gains, self.vehicle
        target = self.cycle.speed_at(t + g.preview_s)
        trace_accel = self.cycle.speed_at(t + g.preview_s + 0.5) - self.cycle.speed_at(t + g.preview_s - 0.5)
        error = target - speed
        accel_cmd = trace_accel + g.kp * error + g.ki * self._integral
        resistance = veh.c1_n + veh.c2_n_per_mps * speed + veh.c3_n_per_mps2 * speed * speed
        force = veh.mass_kg * (accel_cmd + G * math.sin(math.atan(grade))) + (
            resistance if speed > 0.05 else 0.0
        )

        if target < 0.05 and speed < 0.3:
            pedal_goal, brake_goal = 0.0, g.standstill_brake
            self._integral = 0.0
        elif force >= 0:
            pedal_goal = force / max(max_wheel_force_n, 1.0)
            brake_goal = 0.0
        else:
            # Small decelerations come from engine drag alone; the brakes only take the rest.
            pedal_goal = 0.0
            brake_goal = max(0.0, -force - g.brake_deadband_g * veh.mass_kg * G) / veh.max_brake_force_n
        saturated = pedal_goal > 1.0 or brake_goal > 1.0
        if not saturated:  # conditional integration: no wind-up while the vehicle can't follow
            self._integral += error * dt
        self.pedal = _approach(self.pedal, min(pedal_goal, 1.0), g.pedal_rate_per_s * dt)
        self.brake = _approach(self.brake, min(brake_goal, 1.0), g.brake_rate_per_s * dt)
        return self.pedal, self.brake


def _approach(current: float, goal: float, max_step: float) -> float:
    return current + max(-max_step, min(max_step, goal - current))
