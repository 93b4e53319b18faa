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
from dataclasses import dataclass, field, replace

import numpy as np

from fume_agent.decoder import Decoded
from fume_agent.estimators.grade import (
    SMOOTHING_LAG_S,
    grade_filter_init,
    grade_filter_update,
    grade_trend_init,
    grade_trend_update,
)
from fume_agent.estimators.joint_grade import (
    JOINT_GRADE_DRIFT,
    STEP_LAG_SAMPLES,
    JointSamples,
    Level,
    force_steps,
    inv_mass_bounds,
    step_variance,
)
from fume_agent.estimators.mass import (
    ParameterState,
    PhysicalEstimate,
    parameter_prior,
    physical,
    regressor,
)
from fume_agent.estimators.offset import (
    MOUNTING_SIGMA_MPS2,
    InclinometerOffset,
    OrientationCheck,
    inclinometer_update,
    misoriented,
    offset_from_rolling_resistance,
    orientation_update,
)
from fume_agent.estimators.payload import FILTER_KINDS, FilterKind, PayloadAwareFilter
from fume_agent.shared_types import AgentConfig, Calibration, Estimate, LearnedState
from fume_agent.signals import FrictionCurve, History
from fume_agent.tvr import tvr_window_init, tvr_window_update
from fume_agent.vehicle_state import ResumedEngineConstants, VehicleState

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
STANDSTILL_MPS = 0.3
# Without a VDC2 accelerometer in this long after the first speed sample, grade is estimated jointly
# with mass.
ACCELEROMETER_WAIT_S = 2.0
# An identified g whose 95 % interval lies outside this band means the accelerometer does not
# measure along the direction of travel (mounted pitched, sideways or backwards).
PLAUSIBLE_G = (0.9 * G, 1.1 * G)
INCLINOMETER_MIN_S = 10.0  # of pitch comparisons before the inclinometer's offset is used
# Wheel speed silent this long (its sender lost or restarted): the signal chain starts again, since TVR
# bridges only short dropouts; what the filters have learned is kept. Longer than a loaded machine's
# hiccups, which TVR bridges well enough.
OUTAGE_S = 3.0
# The published grade's filter (estimators/grade.py, grade_trend_update): how fast the grade's rate of
# change may wander, and the lag left. At 0.03 m/s³ per √s, scored against the road at the time it is
# published, RMS error is 0.24-0.35 % grade on VECTO regional and 0.29-0.40 % on a tactical course
# (two-state filter read as it runs: 0.27-0.31 and 0.48-0.51; read a second late as the mass filter
# reads it, 0.34-0.35 and 0.70-0.72).
LIVE_GRADE_RATE = 0.03
LIVE_GRADE_LAG_S = 0.2
# Without an accelerometer, an open torque converter turning its turbine at least this share of the
# engine's speed is past its coupling point (torque ratio 1; converters couple at 0.85-0.9 [U]): the wheel
# force is then known from the turbine's speed, and the grade can be learned there too.
CONVERTER_COUPLED_SPEED_RATIO = 0.9
# How far back the joint filter's grade track tells how fast the road's grade changes, for the force
# steps' noise (samples: 30 s).
GRADE_CHANGE_WINDOW = 300
# The speed derivative's first seconds after the signal chain (re)starts are its window's edge: a force
# step there (the EPA 65 mph cycle begins at speed) put the LMTV's mass on its lower bound.
STEP_SETTLE_S = 5.0
# Floors under a calibration's sigmas (see Pipeline.calibration) [U].
MIN_GAIN_SIGMA = 0.01
MIN_CRR_SIGMA = 0.0005


@dataclass
class Pipeline(ResumedEngineConstants):
    emit: Callable[[Estimate], None]
    config: AgentConfig = field(default_factory=AgentConfig)
    # The decoded vehicle state it reads; None: its own, fed by on_group (the pipeline run alone).
    vehicle_state: VehicleState | None = None

    def __post_init__(self) -> None:
        self._use_calibrated_tyres()
        self._feeds_state = self.vehicle_state is None
        self.state = VehicleState(WANTED_GROUPS) if self.vehicle_state is None else self.vehicle_state
        self.friction = FrictionCurve()
        self.grade = History()
        self.grade_sigma = History()
        self._no_accelerometer = History()  # what the accelerometer reads when it is not to be used
        self._inclinometer = InclinometerOffset()
        self._orientation = OrientationCheck()
        # Resumed from a checkpoint, until EC1 is heard.
        self._speed_t: list[float] = []
        self._newest_speed_t = -math.inf
        self.speed_out_of_order = 0
        self._speed_v: list[float] = []
        self._tvr = tvr_window_init()
        self._grade_input: list[tuple[float, float, bool]] = []  # (t, value, is_speed), in arrival order
        self._grade_filter = grade_filter_init()
        self._live_grade_filter = grade_trend_init()
        self._grade_published_from = math.inf  # until the filters start
        self._filters: dict[FilterKind, PayloadAwareFilter] = {}
        self.joint_grade: bool | None = None  # decided once the first speed samples are in
        # The last (t, φ, a, force known) rows of the joint filter's batch: a force step may span two.
        self._step_tail: list[tuple[float, np.ndarray, float, bool]] = []
        self._recent_w: list[float] = []  # the joint filter's g·sin α over the last GRADE_CHANGE_WINDOW
        self._signals_from = math.inf  # the first wheel-speed sample since the signal chain (re)started
        self._stopped_since: float | None = None
        self._resumed = False  # publish what was resumed from at the first group heard
        self.outages = 0
        self.newest_frame_time = -math.inf
        self.samples = 0
        self.accepted = 0

    def _use_calibrated_tyres(self) -> None:
        """The truck's own rolling resistance, as a drive at known mass measured it, for the tyres'."""
        calibration = self.config.calibration
        if calibration is not None and self.config.calibration_mass_kg is None:
            self.config = replace(self.config, tyre_crr=calibration.crr, tyre_crr_sigma=calibration.crr_sigma)

    # --- the vehicle state it reads ----------------------------------------------------------

    @property
    def specific_force(self) -> History:
        return self.state.specific_force if self.config.use_accelerometer else self._no_accelerometer

    # --- input --------------------------------------------------------------------------------

    def on_group(self, group: Decoded) -> None:
        if self._feeds_state:
            self.state.feed(group)
        t = group.timestamp
        self.newest_frame_time = max(self.newest_frame_time, t)
        if self._resumed:
            self._resumed = False
            self._publish_learned(t)
        handler = _HANDLERS.get(group.name)
        if handler is not None:
            handler(self, t, group.values)

    def _on_eec3(self, t: float, v: dict[str, float | None]) -> None:
        rpm = self.state.engine_rpm.at(t)
        if v["NominalFrictionPctTorque"] is not None and rpm is not None:
            self.friction.add(rpm, v["NominalFrictionPctTorque"])

    def _on_vdc2(self, t: float, v: dict[str, float | None]) -> None:
        # Each sample goes to the grade filter's next batch (the state holds its history).
        if v["LongitudinalAcceleration"] is not None and self.config.use_accelerometer:
            self._grade_input.append((t, v["LongitudinalAcceleration"], False))

    def _on_ccvs1(self, t: float, v: dict[str, float | None]) -> None:
        speed = v["WheelBasedVehicleSpeed"]
        if speed is None:
            return
        if t <= self._newest_speed_t:
            # A repeat, or older than a sample already differentiated (the TVR window only moves on).
            self.speed_out_of_order += 1
            return
        if t - self._newest_speed_t > OUTAGE_S and self._newest_speed_t > -math.inf:
            self._restart_signals()
        self._newest_speed_t = t
        self._signals_from = min(self._signals_from, t)
        self._speed_t.append(t)
        self._speed_v.append(speed / 3.6)
        self._grade_input.append((t, speed / 3.6, True))
        self._watch_stops(t, speed / 3.6)
        if len(self._speed_t) >= self.config.speed_batch:
            self._differentiate()

    # --- processing ---------------------------------------------------------------------------

    def _watch_stops(self, t: float, speed: float) -> None:
        if speed < STANDSTILL_MPS:
            if self._stopped_since is None:
                self._stopped_since = t
            return
        if (
            self._stopped_since is not None
            and t - self._stopped_since >= self.config.payload_stop_s
            and self.config.calibration_mass_kg is None  # a calibration drive's mass is known throughout
        ):
            for mass_filter in self._filters.values():
                mass_filter.parked()
        self._stopped_since = None

    def _restart_signals(self) -> None:
        """After an outage: finish what came before it, then differentiate and filter grade afresh."""
        if self._speed_t:
            self._differentiate()
        self._speed_t.clear()
        self._speed_v.clear()
        self._tvr = tvr_window_init()
        self._signals_from = math.inf
        self._grade_filter = grade_filter_init()
        self._live_grade_filter = grade_trend_init()
        self._stopped_since = None
        self.outages += 1

    def _decide_grade_source(self) -> bool:
        """Accelerometer grade when VDC2 has been heard; else grade jointly with mass. False while
        it is too early to tell."""
        if self.joint_grade is not None:
            return True
        if self._speed_t[-1] - self._speed_t[0] < ACCELEROMETER_WAIT_S:
            return False
        self._start_filters(joint_grade=not (self.config.use_accelerometer and self.specific_force.times))
        return True

    def _start_filters(self, joint_grade: bool) -> None:
        self.joint_grade = joint_grade
        # The grade of the samples waiting for this decision was never there to publish when they came.
        self._grade_published_from = self.newest_frame_time
        gain, _ = self._gain()
        known = self.config.calibration_mass_kg
        prior = parameter_prior(
            # The filter's first parameter is k/m (see _gain): its prior, k's over the prior mass.
            prior_mass_kg=(
                (self.config.prior_mass_kg if known is None else known) + self.config.wheel_rotating_mass_kg
            )
            / gain,
            prior_crr=self.config.tyre_crr,
            joint_grade=self.joint_grade,
            offset_sigma_mps2=0.0 if self.joint_grade else MOUNTING_SIGMA_MPS2,
        )
        # RLS's one forgetting factor cannot follow a road's grade (it published null in 34 of 36 runs
        # without an accelerometer): there only the Kalman filter runs.
        for kind in ("kalman",) if self.joint_grade else FILTER_KINDS:
            mass_filter = PayloadAwareFilter(kind, prior)
            if self.joint_grade:
                mass_filter.drift = JOINT_GRADE_DRIFT
            self._filters[kind] = mass_filter

    def _differentiate(self) -> None:
        if not self._decide_grade_source():
            return  # the speed samples wait in their batch
        if self._grade_input and not self.joint_grade:
            t_in, value, is_speed = zip(*self._grade_input, strict=True)
            t_out, grade, sigma, self._grade_filter = grade_filter_update(
                t_in, value, is_speed, self._grade_filter
            )
            for ti, gi, si in zip(t_out.tolist(), grade.tolist(), sigma.tolist(), strict=True):
                if math.isfinite(gi):
                    self.grade.append(ti, gi)
                    self.grade_sigma.append(ti, si)
            t_out, grade, sigma, self._live_grade_filter = grade_trend_update(
                t_in, value, is_speed, self._live_grade_filter, LIVE_GRADE_RATE
            )
            live = [
                (ti, gi, si)
                for ti, gi, si, speed in zip(
                    t_out.tolist(), grade.tolist(), sigma.tolist(), is_speed, strict=True
                )
                if speed and math.isfinite(gi)
            ]
            self._emit_live_grade(live)
        self._grade_input.clear()
        t_out, a_out, s_out, self._tvr = tvr_window_update(
            np.asarray(self._speed_t),
            np.asarray(self._speed_v),
            self._tvr,
            dt=SPEED_PERIOD_S,
            alpha=self.config.tvr_alpha,
            tol=self.config.tvr_tol,
            solve_each_sample=False,
            method=self.config.tvr_method,
        )
        self._speed_t.clear()
        self._speed_v.clear()
        rows = [row for row in map(self._sample, t_out.tolist(), a_out.tolist(), s_out.tolist()) if row]
        if rows:
            self._estimate(rows)

    def _sample(
        self, t: float, accel: float, speed: float
    ) -> tuple[float, float, float, float, float, bool] | None:
        """One regression row for instant t, or None where the grade or the derivative is missing.
        With a joint grade the row's grade is NaN: the mass filter estimates it."""
        grade = math.nan if self.joint_grade else self.grade.at(t + SMOOTHING_LAG_S)
        if grade is None or not (math.isfinite(accel) and math.isfinite(speed)):
            return None
        measured = None if self.joint_grade else self.specific_force.mean(t - 0.05, t + 0.05)
        if measured is not None and speed > MIN_SPEED_MPS:
            self._orientation = orientation_update(self._orientation, accel, measured)
        force = self._tractive_force(t, speed, accel)
        if force is not None and not self.joint_grade:
            # Gravity pulls on the vehicle's mass, not on the wheels' rotating mass the filter's
            # 1/m includes: m·g·sin α = (m + m_rot)·g·sin α − m_rot·g·sin α, the last part added
            # here so the filter's g·sin α term may act on its whole 1/m.
            force += self.config.wheel_rotating_mass_kg * G * math.sin(math.atan(grade))
        valid = (
            force is not None
            and self._engine_inertia_share(t, speed) <= MAX_ENGINE_INERTIA_SHARE
            and force > MIN_EXCITATION_MPS2 * self.config.prior_mass_kg
            and speed > MIN_SPEED_MPS
            and not self.state.braking.any_above(t - GUARD_S, t + GUARD_S, 0.5)
            and not self.state.shifting.any_above(t - SETTLE_S, t + GUARD_S, 0.5)
            and not self.state.unlocked.any_above(t - SETTLE_S, t + GUARD_S, 0.5)
            and self._derivative_agrees(measured, accel, grade)
        )
        if not self.joint_grade:
            pitch = self.state.pitch_deg.mean(t - 0.05, t + 0.05)
            if pitch is not None:
                self._inclinometer = inclinometer_update(
                    self._inclinometer, t, G * math.sin(math.atan(grade)), pitch
                )
        return t, accel, speed, grade, math.nan if force is None else force, valid

    def _engine_inertia_share(self, t: float, speed: float) -> float:
        """J_e·(ω/v)² over the prior mass: how much of the inertia is the engine's at this ratio."""
        rpm = self.state.engine_rpm.at(t)
        if rpm is None or speed <= 0:
            return math.inf
        ratio = rpm * (2 * math.pi / 60) / speed
        return self.engine_inertia_kgm2 * ratio * ratio / self.config.prior_mass_kg

    def _derivative_agrees(self, measured: float | None, accel: float, grade: float) -> bool:
        """Whether dv/dt from TVR matches the accelerometer less gravity (where there is one)."""
        if measured is None:
            return True
        return abs(measured - G * math.sin(math.atan(grade)) - accel) <= MAX_ACCEL_DISAGREEMENT

    @property
    def primary_filter(self) -> FilterKind:
        return "kalman" if self.joint_grade else self.config.mass_filter

    def _estimate(self, rows: list[tuple[float, float, float, float, float, bool]]) -> None:
        t, accel, speed, grade, force, valid = (np.array(column) for column in zip(*rows, strict=True))
        phi = regressor(np.nan_to_num(force), speed, None if self.joint_grade else np.sin(np.arctan(grade)))
        if self.joint_grade:
            force, coupled = self._coupled_force(t, speed, force)
            phi = regressor(np.nan_to_num(force), speed, None)
            joint = self._joint_samples(t, speed, force, valid, phi, accel, coupled)
            tracks = self._update_filters(phi, accel, valid, joint)
            self._recent_w += tracks[self.primary_filter][:, 4].tolist()
            del self._recent_w[:-GRADE_CHANGE_WINDOW]
            estimate = self._physical(self._filters[self.primary_filter].state)
            offset, offset_sigma = 0.0, 0.0
            grade, grade_sigma = self._joint_grade(tracks[self.primary_filter][:, 4], estimate)
        else:
            # (The grade went out as the grade filter made it: _emit_live_grade.)
            offset, offset_sigma = self._accelerometer_offset(
                self._physical(self._filters[self.primary_filter].state)
            )
        newest = self.newest_frame_time
        for ti, ai, vi in zip(t.tolist(), accel.tolist(), speed.tolist(), strict=True):
            self.emit(Estimate("accel_mps2", ai, newest, ti))
            self.emit(Estimate("speed_mps", vi, newest, ti))
        if self.joint_grade:
            for ti, gi, si in zip(t.tolist(), grade.tolist(), grade_sigma.tolist(), strict=True):
                self.emit(Estimate("grade", gi, newest, ti, (gi - 1.96 * si, gi + 1.96 * si)))
        if not self.joint_grade:
            self._update_filters(phi, accel, valid)
            estimate = self._physical(self._filters[self.primary_filter].state)
        self._emit_parameters(float(t[-1]), estimate, offset, offset_sigma)
        if not self.joint_grade and misoriented(self._orientation):
            # Its readings would only mislead grade and mass: carry on as a bus without one.
            self._start_filters(joint_grade=True)

    def _emit_live_grade(self, live: list[tuple[float, float, float]]) -> None:
        """The accelerometer's grade at each wheel-speed sample as the grade-trend filter has it then,
        less the mounting offset it cannot tell from road (known from the mass filters as they are).

        This is what a live user can have at that instant (t_sim: no later frame went into it); it lags
        the road by LIVE_GRADE_LAG_S (t_ref). The mass filter reads its own grade a second later, and the
        speed derivative is 1.5 s late already: published that way, the grade would be 2.5 s late."""
        live = [sample for sample in live if sample[0] >= self._grade_published_from]
        if not live or not self._filters:
            return
        offset, offset_sigma = self._accelerometer_offset(
            self._physical(self._filters[self.primary_filter].state)
        )
        for ti, gi, si in live:
            grade = math.tan(math.asin(max(-0.95, min(0.95, math.sin(math.atan(gi)) - offset / G))))
            sigma = math.hypot(si, offset_sigma / G)
            self.emit(
                Estimate(
                    "grade", grade, ti, ti - LIVE_GRADE_LAG_S, (grade - 1.96 * sigma, grade + 1.96 * sigma)
                )
            )

    def _update_filters(
        self, phi: np.ndarray, accel: np.ndarray, valid: np.ndarray, joint: JointSamples | None = None
    ) -> dict[str, np.ndarray]:
        self.samples += len(accel)
        self.accepted += int(valid.sum())
        return {kind: f.update(phi, accel, valid.astype(bool), joint) for kind, f in self._filters.items()}

    def _joint_samples(
        self,
        t: np.ndarray,
        speed: np.ndarray,
        force: np.ndarray,
        valid: np.ndarray,
        phi: np.ndarray,
        accel: np.ndarray,
        coupled: np.ndarray,
    ) -> JointSamples:
        """What each sample may teach the joint filter (estimators/joint_grade.py): the grade wherever the
        wheel force is known (locked, or an open converter past its coupling point), the road load where
        the sample is valid, the mass at a force step."""
        known = np.array(
            [
                math.isfinite(fi)
                and vi > MIN_SPEED_MPS
                and ti >= self._signals_from + STEP_SETTLE_S
                and (ci or self._wheel_force_known(ti, vi))
                for ti, vi, fi, ci in zip(
                    t.tolist(), speed.tolist(), force.tolist(), coupled.tolist(), strict=True
                )
            ],
            bool,
        )
        history = self._step_tail + list(zip(t.tolist(), phi, accel.tolist(), known.tolist(), strict=True))
        h_t, h_phi, h_accel, h_known = zip(*history, strict=True)
        step_phi, step_accel = force_steps(h_t, np.array(h_phi), h_accel, h_known, self.config.prior_mass_kg)
        carried = len(self._step_tail)
        self._step_tail = history[-STEP_LAG_SAMPLES:]
        levels = np.where(known, Level.GRADE, Level.NONE)
        levels = np.where(valid.astype(bool), Level.ROAD_LOAD, levels)
        w = np.asarray(self._recent_w)
        change = w[STEP_LAG_SAMPLES:] - w[:-STEP_LAG_SAMPLES] if w.size > STEP_LAG_SAMPLES else np.zeros(1)
        step_var = step_variance(math.sqrt(float(np.mean(change * change))))
        return JointSamples(
            levels, self._inv_mass_bounds(), step_phi[carried:], step_accel[carried:], step_var
        )

    def _wheel_force_known(self, t: float, speed: float) -> bool:
        """No brake, shift or open converter near t, and not in a gear so low that the engine's inertia
        dominates: the wheel force computed from torque is the one on the road."""
        return (
            self._engine_inertia_share(t, speed) <= MAX_ENGINE_INERTIA_SHARE
            and not self.state.braking.any_above(t - GUARD_S, t + GUARD_S, 0.5)
            and not self.state.shifting.any_above(t - SETTLE_S, t + GUARD_S, 0.5)
            and not self.state.unlocked.any_above(t - SETTLE_S, t + GUARD_S, 0.5)
        )

    def _coupled_force(
        self, t: np.ndarray, speed: np.ndarray, force: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The wheel force where the converter is open but coupled (torque ratio 1, see
        CONVERTER_COUPLED_SPEED_RATIO), not braking or shifting: the engine's torque, less what spins up
        its own inertia, at the turbine's speed. Returns the forces and where they were replaced."""
        force = force.copy()
        coupled = np.zeros(force.shape, bool)
        for i, (ti, vi) in enumerate(zip(t.tolist(), speed.tolist(), strict=True)):
            if (
                vi <= MIN_SPEED_MPS
                or self.reference_torque_nm is None
                or not self.state.unlocked.any_above(ti - SETTLE_S, ti + GUARD_S, 0.5)
                or self.state.braking.any_above(ti - GUARD_S, ti + GUARD_S, 0.5)
                or self.state.shifting.any_above(ti - SETTLE_S, ti + GUARD_S, 0.5)
            ):
                continue
            pct = self.state.torque_pct.mean(ti - 0.05, ti + 0.05)
            rpm = self.state.engine_rpm.mean(ti - 0.05, ti + 0.05)
            turbine = self.state.turbine_rpm.mean(ti - 0.05, ti + 0.05)
            before, after = self.state.engine_rpm.at(ti - 0.2), self.state.engine_rpm.at(ti + 0.2)
            if None in (pct, rpm, turbine, before, after) or turbine < CONVERTER_COUPLED_SPEED_RATIO * rpm:
                continue
            spin_up = self.engine_inertia_kgm2 * (after - before) / 0.4 * (2 * math.pi / 60)
            torque = (pct - self.friction.at(rpm)) / 100.0 * self.reference_torque_nm - spin_up
            force[i] = torque * turbine * (2 * math.pi / 60) / vi * self.config.driveline_efficiency
            coupled[i] = True
        return force, coupled

    def _inv_mass_bounds(self) -> tuple[float, float]:
        """The joint filter's bounds on k/m, from the installation's plausible mass range."""
        prior = self.config.prior_mass_kg
        lightest, heaviest = self.config.mass_range_kg or (0.5 * prior, 2.0 * prior)
        rotating = self.config.wheel_rotating_mass_kg
        gain, _ = self._gain()
        return inv_mass_bounds(lightest + rotating, heaviest + rotating, gain)

    def _joint_grade(self, w: np.ndarray, estimate: PhysicalEstimate) -> tuple[np.ndarray, np.ndarray]:
        """Grade and its deviation from the joint filter's g·sin α track.

        w = g·sin α · m/(m + m_rot): gravity acts on the vehicle's mass only (see _sample)."""
        rotating = self.config.wheel_rotating_mass_kg
        share = 1.0 - rotating / (estimate.mass_kg + rotating)
        grade = np.tan(np.arcsin(np.clip(w / (G * share), -0.95, 0.95)))
        return grade, np.full(grade.shape, estimate.g_half_width / 1.96 / G)

    def _accelerometer_offset(self, estimate: PhysicalEstimate) -> tuple[float, float]:
        """The mounting offset (m/s²) and its deviation: from the inclinometer where there is one,
        else from the identified C1/m against the tyres' rolling resistance."""
        if self._inclinometer.weight >= INCLINOMETER_MIN_S:
            # The comparison is only as good as the filter's grade, ~0.01 m/s² over a few seconds.
            return self._inclinometer.offset_mps2, 0.01 / math.sqrt(self._inclinometer.weight / 5.0)
        inertial = estimate.mass_kg + self.config.wheel_rotating_mass_kg
        return offset_from_rolling_resistance(
            estimate.c1_n / inertial,
            (estimate.c1_half_width / 1.96 / inertial) ** 2,
            self.config.tyre_crr,
            self.config.tyre_crr_sigma,
        )

    def _gain(self) -> tuple[float, float]:
        """The tractive gain k and its relative sigma, for reading the filter's k/m as a mass: measured
        by a calibration drive, else 1 ± what the installation leaves unknown. On a calibration drive k
        is what is learned (1 is its prior)."""
        calibration = self.config.calibration
        if calibration is not None and self.config.calibration_mass_kg is None:
            return calibration.tractive_gain, calibration.tractive_gain_sigma
        if self.config.calibration_mass_kg is not None:
            return 1.0, 0.0
        return 1.0, self.config.tractive_gain_sigma

    def _measured_gain(self, state: ParameterState) -> tuple[float, tuple[float, float]]:
        """On a calibration drive: k = (known mass) · (k/m) identified, with its 95 % interval."""
        assert self.config.calibration_mass_kg is not None
        rotating = self.config.wheel_rotating_mass_kg
        known = self.config.calibration_mass_kg + rotating
        seen = physical(state, rotating)  # the mass at k = 1
        low, high = seen.mass_ci95
        return known / (seen.mass_kg + rotating), (known / (high + rotating), known / (low + rotating))

    def _physical(self, state: ParameterState) -> PhysicalEstimate:
        rotating = self.config.wheel_rotating_mass_kg
        if self.config.calibration_mass_kg is not None:
            return physical(state, rotating, self._measured_gain(state)[0])
        gain, sigma = self._gain()
        return physical(state, rotating, gain, sigma)

    def calibration(self) -> Calibration | None:
        """What this calibration drive has learned so far (None: not one, or nothing learned yet)."""
        known = self.config.calibration_mass_kg
        if known is None or not self._filters or self.accepted == 0:
            return None
        state = self._filters[self.primary_filter].state
        gain, (low, high) = self._measured_gain(state)
        estimate = physical(state, self.config.wheel_rotating_mass_kg, gain)  # as _physical reads it
        offset = 0.0 if self.joint_grade else self._accelerometer_offset(estimate)[0]
        c1 = estimate.c1_n + offset * (known + self.config.wheel_rotating_mass_kg)
        weight = known * G
        learned = (high - low) / (2 * 1.96) / gain
        return Calibration(
            tractive_gain=float(gain),
            # k is as uncertain as the known mass too. Residuals 0.1 s apart are correlated, so the
            # filter's interval is optimistic; and k moves from drive to drive with the accessories' duty
            # and the tyres' temperature [U].
            tractive_gain_sigma=max(
                math.hypot(learned, self.config.calibration_mass_sigma_kg / known), MIN_GAIN_SIGMA
            ),
            crr=float(c1 / weight),
            crr_sigma=max(float(estimate.c1_half_width / 1.96 / weight), MIN_CRR_SIGMA),
            mass_kg=known,
            valid_excitation_s=SPEED_PERIOD_S * self.accepted,
        )

    def _emit_parameters(
        self, t: float, estimate: PhysicalEstimate, offset: float, offset_sigma: float
    ) -> None:
        newest = self.newest_frame_time
        primary = self.primary_filter
        rotating = self.config.wheel_rotating_mass_kg
        self.emit(Estimate("mass_kg", estimate.mass_kg, newest, t, estimate.mass_ci95))
        # The filter's C1/m is C_rr·g less the offset: put the offset back into rolling drag.
        c1 = estimate.c1_n + offset * (estimate.mass_kg + rotating)
        for name, value, half in (
            ("c1_n", c1, estimate.c1_half_width),
            ("c2_n_per_mps", estimate.c2_n_per_mps, estimate.c2_half_width),
            ("c3_n_per_mps2", estimate.c3_n_per_mps2, estimate.c3_half_width),
        ):
            self.emit(Estimate(name, value, newest, t, (value - half, value + half)))
        if self.specific_force.times:
            flagged = misoriented(self._orientation)
            if not self.joint_grade:
                g, half = estimate.g_mps2, estimate.g_half_width
                self.emit(Estimate("g_mps2", g, newest, t, (g - half, g + half)))
                flagged = flagged or not (PLAUSIBLE_G[0] <= g + half and g - half <= PLAUSIBLE_G[1])
            self.emit(Estimate("accelerometer_misoriented", 1.0 if flagged else 0.0, newest, t))
        if not self.joint_grade:
            half = 1.96 * offset_sigma
            self.emit(
                Estimate("accelerometer_offset_mps2", offset, newest, t, (offset - half, offset + half))
            )
        for kind, mass_filter in self._filters.items():
            if kind != primary:
                other = self._physical(mass_filter.state)
                self.emit(Estimate(f"mass_kg/{kind}", other.mass_kg, newest, t, other.mass_ci95))
        if self.config.calibration_mass_kg is not None:
            gain, gain_ci = self._measured_gain(self._filters[primary].state)
        else:
            gain, relative = self._gain()
            gain_ci = (gain * (1 - 1.96 * relative), gain * (1 + 1.96 * relative))
        self.emit(Estimate("tractive_gain", gain, newest, t, gain_ci))
        self.emit(Estimate("payload_changes", float(self._filters[primary].changes), newest, t))
        # How much driving the mass has been learned from, for judging it (valid samples are 0.1 s).
        self.emit(Estimate("valid_excitation_s", SPEED_PERIOD_S * self.accepted, newest, t))

    def _tractive_force(self, t: float, speed: float, accel: float) -> float | None:
        """Force at the wheels that accelerates the vehicle's translating and wheel masses.

        Locked in gear the engine turns at ω = k·v with k = ω/v, so accelerating its inertia takes
        J_e·k²·a of the wheel force: that part is taken off here, from SPN 1794 and the measured k.
        """
        if self.reference_torque_nm is None or speed < 0.5:
            return None
        pct = self.state.torque_pct.mean(t - 0.05, t + 0.05)
        rpm = self.state.engine_rpm.mean(t - 0.05, t + 0.05)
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

    # --- learned state, for checkpoints ----------------------------------------------------------

    def learned(self) -> LearnedState:
        """What the chain has learned about the vehicle, as opposed to the signals in flight."""
        return LearnedState(
            joint_grade=self.joint_grade,
            filters={kind: (f.state, f.drift, f.changes) for kind, f in self._filters.items()},
            samples=self.samples,
            accepted=self.accepted,
            reference_torque_nm=self.reference_torque_nm,
            engine_inertia_kgm2=self.engine_inertia_kgm2,
            friction_points=self.friction.points(),
            inclinometer=self._inclinometer,
            orientation=self._orientation,
            calibration=self.calibration() or self.config.calibration,
        )

    def resume(self, learned: LearnedState) -> None:
        """Carry on from ``learned`` (a pending payload candidate is not kept: the next stop forks one)."""
        self.joint_grade = learned.joint_grade
        self._filters = {}
        for kind, (state, drift, changes) in learned.filters.items():
            self._filters[kind] = PayloadAwareFilter(kind, state, drift, changes=changes)
        self.samples, self.accepted = learned.samples, learned.accepted
        self.resume_engine_constants(learned.reference_torque_nm, learned.engine_inertia_kgm2)
        for rpm, pct in learned.friction_points:
            self.friction.add(rpm, pct)
        self._inclinometer = learned.inclinometer
        self._orientation = learned.orientation
        # One given on the command line is newer than the checkpoint's.
        if (
            learned.calibration is not None
            and self.config.calibration_mass_kg is None
            and self.config.calibration is None
        ):
            self.config = replace(self.config, calibration=learned.calibration)
            self._use_calibrated_tyres()
        self._resumed = bool(self._filters)
        self._grade_published_from = -math.inf  # the filters are running: every grade is published

    def _publish_learned(self, t: float) -> None:
        """The resumed mass and resistance, before the signal chain has produced its first sample."""
        estimate = self._physical(self._filters[self.primary_filter].state)
        offset, offset_sigma = (0.0, 0.0) if self.joint_grade else self._accelerometer_offset(estimate)
        self._emit_parameters(t, estimate, offset, offset_sigma)

    def finish(self) -> None:
        """Process speed samples still waiting for a TVR batch (end of a recording)."""
        if self._speed_t:
            self._differentiate()


# The signals the pipeline reads, from the vehicle state or as its handlers' samples: what it asks the
# state to hold (so the decoder unpacks nothing else).
WANTED_GROUPS: dict[str, tuple[str, ...]] = {
    "EEC1": ("ActualEnginePctTorque", "ActualEnginePctTorqueFrac", "EngineSpeed"),
    "EEC3": ("NominalFrictionPctTorque",),
    "EC1": ("EngineReferenceTorque", "EngineMomentOfInertia"),
    "ETC1": ("TransShiftInProcess", "TorqueConverterLockupEngaged", "TransInputShaftSpeed"),
    "EBC1": ("BrakePedalPosition", "EBSBrakeSwitch"),
    "VDC2": ("LongitudinalAcceleration",),
    "CCVS1": ("BrakeSwitch", "WheelBasedVehicleSpeed"),
    "SSI": ("PitchAngle", "PitchAngleFigureOfMerit"),
}
_HANDLERS: dict[str, Callable[[Pipeline, float, dict[str, float | None]], None]] = {
    "EEC3": Pipeline._on_eec3,
    "VDC2": Pipeline._on_vdc2,
    "CCVS1": Pipeline._on_ccvs1,
}
