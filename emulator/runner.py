"""The emulation loop: cycle → driver → plant → virtual ECUs → bus, with truth beside it.

Simulation time is the emulator's. In real time the loop paces to the wall clock on absolute
deadlines (never accumulating sleep error) and measures how late each tick's frames went out; as
fast as possible it stamps frames with simulation time for a bus log.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from bus_profiles import BusProfile
from emulator.cycles import DriveCycle
from emulator.driver import Driver, NominalVehicle
from emulator.ecus import address_claim, build_groups, ecu_name
from emulator.plant.base import Plant
from emulator.sinks import FrameSink, TruthSink
from emulator.vehicles import VehicleProfile
from fume_hil.j1939.transport import bam_frames

G = 9.80665
TRUTH_PERIOD_S = 0.1
STATS_PERIOD_S = 1.0  # bus load and schedule lateness, published beside the truth


@dataclass(frozen=True)
class RunSettings:
    vehicle: VehicleProfile
    bus_profile: BusProfile
    cycle: DriveCycle
    payload_kg: float
    seed: int
    step_s: float = 0.01
    duration_s: float | None = None

    @property
    def mass_kg(self) -> float:
        return self.vehicle.curb_mass_kg + self.payload_kg

    @property
    def end_s(self) -> float:
        return min(self.duration_s or math.inf, self.cycle.duration_s)


@dataclass
class RunSummary:
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    frames: int = 0
    bits: int = 0
    send_errors: int = 0
    fuel_used_l: float = 0.0
    distance_m: float = 0.0
    speed_rms_error_mps: float = 0.0
    lateness_ms: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def bus_load(self) -> float:
        return self.bits / max(self.sim_time_s, 1e-9)

    def describe(self, bitrate: int) -> str:
        lines = [
            f"simulated {self.sim_time_s:.1f} s in {self.wall_time_s:.1f} s "
            f"({self.sim_time_s / max(self.wall_time_s, 1e-9):.1f}x real time)",
            f"frames {self.frames} ({self.frames / max(self.sim_time_s, 1e-9):.0f}/s), "
            f"bus load {100 * self.bus_load / bitrate:.1f} % of {bitrate // 1000} kbit/s, "
            f"send errors {self.send_errors}",
            f"distance {self.distance_m / 1000:.2f} km, fuel {self.fuel_used_l:.2f} L, "
            f"speed trace RMS error {3.6 * self.speed_rms_error_mps:.2f} km/h",
        ]
        if self.lateness_ms.size:
            p50, p99 = np.percentile(self.lateness_ms, [50, 99])
            lines.append(
                f"schedule lateness p50 {p50:.3f} ms, p99 {p99:.3f} ms, max {self.lateness_ms.max():.3f} ms"
            )
        return "\n".join(lines)


class Emulation:
    def __init__(self, settings: RunSettings, plant: Plant) -> None:
        self.settings = settings
        self.plant = plant
        vehicle = settings.vehicle
        params = dict(vehicle.plant_parameters)
        params["mass_kg"] = settings.mass_kg
        params["initial_speed_mps"] = settings.cycle.speed_at(0.0)
        self.parameters = params
        plant.initialize(params)
        self.names = plant.output_names
        self.state: dict[str, float] = dict(params)
        self.state.update(plant.read_dict())
        self.state.update(accel_pedal=0.0, brake_pedal=0.0, grade=settings.cycle.grade_at_distance(0.0))
        self.rng = np.random.default_rng(settings.seed)
        self.groups = build_groups(settings.bus_profile)
        c1 = params["crr"] * settings.mass_kg * G
        self.driver = Driver(
            settings.cycle,
            NominalVehicle(
                settings.mass_kg,
                c1,
                params["c2_n_per_mps"],
                0.5 * params["air_density"] * params["cda_m2"],
                params["brake_max_force_n"],
            ),
        )

    def truth(self) -> dict[str, float]:
        s = self.state
        return {
            "mass_kg": self.settings.mass_kg,
            "grade": s["grade"],
            "speed_mps": s["speed_mps"],
            "accel_mps2": s["accel_mps2"],
            "c1_n": s["c1_n"],
            "c2_n_per_mps": s["c2_n_per_mps_out"],
            "c3_n_per_mps2": s["c3_n_per_mps2"],
            "distance_m": s["distance_m"],
            "wheel_force_n": s["wheel_force_n"],
            "engine_torque_nm": s["engine_torque_nm"],
            "fuel_rate_lph": s["fuel_rate_lph"],
            "gear": s["gear"],
        }

    def _max_wheel_force(self) -> float:
        s = self.state
        torque = s["max_available_pct"] / 100.0 * s["ref_torque_nm"]
        return torque * s["gear_ratio"] * s["final_drive"] * s["driveline_efficiency"] / s["wheel_radius_m"]

    def run(
        self,
        frames: FrameSink,
        truth: TruthSink,
        realtime: bool,
        progress: Callable[[float, float], None] | None = None,
    ) -> RunSummary:
        settings = self.settings
        dt = settings.step_s
        end = settings.end_s
        steps = round(end / dt)
        next_due = [group.phase_s for group in self.groups]
        transport: list[tuple[float, int, int, bytes]] = []  # (due, order, id, data) of TP.DT still to send
        self._tp_order = 0
        lateness = np.empty(steps + 1) if realtime else np.empty(0)
        speed_error_sq = 0.0
        wall_start = time.perf_counter()
        next_truth = 0.0
        next_stats, stats_bits, stats_step = STATS_PERIOD_S, 0, 0
        bitrate = settings.bus_profile.bitrate
        next_progress = 0.0

        for ecu in settings.bus_profile.ecus.values():
            arbitration_id, data = address_claim(ecu_name(ecu.function, ecu.identity), ecu.address)
            frames.emit(0.0, arbitration_id, data)

        step = 0
        try:
            for step in range(steps + 1):
                t = step * dt
                if realtime:
                    delay = wall_start + t - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)
                    lateness[step] = (time.perf_counter() - wall_start - t) * 1e3
                self._emit_due(t, frames, next_due, transport)
                while transport and transport[0][0] <= t + 1e-9:
                    _, _, arbitration_id, data = heapq.heappop(transport)
                    frames.emit(t, arbitration_id, data)
                if t >= next_truth - 1e-9:
                    truth.publish(t, self.truth())
                    next_truth += TRUTH_PERIOD_S
                if t >= next_stats - 1e-9:
                    stats = {"bus_load_pct": 100.0 * (frames.bits - stats_bits) / (bitrate * STATS_PERIOD_S)}
                    if realtime:
                        recent = lateness[stats_step : step + 1]
                        stats["schedule_lateness_p99_ms"] = float(np.percentile(recent, 99))
                    truth.publish(t, stats)
                    next_stats += STATS_PERIOD_S
                    stats_bits, stats_step = frames.bits, step + 1
                if progress is not None and t >= next_progress:
                    progress(t, end)
                    next_progress += end / 20
                if step == steps:
                    break
                speed_error = settings.cycle.speed_at(t) - self.state["speed_mps"]
                speed_error_sq += speed_error * speed_error
                self._advance(t, dt)
        except KeyboardInterrupt:
            pass
        summary = RunSummary(
            sim_time_s=step * dt,
            wall_time_s=time.perf_counter() - wall_start,
            frames=frames.frames,
            bits=frames.bits,
            send_errors=frames.send_errors,
            fuel_used_l=self.state["fuel_used_l"],
            distance_m=self.state["distance_m"],
            speed_rms_error_mps=math.sqrt(speed_error_sq / max(step, 1)),
            lateness_ms=lateness[: step + 1] if realtime else lateness,
        )
        return summary

    def _emit_due(self, t: float, frames: FrameSink, next_due: list[float], transport: list) -> None:
        """Send every periodic group due at ``t``; long ones start a BAM whose DTs wait in ``transport``."""
        for index, group in enumerate(self.groups):
            if next_due[index] > t + 1e-9:
                continue
            next_due[index] += group.period_s
            data = group.encoder.encode(self.state, self.rng)
            if group.length <= 8:
                frames.emit(t, group.arbitration_id, data)
                continue
            announce, *packets = bam_frames(group.pgn, data, group.source_address)
            frames.emit(t, announce.arbitration_id, announce.data)
            for packet in packets:
                self._tp_order += 1
                heapq.heappush(
                    transport, (t + packet.delay_s, self._tp_order, packet.arbitration_id, packet.data)
                )

    def _advance(self, t: float, dt: float) -> None:
        s = self.state
        grade = self.settings.cycle.grade_at_distance(s["distance_m"])
        pedal, brake = self.driver.command(t, dt, s["speed_mps"], grade, self._max_wheel_force())
        self.plant.set_inputs(pedal, brake, grade)
        self.plant.step(dt)
        s.update(zip(self.names, self.plant.read().tolist(), strict=True))
        s.update(accel_pedal=pedal, brake_pedal=brake, grade=grade)
