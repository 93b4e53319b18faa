"""A driver model: speed-trace feedforward plus PI on the speed error, giving pedal and brake commands.

The driver knows the nominal vehicle (mass, resistance, driveline) and sees the road ahead, as a
professional test driver would; what it cannot do is react instantly, so the pedals are rate limited.

Through its view of the plant (its parameters and latest outputs, the emulation's state dict), the
driver also feels what an experienced driver of that truck feels: how hard the engine is to spin up in
the current gear, how much of the pedal the engine's own friction takes, and how much the open torque
converter multiplies.

Told to follow fuel-economy advice (``follow``), the driver holds the trace's speed at most at the
advised cruise speed, reaching it from above by lifting off (never by braking), and accelerates at
most at the advised rate, which with an automatic means a lighter pedal and earlier upshifts. Given
the same advice at the same simulation times, it drives the same.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from emulator.cycles import DriveCycle

G = 9.80665


@dataclass(frozen=True)
class DriverGains:
    kp: float = 0.8  # (m/s²) per (m/s) of speed error
    ki: float = 0.15  # (m/s²) per (m) of integrated error
    integral_limit_mps2: float = 0.6  # anti-windup: the integral corrects the model, it doesn't drive
    preview_s: float = 0.6  # look ahead on the trace, like a driver reading the road
    pedal_rate_per_s: float = 2.5
    brake_rate_per_s: float = 3.0
    standstill_brake: float = 0.25
    standstill_margin: float = 1.5  # at a stop, brake this many times the converter's creep force
    brake_deadband_g: float = 0.015
    # How fast an advised lower cruise speed is approached: less than road load and engine drag give
    # with the pedal up at cruise, so the brakes stay off.
    coast_decel_mps2: float = 0.3


@dataclass(frozen=True)
class NominalVehicle:
    mass_kg: float
    c1_n: float
    c2_n_per_mps: float
    c3_n_per_mps2: float
    max_brake_force_n: float


class Driver:
    def __init__(
        self,
        cycle: DriveCycle,
        vehicle: NominalVehicle,
        plant: Mapping[str, float],
        gains: DriverGains | None = None,
    ) -> None:
        self.cycle = cycle
        self.vehicle = vehicle
        self.gains = gains or DriverGains()
        self.plant = plant
        self._integral = 0.0
        self.target = cycle.speed_at(0.0)  # the trace's speed at the last command
        self.pedal = 0.0
        # A cycle that starts at rest starts with the foot on the brake: the idling converter creeps.
        self.brake = self.gains.standstill_brake if cycle.speed_at(0.0) < 0.05 else 0.0
        self.speed_cap_mps = math.inf  # advised cruise speed
        self.accel_limit_mps2 = math.inf  # advised acceleration
        self._cap_now = math.inf  # the cap as it comes down toward the advised speed
        self._reference: float | None = None

    @property
    def advised(self) -> bool:
        return math.isfinite(self.speed_cap_mps) or math.isfinite(self.accel_limit_mps2)

    def follow(self, speed_cap_mps: float | None = None, accel_limit_mps2: float | None = None) -> None:
        """Take advice from now on: a cruise speed not to exceed, an acceleration not to exceed."""
        if speed_cap_mps is not None:
            self.speed_cap_mps = speed_cap_mps
            self._cap_now = math.inf  # restarts from the speed the truck is at
        if accel_limit_mps2 is not None:
            self.accel_limit_mps2 = accel_limit_mps2

    def _reference_speed(self, t: float, dt: float, speed: float) -> float:
        """The speed to follow now: the trace's, under the advised cap and acceleration."""
        trace = self.cycle.speed_at(t)
        if not self.advised:
            return trace
        self._cap_now = max(
            self.speed_cap_mps, min(self._cap_now, speed + 0.5) - self.gains.coast_decel_mps2 * dt
        )
        reference = min(trace, self._cap_now)
        if self._reference is not None:
            reference = min(reference, self._reference + self.accel_limit_mps2 * dt)
        self._reference = reference
        return reference

    def _reference_accel(self, t: float) -> float:
        """The acceleration the pedals prepare for, read `preview_s` ahead on the trace (capped)."""
        ahead = self.gains.preview_s
        later, earlier = self.cycle.speed_at(t + ahead + 0.5), self.cycle.speed_at(t + ahead - 0.5)
        if not self.advised:
            return later - earlier
        return min(min(later, self._cap_now) - min(earlier, self._cap_now), self.accel_limit_mps2)

    def command(self, t: float, dt: float, speed: float, grade: float) -> tuple[float, float]:
        """Pedal and brake (each 0..1) for the next step, given the current speed and the road."""
        g, veh = self.gains, self.vehicle
        # The acceleration is read ahead, by the pedals' and the engine's lag; the speed is compared
        # with the trace now (aiming at the speed ahead would lead the trace by the preview time).
        target = self.target = self._reference_speed(t, dt, speed)
        trace_accel = self._reference_accel(t)
        error = target - speed
        accel_cmd = trace_accel + g.kp * error + g.ki * self._integral
        resistance = veh.c1_n + veh.c2_n_per_mps * speed + veh.c3_n_per_mps2 * speed * speed
        force = self._inertial_mass() * accel_cmd + veh.mass_kg * G * math.sin(math.atan(grade))
        force += resistance if speed > 0.05 else 0.0

        stopped = target < 0.05 and speed < 0.3
        if stopped:
            pedal_goal, brake_goal = 0.0, self._standstill_brake()
            self._integral = 0.0
        elif force >= 0:
            pedal_goal = self._pedal_for(force)
            brake_goal = 0.0
        else:
            # Small decelerations come from engine drag alone; the brakes only take the rest. Off the
            # throttle, a wheel force that still pushes is the open converter creeping: brake that too.
            pedal_goal = 0.0
            creep = self._creep_force()
            drag = 0.0 if creep > 0 else g.brake_deadband_g * veh.mass_kg * G
            brake_goal = max(0.0, -force + creep - drag) / veh.max_brake_force_n
        # Conditional integration: no wind-up while the vehicle can't follow (pedal or brake saturated,
        # or the transmission cuts the torque for a shift); the clamp bounds what a long miss stores.
        saturated = pedal_goal > 1.0 or brake_goal > 1.0
        shifting = self.plant["shift_in_progress"] > 0
        if not (stopped or saturated or shifting):
            limit = g.integral_limit_mps2 / g.ki
            self._integral = max(-limit, min(limit, self._integral + error * dt))
        self.pedal = _approach(self.pedal, min(pedal_goal, 1.0), g.pedal_rate_per_s * dt)
        self.brake = _approach(self.brake, min(brake_goal, 1.0), g.brake_rate_per_s * dt)
        return self.pedal, self.brake

    def _inertial_mass(self) -> float:
        """Mass to accelerate: the vehicle plus wheels plus the engine spun through the overall ratio.

        The engine counts open converter or not: near coupling it must speed up with the turbine, and
        in a deep first gear (overall ratio ~70) its inertia outweighs the truck several times over.
        """
        p = self.plant
        r = p["wheel_radius_m"]
        k = p["gear_ratio"] * p["final_drive"] / r
        return self.vehicle.mass_kg + p["wheel_inertia_kgm2"] / (r * r) + p["engine_inertia_kgm2"] * k * k

    def _pedal_for(self, force: float) -> float:
        """Pedal that gives `force` at the wheels; may exceed 1 (the engine can't)."""
        p = self.plant
        # The pedal scales the indicated torque (full load plus friction at this speed); the friction
        # comes off before anything reaches the converter, which multiplies while it slips.
        ref = p["ref_torque_nm"] / 100.0
        k = p["gear_ratio"] * p["final_drive"] * p["driveline_efficiency"] / p["wheel_radius_m"]
        torque = force / (k * self._torque_ratio()) + p["friction_torque_pct"] * ref
        return torque / max(p["max_available_pct"] * ref, 1.0)

    def _torque_ratio(self) -> float:
        """Converter torque ratio at the current speed ratio (1 locked or coupled)."""
        p = self.plant
        n_pump, n_turbine = p["engine_speed_rpm"], p["turbine_speed_rpm"]
        if p["lockup_engaged"] or n_pump <= 0 or n_turbine >= n_pump:
            return 1.0
        stall, coupling = p["converter_stall_ratio"], p["converter_coupling_sr"]
        return max(1.0, stall - (stall - 1.0) * (n_turbine / n_pump) / coupling)

    def _creep_force(self) -> float:
        """Wheel force the idling engine pushes through the open converter with the throttle up, N."""
        if self.pedal > 0:
            return 0.0
        return max(self.plant["wheel_force_n"], 0.0)

    def _standstill_brake(self) -> float:
        """Enough brake to hold the truck against the converter's creep until it has stopped."""
        g = self.gains
        creep = g.standstill_margin * self._creep_force() / self.vehicle.max_brake_force_n
        return min(1.0, max(g.standstill_brake, creep))


def _approach(current: float, goal: float, max_step: float) -> float:
    return current + max(-max_step, min(max_step, goal - current))
