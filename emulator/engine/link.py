"""The emulator's side of engine in the loop: the engine's data in, the dynamometer's commands out.

From the engine ECU it reads EEC1 (speed, actual percent torque), EEC3 (nominal friction), EC1 (the
reference torque, by BAM, requested at start) and LFE1 (fuel rate); the vehicle plant runs on the net
torque they give. Each step it commands the absorber with the engine speed the vehicle dictates: TSC1
speed control, or for an absorber that takes torque, a load-torque command that closes the same speed
loop through the engine's measured torque.

It measures the loop: the age of the engine data each step used, and the command-to-response delay
(the lag at which the engine speed reported best matches the speed commanded), and says when their sum
exceeds ``too_slow_ms``. It supervises the engine: EEC1 silent for ``silence_periods`` of its period,
or implausible (not available, beyond the governor, or far from the commanded speed for a while), and
it releases: TSC1 override disabled, the load command ramped to zero over ``release_s``, the reason kept.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from emulator.engine.split import BENCH
from emulator.timing import TimingHistogram
from fume_hil.j1939.ids import GLOBAL_ADDRESS, PGN_TP_CM, PGN_TP_DT, frame_id, split_id
from fume_hil.j1939.override import (
    DEFAULT_LOAD_PGN,
    PGN_TSC1,
    LoadCommand,
    OverrideMode,
    Tsc1,
    encode_load,
    encode_tsc1,
)
from fume_hil.j1939.request import request_frame
from fume_hil.j1939.transport import BamReceiver, TimedFrame

PGN_EEC1 = 0xF004
PGN_EEC3 = 0xFEDF
PGN_LFE1 = 0xFEF2
PGN_EC1 = 0xFEE3
EC1_REFERENCE_TORQUE_BYTE = 19  # SPN 544, 1 N·m/bit
TSC1_PRIORITY = 3
RPM_TO_RADPS = math.pi / 30.0
DELAY_WINDOW_S = 4.0  # the command-to-response delay is fitted over this much recent history
DELAY_LAGS_S = np.arange(0.0, 0.3005, 0.005)


@dataclass(frozen=True)
class LinkSettings:
    absorber: str = "speed"  # "speed": TSC1 speed control; "torque": the load-torque command
    engine_address: int = 0x00
    absorber_address: int = 0x00
    load_pgn: int = DEFAULT_LOAD_PGN
    source_address: int = BENCH.address  # the bench controller sends the commands
    eec1_period_s: float = 0.02
    silence_periods: float = 2.0
    max_speed_rpm: float = 3200.0
    max_speed_error_rpm: float = 400.0
    implausible_for_s: float = 0.5
    too_slow_ms: float = 200.0
    release_s: float = 1.0
    speed_tau_s: float = 0.05  # the torque absorber's speed loop, closed here
    inertia_kgm2: float = 2.5


@dataclass
class EngineData:
    speed_rpm: float | None = None
    actual_pct: float | None = None  # indicated (SPN 513 with SPN 4154's eighths)
    friction_pct: float = 0.0
    reference_nm: float | None = None
    fuel_lph: float = 0.0
    eec1_at: float = -math.inf  # wall-clock receive timestamp


@dataclass
class LoopFigures:
    # Whole-run figures in bounded memory (a bench run may last a shift).
    ages_ms: TimingHistogram = field(default_factory=TimingHistogram)
    delays_ms: TimingHistogram = field(default_factory=TimingHistogram)
    too_slow_s: float = 0.0

    def describe(self) -> str:
        if not self.ages_ms.count:
            return "engine loop: no engine data used"
        age50, age99 = self.ages_ms.percentile(50), self.ages_ms.percentile(99)
        delay = f"{self.delays_ms.percentile(50):.0f} ms" if self.delays_ms.count else "not measured"
        return (
            f"engine loop: data age p50 {age50:.1f} ms, p99 {age99:.1f} ms; command-to-response delay "
            f"{delay}; too slow for {self.too_slow_s:.1f} s"
        )


class EngineLink:
    def __init__(self, settings: LinkSettings) -> None:
        self.settings = settings
        self.data = EngineData()
        self.figures = LoopFigures()
        self.fault: str | None = None
        self.released_at: float | None = None  # simulation time of the release
        self.fuel_used_l = 0.0
        self._bam = BamReceiver()
        self._counter = 0
        self._implausible_since: float | None = None
        self._commanded: deque[tuple[float, float]] = deque()  # (wall clock sent, rpm)
        self._reported: deque[tuple[float, float]] = deque()  # (wall clock received, rpm)
        self._load_nm = 0.0
        self._release_load_nm = 0.0
        self._speed_rpm = 0.0  # the vehicle's engine speed, last commanded
        self._window_ages: list[float] = []
        self._window_speed_errors: list[float] = []  # reported less commanded engine speed, rpm

    # --- what comes in ---------------------------------------------------------------------------

    @property
    def ready(self) -> bool:
        d = self.data
        return d.speed_rpm is not None and d.actual_pct is not None and d.reference_nm is not None

    def request_configuration(self) -> tuple[int, bytes]:
        """A global Request for EC1, which the engine answers by BAM (its period is seconds long)."""
        return request_frame(PGN_EC1, self.settings.source_address, GLOBAL_ADDRESS)

    def receive(self, arbitration_id: int, data: bytes, arrived: float) -> None:
        fid = split_id(arbitration_id)
        if fid.source != self.settings.engine_address:
            return
        d = self.data
        if fid.pgn == PGN_EEC1 and len(data) == 8:
            speed = data[3] | data[4] << 8
            d.speed_rpm = speed * 0.125 if speed <= 0xFAFF else None
            whole, eighths = data[2], data[0] >> 4
            d.actual_pct = (
                whole - 125.0 + (eighths * 0.125 if eighths <= 7 else 0.0) if whole <= 250 else None
            )
            d.eec1_at = arrived
            if d.speed_rpm is not None:
                self._reported.append((arrived, d.speed_rpm))
                if self._commanded:
                    self._window_speed_errors.append(d.speed_rpm - self._speed_rpm)
        elif fid.pgn == PGN_EEC3 and len(data) == 8 and data[0] <= 250:
            d.friction_pct = data[0] - 125.0
        elif fid.pgn == PGN_LFE1 and len(data) == 8:
            raw = data[0] | data[1] << 8
            if raw <= 0xFAFF:
                d.fuel_lph = raw * 0.05
        elif fid.pgn == PGN_TP_CM:
            self._bam.on_cm(fid.source, fid.destination, data, arrived)
        elif fid.pgn == PGN_TP_DT:
            message = self._bam.on_dt(fid.source, data, arrived)
            if message is not None and message.pgn == PGN_EC1 and len(message.data) > 20:
                b = EC1_REFERENCE_TORQUE_BYTE
                raw = message.data[b] | message.data[b + 1] << 8
                if 0 < raw <= 0xFAFF:
                    d.reference_nm = float(raw)

    @property
    def torque_nm(self) -> float:
        """Net engine torque: actual (indicated) less nominal friction, of the reference torque."""
        d = self.data
        if d.actual_pct is None or d.reference_nm is None or self.fault is not None:
            return 0.0
        return (d.actual_pct - d.friction_pct) * d.reference_nm / 100.0

    def overlay(self, state: dict[str, float], dt: float) -> None:
        """After a plant step: what the engine measured replaces what the vehicle model would have said."""
        d = self.data
        self.fuel_used_l += d.fuel_lph * dt / 3600.0
        state["engine_torque_nm"] = self.torque_nm
        if d.actual_pct is not None:
            state["indicated_torque_pct"] = d.actual_pct
        state["fuel_rate_lph"] = d.fuel_lph
        state["fuel_used_l"] = self.fuel_used_l

    # --- supervision and timing -------------------------------------------------------------------

    def silent(self, caught_up_to: float) -> bool:
        """EEC1 has been silent too long up to ``caught_up_to`` (asked by the bus reader's thread)."""
        s = self.settings
        return self.fault is None and caught_up_to - self.data.eec1_at > s.silence_periods * s.eec1_period_s

    def supervise(self, t: float, now: float, caught_up_to: float) -> None:
        """Once a step, before the engine data is used: the data's age, and the checks that release.

        ``now`` and ``caught_up_to`` are wall-clock times: the bus has been read up to the latter, so a
        stall of this process is never taken for a silence of the engine."""
        if self.fault is not None:
            return
        s, d = self.settings, self.data
        silence = caught_up_to - d.eec1_at
        if silence > s.silence_periods * s.eec1_period_s:
            self._release(
                t, f"EEC1 silent for {1e3 * silence:.0f} ms (period {1e3 * s.eec1_period_s:.0f} ms)"
            )
            return
        age = now - d.eec1_at
        self.figures.ages_ms.add(1e3 * age)
        self._window_ages.append(1e3 * age)
        problem = None
        if d.speed_rpm is None or d.actual_pct is None:
            problem = "EEC1 engine speed or torque not available"
        elif d.speed_rpm > s.max_speed_rpm:
            problem = f"engine speed {d.speed_rpm:.0f} rpm beyond {s.max_speed_rpm:.0f} rpm"
        elif abs(d.speed_rpm - self._speed_rpm) > s.max_speed_error_rpm and self._commanded:
            problem = f"engine speed {d.speed_rpm:.0f} rpm, commanded {self._speed_rpm:.0f} rpm"
        if problem is None:
            self._implausible_since = None
        elif self._implausible_since is None:
            self._implausible_since = t
        elif t - self._implausible_since >= s.implausible_for_s:
            self._release(t, f"implausible for {s.implausible_for_s:g} s: {problem}")

    def _release(self, t: float, reason: str) -> None:
        self.fault = reason
        self.released_at = t
        self._release_load_nm = self._load_nm

    def release_done(self, t: float) -> bool:
        """The release has gone out for ``release_s``: the absorber is safe."""
        return self.released_at is not None and t >= self.released_at + self.settings.release_s

    def period_figures(self, now: float) -> dict[str, float]:
        """Once a second, beside the truth: the loop's data age (p99 over the second), the RMS of the
        engine speed reported against the one commanded (what grows if the loop oscillates), the delay."""
        figures: dict[str, float] = {}
        if self._window_ages:
            figures["loop_data_age_p99_ms"] = float(np.percentile(self._window_ages, 99))
            self._window_ages = []
        if self._window_speed_errors:
            errors = np.asarray(self._window_speed_errors)
            figures["loop_speed_error_rms_rpm"] = float(np.sqrt(np.mean(errors * errors)))
            self._window_speed_errors = []
        fit = self._fit_delay(now)
        if fit is not None:
            delay, residual = fit
            self.figures.delays_ms.add(delay)
            figures["loop_response_delay_ms"] = delay
            figures["loop_residual_rms_rpm"] = residual
        if figures:
            slow = figures.get("loop_data_age_p99_ms", 0.0) + figures.get("loop_response_delay_ms", 0.0)
            figures["loop_too_slow"] = float(slow > self.settings.too_slow_ms)
            self.figures.too_slow_s += figures["loop_too_slow"]
        return figures

    def _fit_delay(self, now: float) -> tuple[float, float] | None:
        """The lag at which the reported speed best matches the commanded one, over the last seconds, and
        the RMS mismatch left at that lag (what a delay does not explain: it grows if the loop rings)."""
        start = now - DELAY_WINDOW_S
        for history in (self._commanded, self._reported):
            while history and history[0][0] < start - DELAY_LAGS_S[-1]:
                history.popleft()
        if len(self._commanded) < 50 or len(self._reported) < 50:
            return None
        cmd_t, cmd = np.array(self._commanded).T
        rep_t, rep = np.array(self._reported).T
        inside = rep_t >= start
        if np.ptp(rep[inside]) < 20.0:
            return None  # a steady speed says nothing about the delay
        errors = [
            np.mean((rep[inside] - np.interp(rep_t[inside] - lag, cmd_t, cmd)) ** 2) for lag in DELAY_LAGS_S
        ]
        best = int(np.argmin(errors))
        return float(1e3 * DELAY_LAGS_S[best]), float(np.sqrt(errors[best]))

    # --- what goes out ----------------------------------------------------------------------------

    def commands(self, t: float, engine_speed_rpm: float, now: float) -> list[TimedFrame]:
        """This step's absorber command: the speed the vehicle dictates, or the release."""
        s = self.settings
        self._counter += 1
        tsc1_id = frame_id(PGN_TSC1, s.source_address, TSC1_PRIORITY, s.absorber_address)
        load_id = frame_id(s.load_pgn, s.source_address, TSC1_PRIORITY, s.absorber_address)
        if self.fault is not None:
            left = 1.0 - (t - self.released_at) / s.release_s
            frames = [
                TimedFrame(0.0, tsc1_id, encode_tsc1(Tsc1(OverrideMode.DISABLED, None, None, self._counter)))
            ]
            if s.absorber == "torque":
                load = LoadCommand(left > 0, max(left, 0.0) * self._release_load_nm, self._counter)
                frames.append(TimedFrame(0.0, load_id, encode_load(load)))
            return frames
        self._speed_rpm = engine_speed_rpm
        self._commanded.append((now, engine_speed_rpm))
        if s.absorber == "speed":
            command = Tsc1(OverrideMode.SPEED, engine_speed_rpm, None, self._counter)
            return [TimedFrame(0.0, tsc1_id, encode_tsc1(command))]
        d = self.data
        error = ((d.speed_rpm or engine_speed_rpm) - engine_speed_rpm) * RPM_TO_RADPS
        self._load_nm = self.torque_nm + s.inertia_kgm2 * error / s.speed_tau_s
        return [TimedFrame(0.0, load_id, encode_load(LoadCommand(True, self._load_nm, self._counter)))]
