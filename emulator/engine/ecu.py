"""``fume-engine``'s loop: an engine ECU on an emulated dynamometer, in real time on the bus.

The engine model (a plant run with coupling 2: the engine alone, its crankshaft loaded by the absorber)
takes its pedal from the cab controller's EEC2 and its load from the absorber; the absorber obeys TSC1
speed control or the load-torque command addressed to it and falls back to released when they stop.
TSC1 torque control and speed/torque limit act on the engine's fueling, as on a truck. The engine ECU
claims its address and sends its groups through the same virtual-ECU network as the emulator's.

Bench latency can be injected: commands take effect ``command_latency_s`` after they arrive (the dyno's
actuation and the bus in), and the engine's frames leave ``report_latency_s`` late (the bus out).
"""

from __future__ import annotations

import gc
import math
import time
from collections import Counter, deque
from dataclasses import dataclass, field

import numpy as np

from bus_profiles import BusProfile
from emulator.engine.absorber import Absorber, AbsorberMode, AbsorberSettings
from emulator.network import Network
from emulator.plant.base import Plant
from emulator.runner import STARTING_TOTALS, Inbox, Outbox
from emulator.sinks import FrameSink
from emulator.timing import TimingHistogram
from fume_hil.j1939.ids import split_id
from fume_hil.j1939.override import PGN_TSC1, OverrideMode, decode_load, decode_tsc1
from fume_hil.j1939.transport import TimedFrame

PGN_EEC2 = 0xF003
PGN_CCVS1 = 0xFEF1
COMMAND_TIMEOUT_S = 0.1  # the absorber releases when its commands stop this long
PEDAL_TIMEOUT_S = 0.3  # the engine drops to idle when the cab's pedal stops this long
LOAD_INPUT = "load_torque_nm"
COUPLING_DYNO = 2.0


@dataclass(frozen=True)
class EngineBenchSettings:
    address: int  # the engine ECU's
    absorber_address: int  # where TSC1 and the load command for the dyno are addressed
    load_pgn: int
    step_s: float = 0.01
    duration_s: float | None = None
    command_latency_s: float = 0.0
    report_latency_s: float = 0.0


@dataclass
class EngineSummary:
    sim_time_s: float = 0.0
    frames: int = 0
    commands: Counter[str] = field(default_factory=Counter)
    mode_s: Counter[str] = field(default_factory=Counter)  # time in each absorber mode
    fuel_used_l: float = 0.0
    lateness: TimingHistogram = field(default_factory=TimingHistogram)

    def describe(self) -> str:
        modes = ", ".join(f"{mode} {seconds:.1f} s" for mode, seconds in sorted(self.mode_s.items()))
        counted = ", ".join(f"{name}={count}" for name, count in sorted(self.commands.items()))
        lines = [
            f"engine ran {self.sim_time_s:.1f} s, frames {self.frames}, fuel {self.fuel_used_l:.3f} L",
            f"absorber: {modes}",
            f"commands: {counted or 'none'}",
        ]
        if self.lateness.count:
            p50, p99 = self.lateness.percentile(50), self.lateness.percentile(99)
            lines.append(f"frame send lateness p50 {p50:.3f} ms, p99 {p99:.3f} ms")
        return "\n".join(lines)


@dataclass
class _Commands:
    """What the bench has been told, each with the time it took effect."""

    absorber: AbsorberMode = AbsorberMode.RELEASED
    speed_rpm: float | None = None
    torque_nm: float | None = None
    absorber_at: float = -math.inf
    engine_override: OverrideMode = OverrideMode.DISABLED
    engine_torque_pct: float | None = None
    pedal: float = 0.0
    pedal_at: float = -math.inf
    vehicle_speed_mps: float = 0.0


class EngineBench:
    def __init__(
        self,
        settings: EngineBenchSettings,
        profile: BusProfile,
        plant: Plant,
        parameters: dict[str, float],
        seed: int,
    ) -> None:
        """``profile`` is the engine's side of the bus (see ``split.engine_side``), ``parameters`` the
        vehicle profile's, of which the engine model takes its own."""
        if LOAD_INPUT not in plant.extra_input_names:
            raise ValueError(f"the engine plant has no input {LOAD_INPUT!r} for the absorber's torque")
        self.settings = settings
        self.plant = plant
        params = dict(parameters, initial_speed_mps=0.0)
        if "coupling" in plant.parameter_names:
            params["coupling"] = COUPLING_DYNO
        plant.initialize({name: value for name, value in params.items() if name in plant.parameter_names})
        self.names = plant.output_names
        self.state: dict[str, float] = dict(params)
        self.state.update(plant.read_dict())
        self.state.update(accel_pedal=0.0, brake_pedal=0.0, grade=0.0)
        for key, value in STARTING_TOTALS.items():
            self.state.setdefault(key, value)
        self.network = Network(profile, np.random.default_rng(seed))
        self.absorber = Absorber(AbsorberSettings(inertia_kgm2=params["engine_inertia_kgm2"]))
        self.commands = _Commands()
        self._pending: deque[tuple[float, int, bytes]] = deque()  # (effective at, id, data)
        self.counts: Counter[str] = Counter()
        self._distance_m = 0.0  # integrated from CCVS1, for LFE1's average fuel economy

    def run(self, frames: FrameSink) -> EngineSummary:
        s = self.settings
        dt = s.step_s
        outbox = Outbox(frames, realtime=True)
        inbox = Inbox(frames.bus)
        mode_s: Counter[str] = Counter()
        gc.collect()
        gc.freeze()
        outbox.wall_start = time.perf_counter()
        outbox.queue(0.0, self._late(self.network.start(0.0, self.state)))
        outbox.queue(0.0, self._late(self.network.tick(0.0, self.state)))
        end = s.duration_s if s.duration_s is not None else math.inf
        t = 0.0
        step = 0
        try:
            while t < end:
                t = step * dt
                outbox.sleep_until(t)
                outbox.send_due(t)
                for arbitration_id, data, _ in inbox.drain():
                    outbox.queue(t, self._late(self.network.receive(arbitration_id, data, t, self.state)))
                    self._pending.append((t + s.command_latency_s, arbitration_id, data))
                while self._pending and self._pending[0][0] <= t + 1e-9:
                    _, arbitration_id, data = self._pending.popleft()
                    self._take(arbitration_id, data, t)
                mode_s[self._advance(t, dt).value] += dt
                self.network.observe(t + dt, self.state)
                outbox.send_due(t + dt - 1e-9)
                outbox.queue(t + dt, self._late(self.network.tick(t + dt, self.state)))
                step += 1
        except KeyboardInterrupt:
            pass
        finally:
            gc.unfreeze()
            inbox.close()
        return EngineSummary(
            sim_time_s=t,
            frames=frames.frames,
            commands=self.counts,
            mode_s=mode_s,
            fuel_used_l=self.state["fuel_used_l"],
            lateness=outbox.lateness,
        )

    def _late(self, timed: list[TimedFrame]) -> list[TimedFrame]:
        lag = self.settings.report_latency_s
        return timed if not lag else [TimedFrame(f.delay_s + lag, f.arbitration_id, f.data) for f in timed]

    def _take(self, arbitration_id: int, data: bytes, t: float) -> None:
        fid = split_id(arbitration_id)
        s, c = self.settings, self.commands
        if fid.source == s.address:
            return  # our own frames, should the transport echo them
        if fid.pgn == PGN_TSC1 and fid.destination in (s.absorber_address, s.address):
            command = decode_tsc1(data)
            if command is None:
                self.counts["malformed"] += 1
                return
            self.counts["tsc1"] += 1
            if fid.destination == s.absorber_address and command.mode in (
                OverrideMode.SPEED,
                OverrideMode.DISABLED,
            ):
                # The dyno holds the speed the vehicle dictates, or lets go.
                speed = command.mode is OverrideMode.SPEED and command.speed_rpm is not None
                c.absorber = AbsorberMode.SPEED if speed else AbsorberMode.RELEASED
                c.speed_rpm, c.absorber_at = command.speed_rpm, t
            if fid.destination == s.address:
                c.engine_override = command.mode
                c.engine_torque_pct = command.torque_pct
        elif fid.pgn == s.load_pgn and fid.destination == s.absorber_address:
            command = decode_load(data)
            if command is None:
                self.counts["malformed"] += 1
                return
            self.counts["load"] += 1
            c.absorber = AbsorberMode.TORQUE if command.enabled else AbsorberMode.RELEASED
            c.torque_nm, c.absorber_at = command.torque_nm, t
        elif fid.pgn == PGN_EEC2 and len(data) == 8 and data[1] <= 250:
            self.counts["pedal"] += 1
            c.pedal, c.pedal_at = data[1] * 0.004, t
        elif fid.pgn == PGN_CCVS1 and len(data) == 8:
            raw = data[1] | data[2] << 8
            if raw <= 0xFAFF:
                c.vehicle_speed_mps = raw / 256.0 / 3.6

    def _pedal(self, t: float) -> float:
        """The cab's pedal, unless a TSC1 torque override addressed to the engine takes over."""
        c, s = self.commands, self.state
        pedal = c.pedal if t - c.pedal_at <= PEDAL_TIMEOUT_S else 0.0
        if c.engine_torque_pct is None or c.engine_override in (OverrideMode.DISABLED, OverrideMode.SPEED):
            return pedal
        # Requested torque is net; the pedal scales indicated full load (net plus friction).
        wanted = (c.engine_torque_pct + s["friction_torque_pct"]) / max(s["max_available_pct"], 1.0)
        wanted = min(max(wanted, 0.0), 1.0)
        return wanted if c.engine_override is OverrideMode.TORQUE else min(pedal, wanted)

    def _advance(self, t: float, dt: float) -> AbsorberMode:
        c, s = self.commands, self.state
        mode = c.absorber if t - c.absorber_at <= COMMAND_TIMEOUT_S else AbsorberMode.RELEASED
        load = self.absorber.step(
            dt, mode, s["engine_speed_rpm"], s["engine_torque_nm"], c.speed_rpm, c.torque_nm
        )
        pedal = self._pedal(t)
        self.plant.set_inputs(pedal, 0.0, 0.0)
        self.plant.set_input(LOAD_INPUT, load)
        self.plant.step(dt)
        fuel_before = s["fuel_used_l"]
        s.update(zip(self.names, self.plant.read().tolist(), strict=True))
        s["accel_pedal"] = pedal
        # What the engine ECU knows of the vehicle comes from the bus: CCVS1's wheel speed.
        s["speed_mps"] = c.vehicle_speed_mps
        self._distance_m += c.vehicle_speed_mps * dt
        s["distance_m"] = self._distance_m
        s["absorber_torque_nm"] = load
        rpm = s["engine_speed_rpm"]
        if rpm > 0:
            s["engine_hours"] += dt / 3600.0
            s["engine_revolutions"] += rpm / 60.0 * dt
        s["total_fuel_l"] += s["fuel_used_l"] - fuel_before
        return mode
