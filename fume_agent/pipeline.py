"""The agent's processing chain, the same live and over a recording.

Decoded groups fill per-signal histories. The accelerometer (VDC2) and wheel speed (CCVS1) feed the
grade filter as they come. Each batch of CCVS1 speed samples also goes through the sliding-window
TVR differentiator, which releases denoised speed and acceleration ``lag`` seconds later. For each
released instant t the chain reads the grade the filter had ``SMOOTHING_LAG_S`` after t, computes
the tractive force from the engine's torque and speed, decides whether the sample may teach the
mass estimator, and emits estimates about t.

Tractive force needs no gear ratios: with the driveline locked, F = T·ω_e·η / v, T the net engine
torque (EEC1 actual percent torque less EEC3 nominal friction, times the EC1 reference torque).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from fume_agent.decoder import Decoded
from fume_agent.estimators.grade import SMOOTHING_LAG_S, grade_filter_init, grade_filter_update
from fume_agent.estimators.mass import physical, regressor, rls_init, rls_update
from fume_agent.signals import FrictionCurve, History
from fume_agent.tvr import tvr_window_init, tvr_window_update

G = 9.80665
SPEED_PERIOD_S = 0.1  # CCVS1
MIN_SPEED_MPS = 3.0
MIN_EXCITATION_MPS2 = 0.2  # tractive force per prior mass: below it F and rolling drag look alike
GUARD_S = 0.5  # braking, shifting or a converter unlocked this close to a sample rules it out
SETTLE_S = 1.5  # ...and for this long after: a 0.4 s torque gap is too short for a 10 Hz derivative
MAX_ACCEL_DISAGREEMENT = 0.15  # m/s²: TVR dv/dt against accelerometer less gravity
# In the lowest gears the engine's inertia, seen through the ratio, outweighs the truck several
# times over; correcting for it would then amplify every error in dv/dt, so those samples teach nothing.
MAX_ENGINE_INERTIA_SHARE = 0.3


@dataclass(frozen=True)
class AgentConfig:
    driveline_efficiency: float = 0.90
    wheel_rotating_mass_kg: float = (
        0.0  # J_w / r²: the force balance sees it as mass; reported mass excludes it
    )
    prior_mass_kg: float = 10_000.0
    # Lighter regularisation than TVR's RMS-optimal default: a derivative that rounds off the
    # peaks after each shift is correlated with the tractive force and biases the mass high
    # (+3 % at α = 0.01 on the transient cycle, +0.6 % at 0.001); the extra noise only averages out.
    tvr_alpha: float = 0.001
    # Speed samples per TVR solve. Live, every sample is solved at once (latency); over a recording,
    # one solve per five samples (0.5 s) does a fifth of the work for the same accuracy.
    speed_batch: int = 5
    # Each window starts from the last one's solution, so a looser stop than the batch default
    # costs nothing in accuracy and bounds the tail of the solve time (latency).
    tvr_tol: float = 1e-6


@dataclass(frozen=True)
class Estimate:
    name: str
    value: float
    t_sim: float  # timestamp of the newest frame used
    t_ref: float  # the instant the value describes
    ci95: tuple[float, float] | None = None


@dataclass
class Pipeline:
    emit: Callable[[Estimate], None]
    config: AgentConfig = field(default_factory=AgentConfig)

    def __post_init__(self) -> None:
        self.torque_pct = History()
        self.engine_rpm = History()
        self.friction = FrictionCurve()
        self.shifting = History()
        self.unlocked = History()
        self.braking = History()
        self.grade = History()
        self.specific_force = History()
        self.reference_torque_nm: float | None = None
        self.engine_inertia_kgm2 = 0.0
        self._speed_t: list[float] = []
        self._speed_v: list[float] = []
        self._tvr = tvr_window_init()
        self._grade_input: list[tuple[float, float, bool]] = []  # (t, value, is_speed), in arrival order
        self._grade_filter = grade_filter_init()
        self._rls = rls_init(prior_mass_kg=self.config.prior_mass_kg + self.config.wheel_rotating_mass_kg)
        self.newest_frame_time = -math.inf
        self.samples = 0
        self.accepted = 0

    # --- input --------------------------------------------------------------------------------

    def on_group(self, group: Decoded) -> None:
        t = group.timestamp
        self.newest_frame_time = max(self.newest_frame_time, t)
        handler = _HANDLERS.get(group.name)
        if handler is not None:
            handler(self, t, group.values)

    def _on_eec1(self, t: float, v: dict[str, float | None]) -> None:
        pct, frac = v["ActualEnginePctTorque"], v["ActualEnginePctTorqueFrac"]
        if pct is not None:
            self.torque_pct.append(t, pct + (frac or 0.0))
        if v["EngineSpeed"] is not None:
            self.engine_rpm.append(t, v["EngineSpeed"])

    def _on_eec3(self, t: float, v: dict[str, float | None]) -> None:
        rpm = self.engine_rpm.at(t)
        if v["NominalFrictionPctTorque"] is not None and rpm is not None:
            self.friction.add(rpm, v["NominalFrictionPctTorque"])

    def _on_ec1(self, t: float, v: dict[str, float | None]) -> None:
        if v["EngineReferenceTorque"]:
            self.reference_torque_nm = v["EngineReferenceTorque"]
        if v["EngineMomentOfInertia"] is not None:
            self.engine_inertia_kgm2 = v["EngineMomentOfInertia"]

    def _on_etc1(self, t: float, v: dict[str, float | None]) -> None:
        # A state the transmission cannot report counts against using the sample.
        shifting = v["TransShiftInProcess"]
        self.shifting.append_change(t, 1.0 if shifting is None else shifting)
        lockup = v["TorqueConverterLockupEngaged"]
        self.unlocked.append_change(t, 1.0 if lockup is None else 1.0 - lockup)

    def _on_ebc1(self, t: float, v: dict[str, float | None]) -> None:
        pedal, switch = v["BrakePedalPosition"], v["EBSBrakeSwitch"]
        self.braking.append_change(t, 1.0 if (switch or 0) > 0 or (pedal or 0) > 1.0 else 0.0)

    def _on_vdc2(self, t: float, v: dict[str, float | None]) -> None:
        if v["LongitudinalAcceleration"] is not None:
            self._grade_input.append((t, v["LongitudinalAcceleration"], False))
            self.specific_force.append(t, v["LongitudinalAcceleration"])

    def _on_ccvs1(self, t: float, v: dict[str, float | None]) -> None:
        if v["BrakeSwitch"]:
            self.braking.append_change(t, 1.0)
        speed = v["WheelBasedVehicleSpeed"]
        if speed is None:
            return
        if self._speed_t and t <= self._speed_t[-1]:
            return
        self._speed_t.append(t)
        self._speed_v.append(speed / 3.6)
        self._grade_input.append((t, speed / 3.6, True))
        if len(self._speed_t) >= self.config.speed_batch:
            self._differentiate()

    # --- processing ---------------------------------------------------------------------------

    def _differentiate(self) -> None:
        if self._grade_input:
            t_in, value, is_speed = zip(*self._grade_input, strict=True)
            t_out, grade, self._grade_filter = grade_filter_update(t_in, value, is_speed, self._grade_filter)
            self._grade_input.clear()
            for ti, gi in zip(t_out.tolist(), grade.tolist(), strict=True):
                if math.isfinite(gi):
                    self.grade.append(ti, gi)
        t_out, a_out, s_out, self._tvr = tvr_window_update(
            np.asarray(self._speed_t),
            np.asarray(self._speed_v),
            self._tvr,
            dt=SPEED_PERIOD_S,
            alpha=self.config.tvr_alpha,
            tol=self.config.tvr_tol,
            solve_each_sample=False,
        )
        self._speed_t.clear()
        self._speed_v.clear()
        rows = [row for row in map(self._sample, t_out.tolist(), a_out.tolist(), s_out.tolist()) if row]
        if rows:
            self._estimate(rows)

    def _sample(
        self, t: float, accel: float, speed: float
    ) -> tuple[float, float, float, float, float, bool] | None:
        """One regression row for instant t, or None where the grade or the derivative is missing."""
        grade = self.grade.at(t + SMOOTHING_LAG_S)
        if grade is None or not (math.isfinite(accel) and math.isfinite(speed)):
            return None
        force = self._tractive_force(t, speed, accel)
        valid = (
            force is not None
            and self._engine_inertia_share(t, speed) <= MAX_ENGINE_INERTIA_SHARE
            and force > MIN_EXCITATION_MPS2 * self.config.prior_mass_kg
            and speed > MIN_SPEED_MPS
            and not self.braking.any_above(t - GUARD_S, t + GUARD_S, 0.5)
            and not self.shifting.any_above(t - SETTLE_S, t + GUARD_S, 0.5)
            and not self.unlocked.any_above(t - SETTLE_S, t + GUARD_S, 0.5)
            and self._derivative_agrees(t, accel, grade)
        )
        return t, accel, speed, grade, math.nan if force is None else force, valid

    def _engine_inertia_share(self, t: float, speed: float) -> float:
        """J_e·(ω/v)² over the prior mass: how much of the inertia is the engine's at this ratio."""
        rpm = self.engine_rpm.at(t)
        if rpm is None or speed <= 0:
            return math.inf
        ratio = rpm * (2 * math.pi / 60) / speed
        return self.engine_inertia_kgm2 * ratio * ratio / self.config.prior_mass_kg

    def _derivative_agrees(self, t: float, accel: float, grade: float) -> bool:
        """Whether dv/dt from TVR matches the accelerometer less gravity (where there is one)."""
        measured = self.specific_force.mean(t - 0.05, t + 0.05)
        if measured is None:
            return True
        return abs(measured - G * math.sin(math.atan(grade)) - accel) <= MAX_ACCEL_DISAGREEMENT

    def _estimate(self, rows: list[tuple[float, float, float, float, float, bool]]) -> None:
        t, accel, speed, grade, force, valid = (np.array(column) for column in zip(*rows, strict=True))
        phi = regressor(np.nan_to_num(force), speed, np.sin(np.arctan(grade)))
        _, self._rls = rls_update(phi, accel, valid.astype(bool), self._rls)
        self.samples += len(t)
        self.accepted += int(valid.sum())
        estimate = physical(self._rls, self.config.wheel_rotating_mass_kg)
        newest = self.newest_frame_time
        for i in range(len(t)):
            ti = float(t[i])
            self.emit(Estimate("accel_mps2", float(accel[i]), newest, ti))
            self.emit(Estimate("speed_mps", float(speed[i]), newest, ti))
            self.emit(Estimate("grade", float(grade[i]), newest, ti))
        ti = float(t[-1])
        self.emit(Estimate("mass_kg", estimate.mass_kg, newest, ti, estimate.mass_ci95))
        self.emit(Estimate("c1_n", estimate.c1_n, newest, ti))
        self.emit(Estimate("c2_n_per_mps", estimate.c2_n_per_mps, newest, ti))
        self.emit(Estimate("c3_n_per_mps2", estimate.c3_n_per_mps2, newest, ti))
        self.emit(Estimate("g_mps2", estimate.g_mps2, newest, ti))
        # How much driving the mass has been learned from, for judging it (valid samples are 0.1 s).
        self.emit(Estimate("valid_excitation_s", SPEED_PERIOD_S * self.accepted, newest, ti))

    def _tractive_force(self, t: float, speed: float, accel: float) -> float | None:
        """Force at the wheels that accelerates the vehicle's translating and wheel masses.

        Locked in gear the engine turns at ω = k·v with k = ω/v, so accelerating its inertia takes
        J_e·k²·a of the wheel force: that part is taken off here, from SPN 1794 and the measured k.
        """
        if self.reference_torque_nm is None or speed < 0.5:
            return None
        pct = self.torque_pct.mean(t - 0.05, t + 0.05)
        rpm = self.engine_rpm.mean(t - 0.05, t + 0.05)
        if pct is None or rpm is None:
            return None
        friction = self.friction.at(rpm)
        torque = (pct - friction) / 100.0 * self.reference_torque_nm
        omega = rpm * (2 * math.pi / 60)
        ratio = omega / speed
        return (
            torque * ratio * self.config.driveline_efficiency
            - self.engine_inertia_kgm2 * ratio * ratio * accel
        )

    def finish(self) -> None:
        """Process speed samples still waiting for a TVR batch (end of a recording)."""
        if self._speed_t:
            self._differentiate()


# The signals the handlers below read, so the decoder unpacks nothing else.
WANTED_GROUPS: dict[str, tuple[str, ...]] = {
    "EEC1": ("ActualEnginePctTorque", "ActualEnginePctTorqueFrac", "EngineSpeed"),
    "EEC3": ("NominalFrictionPctTorque",),
    "EC1": ("EngineReferenceTorque", "EngineMomentOfInertia"),
    "ETC1": ("TransShiftInProcess", "TorqueConverterLockupEngaged"),
    "EBC1": ("BrakePedalPosition", "EBSBrakeSwitch"),
    "VDC2": ("LongitudinalAcceleration",),
    "CCVS1": ("BrakeSwitch", "WheelBasedVehicleSpeed"),
}
_HANDLERS: dict[str, Callable[[Pipeline, float, dict[str, float | None]], None]] = {
    "EEC1": Pipeline._on_eec1,
    "EEC3": Pipeline._on_eec3,
    "EC1": Pipeline._on_ec1,
    "ETC1": Pipeline._on_etc1,
    "EBC1": Pipeline._on_ebc1,
    "VDC2": Pipeline._on_vdc2,
    "CCVS1": Pipeline._on_ccvs1,
}
