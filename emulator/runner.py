"""The emulation loop: cycle → driver → plant → virtual ECUs → bus, with truth beside it.

Simulation time is the emulator's. In real time the loop paces to the wall clock on absolute
deadlines (never accumulating sleep error) and measures how late each tick's frames went out; as
fast as possible it stamps frames with simulation time for a bus log.
"""

from __future__ import annotations

import gc
import heapq
import math
import queue
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import can
import numpy as np

from bus_profiles import BusProfile
from emulator.advice import AdviceListener, apply_advice
from emulator.cycles import DriveCycle
from emulator.driver import Driver, NominalVehicle
from emulator.faults import FaultTargets, FaultTimeline, sensor_signals
from emulator.network import Network, NetworkStats
from emulator.plant.base import Plant
from emulator.realism import IDEAL, Realism, RealismWorld
from emulator.scenarios import Scenario
from emulator.sensors import SensorFault
from emulator.sinks import FrameSink, TruthSink
from emulator.timing import TimingHistogram
from emulator.vehicles import VehicleProfile
from fume_hil.j1939.transport import TimedFrame

if TYPE_CHECKING:
    from emulator.engine.link import EngineLink, LoopFigures

G = 9.80665
TRUTH_PERIOD_S = 0.1
STATS_PERIOD_S = 1.0  # bus load and schedule lateness, published beside the truth
STARTING_TOTALS = {
    "ambient_temp_c": 20.0,
    "engine_hours": 2150.0,
    "engine_revolutions": 2150.0 * 60 * 1400,
    "odometer_km": 48_213.0,
    "total_fuel_l": 41_870.0,
}


@dataclass(frozen=True)
class RunSettings:
    vehicle: VehicleProfile
    bus_profile: BusProfile
    cycle: DriveCycle
    payload_kg: float
    seed: int
    step_s: float = 0.01
    duration_s: float | None = None
    scenario: Scenario | None = None
    unit: int | None = None  # which truck of the profile realism draws (default: the seed's)

    @property
    def mass_kg(self) -> float:
        return self.vehicle.curb_mass_kg + self.payload_kg  # as VehicleProfile.parameters_for sets it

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
    lateness: TimingHistogram = field(default_factory=TimingHistogram)  # of each frame sent live
    stalls: int = 0  # times live the host stalled past STALL_S: the schedule moved on, nothing burst
    stalled_s: float = 0.0
    network: NetworkStats = field(default_factory=NetworkStats)
    pending_events: tuple[str, ...] = ()  # scenario events that never began
    advice_followed: tuple[tuple[float, str, float], ...] = ()  # (t, kind, value) as the driver took it
    engine_loop: LoopFigures | None = None  # around an external engine: the loop's timing
    safe_release: str | None = None  # why the external engine's absorber was released, if it was
    realism: tuple[str, ...] = ()  # the drawn truck and its world, as lines (ideal: none)

    @property
    def bus_load(self) -> float:
        return self.bits / max(self.sim_time_s, 1e-9)

    def figures(self, bitrate: int) -> dict[str, float]:
        figures = {
            "sim_time_s": self.sim_time_s,
            "wall_time_s": self.wall_time_s,
            "frames": self.frames,
            "bus_load": self.bus_load / bitrate,
            "send_errors": self.send_errors,
            "speed_rms_error_mps": self.speed_rms_error_mps,
            "fuel_used_l": self.fuel_used_l,
            "distance_m": self.distance_m,
            "advice_followed": len(self.advice_followed),
            "stalls": self.stalls,
            "stalled_s": self.stalled_s,
        }
        if self.engine_loop is not None and self.engine_loop.ages_ms.count:
            ages = self.engine_loop.ages_ms
            figures["engine_data_age_p50_ms"] = ages.percentile(50)
            figures["engine_data_age_p99_ms"] = ages.percentile(99)
            if self.engine_loop.delays_ms.count:
                figures["engine_response_delay_ms"] = self.engine_loop.delays_ms.percentile(50)
            figures["engine_loop_too_slow_s"] = self.engine_loop.too_slow_s
        if self.lateness.count:
            figures["lateness_p50_ms"] = self.lateness.percentile(50)
            figures["lateness_p99_ms"] = self.lateness.percentile(99)
            figures["lateness_max_ms"] = self.lateness.max_ms
        return figures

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
        if self.stalls:
            lines.append(
                f"the host stalled {self.stalls} time(s), {self.stalled_s:.2f} s in all: the truck paused "
                "and its ECUs skipped the slots they missed instead of sending the backlog"
            )
        counters = dict(self.network.counters)
        counters.update(self.network.transport_counters)
        if counters:
            lines.append("network: " + ", ".join(f"{key}={value}" for key, value in sorted(counters.items())))
        # The same message again and again (an external engine's EC1 every few seconds) is one line.
        received = Counter((m.pgn, m.source, m.data) for m in self.network.received)
        for (pgn, source, data), count in received.items():
            times = f" (x{count})" if count > 1 else ""
            lines.append(
                f"received by transport: PGN {pgn:#06x} from {source:#04x}, "
                f"{len(data)} bytes: {data.hex()}{times}"
            )
        for t, kind, value in self.advice_followed:
            lines.append(f"followed advice at {t:.1f} s: {kind} {value:g}")
        if self.pending_events:
            lines.append("scenario events that never began: " + ", ".join(self.pending_events))
        if self.engine_loop is not None:
            lines.append(self.engine_loop.describe())
        if self.safe_release is not None:
            lines.append(f"safe release of the engine's absorber: {self.safe_release}")
        lines += self.realism
        figures = self.figures(bitrate)
        if "lateness_p99_ms" in figures:
            lines.append(
                f"frame send lateness p50 {figures['lateness_p50_ms']:.3f} ms, "
                f"p99 {figures['lateness_p99_ms']:.3f} ms, max {figures['lateness_max_ms']:.3f} ms"
            )
        return "\n".join(lines)


ENGINE_READY_TIMEOUT_S = 10.0
ENGINE_REQUEST_PERIOD_S = 1.0
ENGINE_POLL_S = 0.005  # the bus reader looks this often, so the engine's silence is seen within a step
EXTERNAL_TORQUE_INPUT = "external_torque_nm"


class Emulation:
    def __init__(
        self, settings: RunSettings, plant: Plant, engine: EngineLink | None = None, realism: str = IDEAL
    ) -> None:
        """``engine``: run as the vehicle around an external engine on the bus, which it links to;
        ``realism``: the level of unit-to-unit variation and real-world losses (ideal: none)."""
        self.settings = settings
        self.plant = plant
        self.engine = engine
        self.realism = Realism.draw(
            realism, settings.vehicle, settings.payload_kg, settings.seed, settings.unit
        )
        params = settings.vehicle.parameters_for(settings.payload_kg)
        params.update(self.realism.plant_parameters())  # this unit's tyres and driveline
        params["initial_speed_mps"] = settings.cycle.speed_at(0.0)
        if engine is not None:
            if (
                EXTERNAL_TORQUE_INPUT not in plant.extra_input_names
                or "coupling" not in plant.parameter_names
            ):
                raise ValueError("this plant cannot run around an external engine (no coupling parameter)")
            params["coupling"] = 1.0
        # The profile describes the vehicle to the driver and the ECUs; the plant takes what it knows.
        plant.initialize({name: value for name, value in params.items() if name in plant.parameter_names})
        self.names = plant.output_names
        self.state: dict[str, float] = dict(params)
        self.state.update(plant.read_dict())
        self.state.update(accel_pedal=0.0, brake_pedal=0.0, grade=settings.cycle.grade_at_distance(0.0))
        if engine is None:
            self.state.update(self.realism.ecu_state())  # an external engine's ECU reports for itself
        # What the rest of the truck has accumulated before today's run (hour meter, odometer, fuel).
        for key, value in STARTING_TOTALS.items():
            self.state.setdefault(key, value)
        self.rng = np.random.default_rng(settings.seed)
        scenario = settings.scenario
        sensor_faults = {} if scenario is None else {name: SensorFault() for name in sensor_signals(scenario)}
        self.world = None
        if self.realism.active:
            self.world = RealismWorld(self.realism, params, settings.cycle, plant, accessories=engine is None)
            self.world.start(self.state)
        self.network = Network(self.realism.bus_profile(settings.bus_profile), self.rng, sensor_faults)
        self.driver = Driver(settings.cycle, self._nominal(settings.mass_kg), plant=self.state)
        self.faults = None
        if scenario is not None:
            targets = FaultTargets(self._set_payload, self._set_parameter, sensor_faults, self._silence)
            self.faults = FaultTimeline(scenario, targets, params)

    def _nominal(self, mass_kg: float) -> NominalVehicle:
        """The healthy truck at `mass_kg`, as the driver knows it."""
        p = self.state
        return NominalVehicle(
            mass_kg,
            p["crr"] * mass_kg * G,
            p["c2_n_per_mps"],
            0.5 * p["air_density"] * p["cda_m2"],
            p["brake_max_force_n"],
        )

    def _set_parameter(self, name: str, value: float) -> None:
        self.plant.set_parameter(name, value)
        self.state[name] = value

    def _silence(self, groups: frozenset[str]) -> None:
        self.network.silenced = groups

    def _set_payload(self, payload_kg: float) -> None:
        mass = self.settings.vehicle.curb_mass_kg + payload_kg
        self._set_parameter("mass_kg", mass)  # in the state: truth, and what CVW and VW report
        self.driver.vehicle = self._nominal(mass)  # the driver saw the truck loaded

    def truth(self) -> dict[str, float]:
        s = self.state
        return {
            "mass_kg": s["mass_kg"],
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
            "fuel_used_l": s["fuel_used_l"],
            "gear": s["gear"],
        }

    def run(
        self,
        frames: FrameSink,
        truth: TruthSink,
        realtime: bool,
        progress: Callable[[float, float], None] | None = None,
        advice: AdviceListener | None = None,
    ) -> RunSummary:
        settings = self.settings
        dt = settings.step_s
        end = settings.end_s
        steps = round(end / dt)
        outbox = Outbox(frames, realtime)
        if self.engine is not None:
            poll_s, alarm = ENGINE_POLL_S, self.engine.silent
        else:
            poll_s, alarm = 0.05, None
        inbox = Inbox(frames.bus, poll_s, alarm) if realtime and frames.bus is not None else None
        recent_lateness: list[float] = []  # of each tick since the last stats sample, live
        speed_error_sq = 0.0
        next_truth = 0.0
        next_stats, stats_bits = STATS_PERIOD_S, 0
        bitrate = settings.bus_profile.bitrate
        next_progress = 0.0
        network = self.network
        followed: list[tuple[float, str, float]] = []
        engine = self.engine
        if engine is not None:
            if inbox is None:
                raise ValueError("an external engine needs a live bus")
            try:
                self._wait_for_engine(frames, inbox)
            except BaseException:
                inbox.close()
                raise

        # The loop makes a few short-lived tuples per frame and no reference cycles worth chasing:
        # a collector pass every 700 allocations only costs time (and live, jitter).
        gc.collect()
        gc.freeze()
        gc_threshold = gc.get_threshold()
        gc.set_threshold(200_000, 50, 100)
        outbox.wall_start = time.perf_counter()
        outbox.queue(0.0, network.start(0.0, self.state))
        faults = self.faults
        if faults is not None:
            faults.update(0.0, self.state)
        # Each tick's frames are built before its deadline, as an ECU fills its transmit buffer
        # ahead of the slot, so that at the deadline there is only sending left to do.
        outbox.queue(0.0, network.tick(0.0, self.state))
        step = 0
        try:
            for step in range(steps + 1):
                t = step * dt
                if realtime:
                    # An engine falling silent wakes the loop early: its release does not wait for a step.
                    while not outbox.sleep_until(t, None if engine is None else inbox.alarmed):
                        inbox.alarmed.clear()
                        self._drain(t, inbox, outbox)
                        self._supervise_engine(t, frames, inbox)
                    recent_lateness.append((time.perf_counter() - outbox.wall_start - t) * 1e3)
                outbox.send_due(t)
                if inbox is not None:
                    self._drain(t, inbox, outbox)
                    outbox.send_due(t)
                if engine is not None:
                    self._supervise_engine(t, frames, inbox)
                    if engine.release_done(t):
                        break
                if t >= next_truth - 1e-9:
                    if advice is not None:
                        for sample in advice.drain():
                            taken = apply_advice(self.driver, sample)
                            if taken is not None:
                                followed.append((t, *taken))
                    truth.publish(t, self.truth())
                    if faults is not None:
                        for name, value, extra in faults.truth():
                            truth.publish_sample(t, name, value, extra)
                    if self.world is not None:
                        for name, value, extra in self.world.truth(t, self.state):
                            truth.publish_sample(t, name, value, extra)
                    next_truth += TRUTH_PERIOD_S
                if t >= next_stats - 1e-9:
                    stats = {"bus_load_pct": 100.0 * (frames.bits - stats_bits) / (bitrate * STATS_PERIOD_S)}
                    if recent_lateness:
                        stats["schedule_lateness_p99_ms"] = float(np.percentile(recent_lateness, 99))
                        recent_lateness.clear()
                    if engine is not None:
                        stats.update(engine.period_figures(time.time()))
                        if stats.get("loop_too_slow"):
                            print(
                                f"engine loop too slow at {t:.0f} s: data age p99 "
                                f"{stats.get('loop_data_age_p99_ms', 0):.0f} ms + response delay "
                                f"{stats.get('loop_response_delay_ms', 0):.0f} ms",
                                file=sys.stderr,
                            )
                    truth.publish(t, stats)
                    next_stats += STATS_PERIOD_S
                    stats_bits = frames.bits
                if progress is not None and t >= next_progress:
                    progress(t, end)
                    next_progress += end / 20
                if step == steps:
                    break
                speed_before = self.state["speed_mps"]
                if engine is None or engine.fault is None:
                    self._advance(t, dt)
                    speed_error = self.driver.target - speed_before
                    speed_error_sq += speed_error * speed_error
                else:
                    self.state["accel_pedal"] = 0.0  # released: the cab's pedal goes up with the absorber
                network.observe(t + dt, self.state)
                # Faults due at the next instant act on the frames built for it and on the next step.
                if faults is not None:
                    faults.update(t + dt, self.state)
                # Frames due inside this step (BAM packets, jittered groups) leave at their own time,
                # then the next tick's, built now, ahead of their deadline.
                outbox.send_due(t + dt - 1e-9)
                outbox.queue(t + dt, network.tick(t + dt, self.state))
                if engine is not None:
                    speed = self.state["engine_speed_rpm"]
                    outbox.queue(t + dt, engine.commands(t + dt, speed, time.time()))
        except KeyboardInterrupt:
            pass
        finally:
            gc.set_threshold(*gc_threshold)
            gc.unfreeze()
            if inbox is not None:
                inbox.close()
        return RunSummary(
            sim_time_s=step * dt,
            wall_time_s=time.perf_counter() - outbox.wall_start,
            frames=frames.frames,
            bits=frames.bits,
            send_errors=frames.send_errors,
            fuel_used_l=self.state["fuel_used_l"],
            distance_m=self.state["distance_m"],
            speed_rms_error_mps=math.sqrt(speed_error_sq / max(step, 1)),
            lateness=outbox.lateness,
            stalls=outbox.stalls,
            stalled_s=outbox.stalled_s,
            network=network.stats,
            advice_followed=tuple(followed),
            engine_loop=None if engine is None else engine.figures,
            safe_release=None if engine is None else engine.fault,
            realism=() if self.world is None else tuple(self.world.describe()),
            pending_events=tuple(
                f"{event.name} ({event.kind})" for event in (self.faults.pending() if self.faults else ())
            ),
        )

    def _drain(self, t: float, inbox: Inbox, outbox: Outbox) -> None:
        """Other nodes' frames: to the network (claims, requests, transport) and to the external engine."""
        for arbitration_id, data, arrived in inbox.drain():
            outbox.queue(t, self.network.receive(arbitration_id, data, t, self.state))
            if self.engine is not None:
                self.engine.receive(arbitration_id, data, arrived)

    def _supervise_engine(self, t: float, frames: FrameSink, inbox: Inbox) -> None:
        engine = self.engine
        was_released = engine.fault is not None
        engine.supervise(t, time.time(), inbox.caught_up_to)
        if engine.fault is not None and not was_released:
            # The release goes out at once, not at the next step's deadline.
            for frame in engine.commands(t, self.state["engine_speed_rpm"], time.time()):
                frames.emit(t, frame.arbitration_id, frame.data)

    def _wait_for_engine(self, frames: FrameSink, inbox: Inbox) -> None:
        """Until the external engine's EEC1 and EC1 have arrived, asking for EC1 every second."""
        engine = self.engine
        start = time.perf_counter()
        next_request = start
        while not engine.ready:
            now = time.perf_counter()
            if now - start > ENGINE_READY_TIMEOUT_S:
                raise EngineNotFound(
                    f"no engine on the bus: no EEC1 and EC1 from {engine.settings.engine_address:#04x} "
                    f"within {ENGINE_READY_TIMEOUT_S:g} s"
                )
            if now >= next_request:
                frames.emit(0.0, *engine.request_configuration())
                next_request += ENGINE_REQUEST_PERIOD_S
            for arbitration_id, data, arrived in inbox.drain():
                engine.receive(arbitration_id, data, arrived)
            time.sleep(0.005)

    def _advance(self, t: float, dt: float) -> None:
        s = self.state
        grade = self.settings.cycle.grade_at_distance(s["distance_m"])
        pedal, brake = self.driver.command(t, dt, s["speed_mps"], grade)
        self.plant.set_inputs(pedal, brake, grade)
        if self.engine is not None:
            self.plant.set_input(EXTERNAL_TORQUE_INPUT, self.engine.torque_nm)
        world = self.world
        if world is not None:
            world.step(t, s)
        self.plant.step(dt)
        fuel_before, distance_before = s["fuel_used_l"], s["distance_m"]
        s.update(zip(self.names, self.plant.read().tolist(), strict=True))
        if self.engine is not None:
            self.engine.overlay(s, dt)
        s["accel_pedal"], s["brake_pedal"], s["grade"] = pedal, brake, grade
        if world is not None:
            world.sense(dt, s)
        rpm = s["engine_speed_rpm"]
        if rpm > 0:
            s["engine_hours"] += dt / 3600.0
            s["engine_revolutions"] += rpm / 60.0 * dt
        s["odometer_km"] += (s["distance_m"] - distance_before) / 1000.0
        s["total_fuel_l"] += s["fuel_used_l"] - fuel_before


class EngineNotFound(RuntimeError):
    """The external engine never showed up on the bus."""


# A real ECU that missed its slots skips them: it never bursts its backlog. A live run this far behind its
# schedule (a stalled host, SIGSTOP) moves the whole schedule on by the stall, so the truck pauses and the
# slots it missed are never sent; short of it (a slow host running steadily late) frames go out late.
STALL_S = 0.25
SPIN_S = 0.0003


class Outbox:
    """Frames waiting for their time: sent at it in real time, stamped with it into a log otherwise."""

    def __init__(self, frames: FrameSink, realtime: bool) -> None:
        self.frames = frames
        self.realtime = realtime
        self.wall_start = time.perf_counter()
        self._heap: list[tuple[float, int, int, bytes]] = []
        self._now: deque[tuple[float, int, bytes]] = deque()
        self._order = 0
        self.lateness = TimingHistogram()  # of each frame sent live: how long after its deadline it left
        self.stalls = 0
        self.stalled_s = 0.0

    def queue(self, t: float, timed: list[TimedFrame]) -> None:
        for delay, arbitration_id, data in timed:
            if delay:
                self._order += 1  # keeps frames of one instant in the order they were made
                heapq.heappush(self._heap, (t + delay, self._order, arbitration_id, data))
            elif self.realtime:
                self._now.append((t, arbitration_id, data))
            else:
                # Into a log nothing waits for a clock: undelayed frames go in as they are made,
                # which is time order, since everything due earlier has been written already.
                self.frames.emit(t, arbitration_id, data)

    def sleep_until(self, t: float, wake: threading.Event | None = None) -> bool:
        """Sleep until ``t``; False if ``wake`` was set first. A deadline more than STALL_S past is a stall:
        the schedule moves on by it."""
        delay = self.wall_start + t - time.perf_counter()
        if delay < -STALL_S:
            self.wall_start -= delay
            self.stalls += 1
            self.stalled_s -= delay
            return True
        if delay <= 0:
            return True
        if wake is None:
            # The kernel wakes a sleeper late by its timer slack and the scheduler's latency (a tail of
            # ~1 ms at normal priority): sleep short of the deadline and spin the last SPIN_S.
            if delay > SPIN_S:
                time.sleep(delay - SPIN_S)
            deadline = self.wall_start + t
            while time.perf_counter() < deadline:
                pass
            return True
        return not wake.wait(delay)

    def send_due(self, until: float) -> None:
        heap, now, limit = self._heap, self._now, until + 1e-9
        while True:
            # Undelayed frames are queued in time order already; only delayed ones need the heap.
            take_now = bool(now) and now[0][0] <= limit and (not heap or now[0][0] <= heap[0][0])
            if take_now:
                due, arbitration_id, data = now.popleft()
            elif heap and heap[0][0] <= limit:
                due, _, arbitration_id, data = heapq.heappop(heap)
            else:
                return
            if self.realtime:
                self.sleep_until(due)
                self.lateness.add((time.perf_counter() - self.wall_start - due) * 1e3)
            self.frames.emit(due, arbitration_id, data)


class Inbox:
    """Frames other nodes put on the bus, read by a thread so the loop never blocks on the bus."""

    def __init__(
        self, bus: can.BusABC, poll_s: float = 0.05, alarm: Callable[[float], bool] | None = None
    ) -> None:
        """``poll_s``: how long one read waits for a frame, so how stale ``caught_up_to`` may be;
        ``alarm(caught_up_to)``, asked after every read, sets ``alarmed`` when it returns True."""
        self._bus = bus
        self._poll_s = poll_s
        self._alarm = alarm
        self.alarmed = threading.Event()
        # Wall-clock time up to which every frame on the bus has been read: a frame's receive timestamp,
        # or now when a read found nothing. A silence on the bus is only a silence up to this instant.
        self.caught_up_to = time.time()
        self._queue: queue.SimpleQueue[tuple[int, bytes, float]] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, name="bus-reader", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                message = self._bus.recv(timeout=self._poll_s)
            except can.CanError:
                continue
            if message is None:
                self.caught_up_to = time.time()
            elif message.is_extended_id and not message.is_error_frame:
                # The receive timestamp (the kernel's, on socketcan and udp_multicast): how old the data is
                # does not depend on when this thread got to run.
                self._queue.put((message.arbitration_id, bytes(message.data), message.timestamp))
                self.caught_up_to = message.timestamp
            if self._alarm is not None and self._alarm(self.caught_up_to):
                self.alarmed.set()

    def drain(self) -> list[tuple[int, bytes, float]]:
        """(arbitration id, data, wall-clock receive timestamp) of every frame since the last call."""
        items = []
        while True:
            try:
                items.append(self._queue.get_nowait())
            except queue.Empty:
                return items

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
