"""The agent's health monitor: model-based residuals, a CUSUM on each, and the ECUs' own trouble codes.

It reads the same decoded groups as the estimation pipeline (plus fuel, temperatures and oil pressure)
and the pipeline's estimates (speed, acceleration and grade per instant, and the learned mass and
resistance). Each residual's model is learned from the truck itself while it is assumed healthy,
then calibrated on the blocks that follow, then watched:

| alarm (health/<name>) | residual | model | fault it is for |
|---|---|---|---|
| ``engine_friction`` | EEC1 torque less EEC3 nominal friction, idling free at a stop | none | friction wear |
| ``force_balance`` | EEC1 net torque less the frozen road load's | estimator's m, C1..C3 | wear, drag |
| ``fuel_efficiency`` | LFE1 fuel rate over a learned speed × torque map | BSFC × power, by bin | injectors |
| ``oil_pressure`` | EFL/P1 oil pressure over a learned pump law | log-linear | pump wear |
| ``coolant_high`` / ``coolant_low`` | ET1 coolant temperature once warm | band top / bottom | thermostat |

Thresholds, for a stated false-alarm rate: every channel's CUSUM (k half the shift it is tuned to
find fastest: one block standard deviation, and 1.5 for the force balance, whose friction fault is
1.5-4) gets an in-control average run length of FALSE_ALARM_MARGIN times the test
horizon (two hours of driving) times the number of channels, counted in its own blocks, so that all
channels together raise a false alarm less than once in ten such horizons if the blocks were
independent and normal. The standard deviation never falls below a floor per channel, the smallest
change worth reporting, which also guards against a calibration that happened to be quiet. Where a
healthy mean is a range (the regulated coolant), the CUSUM measures from the range's edge, so the
rate holds at any point in it (see channel.py).

DM1 from every ECU goes into the active-DTC list; each code that becomes active, changes its count or
clears is published as ``health/dtc/<source>/<spn>.<fmi>``, and each lamp as ``health/lamp/<name>``.
"""

from __future__ import annotations

import copy
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from fume_agent.decoder import Decoded
from fume_agent.estimators.road_load import RoadLoad
from fume_agent.health.channel import Channel, ChannelSpec
from fume_agent.health.detectors import cusum_threshold
from fume_agent.health.dtc import DtcTracker
from fume_agent.health.force_balance import (
    ForceSample,
    engine_friction_residual,
    force_balance_residual,
    force_balance_sensitivity,
)
from fume_agent.health.fuel import FuelMap
from fume_agent.health.learned import ForceBalanceReference, HealthLearned, LaggedLoad
from fume_agent.health.thermal import WARM_COOLANT_C, OilPressureLaw
from fume_agent.shared_types import AgentConfig, Estimate
from fume_agent.signals import History, SpeedMap
from fume_agent.vehicle_state import ResumedEngineConstants, VehicleState, mean_of

HORIZON_S = 7200.0  # the stated test horizon: two hours of driving
FALSE_ALARM_MARGIN = 10.0  # ... and an in-control run length ten times that, all channels together

CHANNELS = (
    # At idle the engine drives accessories that switch unannounced (air compressor, A/C, fan): about 1 %
    # of reference torque for a loaded compressor, as much as the fault, so their range is learned.
    ChannelSpec(
        "engine_friction", +1, block_s=5.0, unit="% ref torque", sigma_floor=0.1, switching_loads=True
    ),
    # Friction 1.1x is 0.5-1.1 % of reference torque, 1.5-4 block standard deviations (0.15-0.5 %).
    ChannelSpec("force_balance", +1, block_s=10.0, unit="% ref torque", sigma_floor=0.15, design_shift=1.5),
    # A bin's factor is learned from ten seconds of it: transients there leave it a few percent off (up
    # to +2.2 % for whole blocks at a motorway cruise's bins, an hour into the long-haul cycle).
    ChannelSpec("fuel_efficiency", +1, block_s=10.0, unit="%", sigma_floor=3.0),
    ChannelSpec("oil_pressure", -1, block_s=20.0, unit="%", sigma_floor=2.0),
    # Both are judged from the regulated band's edges (HealthConfig), which cover the load: what is
    # left is ET1's resolution of a kelvin above, and below a few kelvin of dips on long descents.
    ChannelSpec("coolant_high", +1, block_s=30.0, unit="K", sigma_floor=1.0, calibration_blocks=10),
    ChannelSpec("coolant_low", -1, block_s=30.0, unit="K", sigma_floor=2.5, calibration_blocks=10),
)

# Force balance: the estimator's mass and resistance are first taken after this much valid excitation
# (its mass is within 2 % by 120 s), and again as long after a payload change it reports. From then on
# the reference is the estimator as it was REFERENCE_LAG_S of excitation earlier, and it moves only
# while the detector sees nothing: the estimator keeps learning the aerodynamic split as the speeds
# widen, but it also takes wear into C1 over time, which the lag and the hold keep out of the reference.
# Each move re-judges the calibration's own samples under the new reference (and the friction map as
# learned by then), so the healthy level moves with it; a block's spread widens with the reference's
# mass and C1 uncertainty by how far its operating point is from the calibration's (see channel.py).
FREEZE_EXCITATION_S = 150.0
REFERENCE_LAG_S = 120.0
REFERENCE_STEP_S = 10.0  # ... taken in steps of this much excitation: each re-judges the calibration
MIN_SPEED_MPS = 3.0
MIN_NET_TORQUE_PCT = 5.0  # driving, not coasting: on overrun the engine reports no indicated torque
GUARD_S = 0.5
SETTLE_S = 1.5
SLOPE_WINDOW_S = 0.1  # either side of the instant: SSI comes every 100 ms
# The pipeline's grade is matched to its acceleration and speed by the time it refers to, nearest within
# half their 0.1 s spacing: published live it runs ahead of them, and on its own time grid.
GRADE_MATCH_S = 0.05
PENDING_INSTANTS = 600  # a minute of instants waiting for their grade; older ones are dropped
# Engine friction: standing, on the brake, accelerator up, for this long around the instant judged.
IDLE_BEFORE_S, IDLE_AFTER_S, IDLE_LAG_S = 3.0, 1.0, 1.5
IDLE_SAMPLE_S = 1.0
# The standstill speed and the brake position of the idle check are the installation's (HealthConfig):
# the emulated CCVS1's 0.07 km/h of noise at a stop and its transmission's 5 % are no real truck's.
# Fuel: the map is learned from this much working operation, then the residual only where it applies.
FUEL_FIT_S = 200.0
FUEL_MIN_WORK_PCT = 10.0  # below, idle fuel dominates and a worn injector hardly shows


def _thresholds() -> dict[str, float]:
    """h per channel: ARL0 = margin × horizon × channels, in the channel's blocks."""
    return {
        spec.name: cusum_threshold(
            FALSE_ALARM_MARGIN * len(CHANNELS) * HORIZON_S / spec.block_s, spec.cusum_k
        )
        for spec in CHANNELS
    }


@dataclass(frozen=True)
class HealthConfig:
    driveline_efficiency: float
    wheel_rotating_mass_kg: float
    # The edges of the coolant's regulated band (see AgentConfig); None: the calibrated level only.
    coolant_regulated_max_c: float | None = None
    coolant_regulated_min_c: float | None = None
    standstill_kph: float = AgentConfig.standstill_kph
    idle_brake_pct: float = AgentConfig.idle_brake_pct

    @classmethod
    def of(cls, config: AgentConfig) -> HealthConfig:
        """The health monitor's share of the agent's installation."""
        return cls(
            config.driveline_efficiency,
            config.wheel_rotating_mass_kg,
            config.coolant_regulated_max_c,
            config.coolant_regulated_min_c,
            config.standstill_kph,
            config.idle_brake_pct,
        )


def _slope_grade(pitch_deg: float) -> float:
    return math.tan(math.radians(pitch_deg))


class HealthMonitor(ResumedEngineConstants):
    def __init__(
        self,
        emit: Callable[[str, float, float, dict[str, Any]], None],
        config: HealthConfig,
        vehicle_state: VehicleState | None = None,
    ):
        """``emit(name, value, t_sim, extra)`` for every health sample; ``t_ref`` is in ``extra``. It reads
        ``vehicle_state`` (None: its own, fed by on_group: the monitor run alone)."""
        self.config = config
        self._feeds_state = vehicle_state is None
        self.state = VehicleState(WANTED_GROUPS) if vehicle_state is None else vehicle_state
        self._emit_sample = emit
        thresholds = _thresholds()
        edges = {
            "coolant_high": config.coolant_regulated_max_c,
            "coolant_low": config.coolant_regulated_min_c,
        }
        self.channels = {
            spec.name: Channel(spec, thresholds[spec.name], self._emit, edges.get(spec.name))
            for spec in CHANNELS
        }
        self.dtcs = DtcTracker()
        self.newest_frame_time = -math.inf
        # EEC3's friction comes in whole percent: at a given speed its rounding is a fixed error, so the
        # force balance reads the map through it instead (the idle residual's speed does not move).
        self.friction_map = SpeedMap()
        self.not_idle = History()
        self._last_idle_sample = -math.inf
        # Resumed from a checkpoint, until EC1 is heard.
        self._next_idle_check = -math.inf
        self._warm = False
        self.fuel_map = FuelMap()
        self.oil_law = OilPressureLaw()
        # From the pipeline's estimates
        self._latest: dict[str, float] = {}
        self._ci95: dict[str, tuple[float, float]] = {}
        self._instant: dict[str, float] = {}
        self._instant_t = math.nan
        self._grades = History()  # the published grade by the time it refers to (t_ref)
        self._pending: deque[tuple[float, float, float]] = deque()  # (t, accel, speed) awaiting a grade
        self.road_load: RoadLoad | None = None
        # (valid excitation, the estimator's load then, its mass and C1 standard deviations)
        self._loads: list[LaggedLoad] = []
        self._calibration_inputs: list[ForceSample] = []  # what the force balance calibrated on
        self._reference_excitation = -math.inf
        self._payload_changes = 0.0
        self._excitation_at_change = 0.0
        self._lamps: dict[str, bool] = {}

    # --- output -------------------------------------------------------------------------------

    def _emit(self, name: str, value: float, t_ref: float, extra: dict[str, Any]) -> None:
        self._emit_sample(name, value, max(self.newest_frame_time, t_ref), {"t_ref": t_ref, **extra})

    # --- the vehicle state it reads ----------------------------------------------------------

    # --- decoded groups -----------------------------------------------------------------------

    def on_group(self, group: Decoded) -> None:
        if self._feeds_state:
            self.state.feed(group)
        t = group.timestamp
        self.newest_frame_time = max(self.newest_frame_time, t)
        handler = _HANDLERS.get(group.name)
        if handler is not None:
            handler(self, t, group.values)

    def _on_eec1(self, t: float, v: dict[str, float | None]) -> None:
        if t >= self._next_idle_check:
            self._next_idle_check = t + IDLE_SAMPLE_S
            self._idle_sample(t - IDLE_LAG_S)

    def _on_eec3(self, t: float, v: dict[str, float | None]) -> None:
        friction, rpm = v["NominalFrictionPctTorque"], self.state.engine_rpm.at(t)
        if friction is not None and rpm is not None:
            self.friction_map.add(rpm, friction)

    def _on_idle_input(self, t: float, v: dict[str, float | None]) -> None:
        self._update_idle(t)

    def _on_lfe1(self, t: float, v: dict[str, float | None]) -> None:
        fuel = v["EngineFuelRate"]
        if fuel is None or self.state.shifting.any_above(t - GUARD_S, t + GUARD_S, 0.5):
            return
        pct = self.state.torque_pct.mean(t - 0.05, t + 0.05)
        rpm = self.state.engine_rpm.mean(t - 0.05, t + 0.05)
        friction = self.state.friction_pct.at(t)
        if pct is None or rpm is None or friction is None or pct - friction < FUEL_MIN_WORK_PCT:
            return
        fuel_map = self.fuel_map
        if not fuel_map.fitted:
            fuel_map.learn(rpm, pct - friction, fuel)
            if fuel_map.samples * 0.1 >= FUEL_FIT_S:
                fuel_map.fit()
            return
        residual = fuel_map.residual_pct(rpm, pct - friction, fuel)
        if residual is not None:
            self.channels["fuel_efficiency"].add(t, residual, 0.1)

    def _on_et1(self, t: float, v: dict[str, float | None]) -> None:
        coolant = v["EngineCoolantTemperature"]
        if coolant is None:
            return
        self._warm = self._warm or coolant >= WARM_COOLANT_C
        if self._warm:
            self.channels["coolant_high"].add(t, coolant, 1.0)
            self.channels["coolant_low"].add(t, coolant, 1.0)

    def _on_eflp1(self, t: float, v: dict[str, float | None]) -> None:
        pressure, oil = v["EngineOilPressure1"], self.state.value("ET1", "EngineOilTemperature1")
        rpm = self.state.engine_rpm.mean(t - 0.05, t + 0.05)
        if pressure is None or oil is None or rpm is None or rpm < 400 or pressure <= 0:
            return
        law = self.oil_law
        if not law.fitted:
            law.learn(rpm, oil, pressure)
            return
        residual = law.residual_pct(rpm, oil, pressure)
        if residual is not None:
            self.channels["oil_pressure"].add(t, residual, 0.5)

    # --- engine friction at a free idle -------------------------------------------------------

    def _update_idle(self, t: float) -> None:
        state = self.state
        speed_kph = state.value("CCVS1", "WheelBasedVehicleSpeed")
        accel_pedal_pct = state.value("EEC2", "AccelPedalPosition1")
        idle = (
            speed_kph is not None
            and speed_kph < self.config.standstill_kph
            and (state.value("EBC1", "BrakePedalPosition") or 0.0) >= self.config.idle_brake_pct
            and accel_pedal_pct is not None
            and accel_pedal_pct < 1.0
        )
        self.not_idle.append_change(t, 0.0 if idle else 1.0)

    def _idle_sample(self, t: float) -> None:
        if not self.not_idle.times or self.not_idle.times[0] > t - IDLE_BEFORE_S:
            return
        if self.not_idle.any_above(t - IDLE_BEFORE_S, t + IDLE_AFTER_S, 0.5):
            return
        pct = self.state.torque_pct.mean(t - 0.5, t + 0.5)
        friction = self.state.friction_pct.at(t)
        if pct is not None and friction is not None:
            channel = self.channels["engine_friction"]
            if t - self._last_idle_sample > IDLE_SAMPLE_S + 0.5:  # the idle was broken: another stop
                channel.new_segment()
            self._last_idle_sample = t
            channel.add(t, engine_friction_residual(pct, friction), 1.0)

    # --- the pipeline's estimates -------------------------------------------------------------

    def on_estimate(self, estimate: Estimate) -> None:
        name = estimate.name
        if name in ("accel_mps2", "speed_mps"):
            if estimate.t_ref != self._instant_t:
                self._instant_t = estimate.t_ref
                self._instant.clear()
            self._instant[name] = estimate.value
            if len(self._instant) == 2:
                self._pending.append(
                    (estimate.t_ref, self._instant["accel_mps2"], self._instant["speed_mps"])
                )
                if len(self._pending) > PENDING_INSTANTS:
                    self._pending.popleft()
                self._judge_pending()
            return
        if name == "grade":
            self._grades.append(estimate.t_ref, estimate.value)
            self._judge_pending()
            return
        self._latest[name] = estimate.value
        if estimate.ci95 is not None:
            self._ci95[name] = estimate.ci95
        if name == "valid_excitation_s":
            self._watch_road_load(estimate.value)

    def _watch_road_load(self, excitation_s: float) -> None:
        changes = self._latest.get("payload_changes", 0.0)
        channel = self.channels["force_balance"]
        if changes != self._payload_changes:
            # A new payload: the reference no longer holds; learn it again from the new mass.
            self._payload_changes = changes
            self._excitation_at_change = excitation_s
            self.road_load = None
            self._loads.clear()
            self._calibration_inputs.clear()
            channel.restart()
        if excitation_s - self._excitation_at_change < FREEZE_EXCITATION_S:
            return
        latest = self._latest
        load = RoadLoad(
            latest["mass_kg"],
            latest["c1_n"],
            latest["c2_n_per_mps"],
            latest["c3_n_per_mps2"],
            latest.get("accelerometer_offset_mps2", 0.0),
        )
        if not self._loads or excitation_s > self._loads[-1][0]:
            self._loads.append((excitation_s, load, self._road_load_sigma()))
        # Older loads than the lagged one are never taken again, held reference or not: dropping them
        # keeps the list (and the checkpoint) to REFERENCE_LAG_S of them through however long an alarm.
        while len(self._loads) > 1 and self._loads[1][0] <= excitation_s - REFERENCE_LAG_S:
            del self._loads[0]
        if self.road_load is None:
            self._take_road_load(*self._loads[-1])
        elif channel.quiet:
            lagged = self._loads[0]
            if self._reference_excitation + REFERENCE_STEP_S <= lagged[0] <= excitation_s - REFERENCE_LAG_S:
                self._take_road_load(*lagged)

    def _road_load_sigma(self) -> np.ndarray:
        """Standard deviations of the estimator's mass (kg) and C1 (N), from its 95 % intervals.

        The mass is the tractive gain k over the k/m that driving identifies, and its interval holds k's
        uncertainty too (all of the installation's, uncalibrated). The residual reads the reported torque
        through the same k (_gain), so k cancels in it: only k/m's share of the mass's spread is kept."""
        widths = [high - low for low, high in (self._ci95.get(n, (0.0, 0.0)) for n in ("mass_kg", "c1_n"))]
        mass_sigma, c1_sigma = np.array(widths) / (2 * 1.96)
        low, high = self._ci95.get("tractive_gain", (1.0, 1.0))
        gain_share = self._latest.get("mass_kg", 0.0) * (high - low) / (2 * 1.96 * self._gain())
        return np.array([math.sqrt(max(mass_sigma**2 - gain_share**2, 0.0)), c1_sigma])

    def _gain(self) -> float:
        """The tractive gain the estimator reads its mass with (1 until it says: uncalibrated)."""
        gain = self._latest.get("tractive_gain", 1.0)
        return gain if math.isfinite(gain) and gain > 0 else 1.0

    def _take_road_load(self, excitation_s: float, load: RoadLoad, sigma: np.ndarray) -> None:
        """Judge by ``load`` from now on, and the calibration's samples by it too: a healthy level
        calibrated under the previous reference would otherwise read as a change of the size of the
        two references' difference."""
        self.road_load = load
        self._reference_excitation = excitation_s
        channel = self.channels["force_balance"]
        channel.parameter_sigma = sigma
        if not channel.calibrating:
            channel.recalibrate([self._force_residual(load, inputs) for inputs in self._calibration_inputs])

    def _judge_pending(self) -> None:
        """Each instant whose grade has been published (the grade may come before or after it)."""
        grades = self._grades
        while self._pending and grades.times and self._pending[0][0] <= grades.times[-1] + 1e-6:
            t, accel, speed = self._pending.popleft()
            grade = grades.mean(t - GRADE_MATCH_S, t + GRADE_MATCH_S)
            self._force_sample(t, accel, speed, math.nan if grade is None else grade)

    def _force_sample(self, t: float, accel: float, speed: float, grade: float) -> None:
        load, reference = self.road_load, self.reference_torque_nm
        if load is None or reference is None or speed < MIN_SPEED_MPS or not math.isfinite(speed):
            return
        if (
            self.state.braking.any_above(t - GUARD_S, t + GUARD_S, 0.5)
            or self.state.shifting.any_above(t - SETTLE_S, t + GUARD_S, 0.5)
            or self.state.unlocked.any_above(t - SETTLE_S, t + GUARD_S, 0.5)
        ):
            return
        pct = self.state.torque_pct.mean(t - 0.05, t + 0.05)
        rpm = self.state.engine_rpm.mean(t - 0.05, t + 0.05)
        if pct is None or rpm is None:
            return
        if pct - self.friction_map.at(rpm) < MIN_NET_TORQUE_PCT:
            return
        offset = self._latest.get("accelerometer_offset_mps2", 0.0)
        pitch = self.state.pitch_deg
        if pitch.values:
            # Once the bus has a slope sensor its grade is used alone (see force_balance.py): a block
            # mixing it with the estimator's would wander by the accelerometer offset's error.
            slope = mean_of(pitch, t - SLOPE_WINDOW_S, t + SLOPE_WINDOW_S, _slope_grade)
            grade = math.nan if slope is None else slope
            offset = 0.0  # the accelerometer's offset is not in it, so none is taken out
        if not (math.isfinite(accel) and math.isfinite(grade)):
            return
        inputs = ForceSample(t, accel, speed, grade, pct, rpm, reference, self.engine_inertia_kgm2, offset)
        channel = self.channels["force_balance"]
        if channel.calibrating:
            self._calibration_inputs.append(inputs)
        channel.add(*self._force_residual(load, inputs))

    def _force_residual(self, load: RoadLoad, s: ForceSample) -> tuple[float, float, float, np.ndarray]:
        """(t, residual, weight, sensitivity) of one force-balance sample under ``load``."""
        config = self.config
        # The true wheel force is k times the one computed from torque (the pipeline's force model).
        efficiency = config.driveline_efficiency * self._gain()
        residual = force_balance_residual(
            load,
            s.accel,
            s.speed,
            s.grade,
            s.torque_pct,
            self.friction_map.at(s.rpm),  # the map as learned so far, also for the calibration's samples
            s.rpm,
            s.reference_nm,
            s.engine_inertia_kgm2,
            efficiency,
            config.wheel_rotating_mass_kg,
            s.accel_offset_mps2,
        )
        sensitivity = force_balance_sensitivity(s.accel, s.speed, s.grade, s.rpm, s.reference_nm, efficiency)
        return s.t, residual, 0.1, sensitivity

    # --- DM1 ----------------------------------------------------------------------------------

    def on_dm1(self, source: int, timestamp: float, data: bytes) -> None:
        """A DM1 payload (single frame or reassembled BAM) from ``source``."""
        self.newest_frame_time = max(self.newest_frame_time, timestamp)
        for change in self.dtcs.on_dm1(source, timestamp, data):
            dtc = change.dtc
            self._emit(
                dtc.name,
                1.0 if change.active else 0.0,
                timestamp,
                {
                    "source": dtc.source,
                    "spn": dtc.spn,
                    "fmi": dtc.fmi,
                    "occurrence": dtc.occurrence,
                    "since_s": dtc.since_s,
                },
            )
        for lamp, lit in self.dtcs.lit().items():
            if self._lamps.get(lamp, False) != lit:
                self._lamps[lamp] = lit
                self._emit(f"lamp/{lamp}", 1.0 if lit else 0.0, timestamp, {})

    # --- learned state, for checkpoints --------------------------------------------------------

    def learned(self) -> HealthLearned:
        """A copy of what the monitor has learned (see learned.py), safe to keep while it runs on."""
        return HealthLearned(
            self.reference_torque_nm,
            self.engine_inertia_kgm2,
            copy.deepcopy(self.friction_map),
            copy.deepcopy(self.fuel_map),
            copy.deepcopy(self.oil_law),
            ForceBalanceReference(
                self.road_load,
                tuple(self._loads),
                tuple(self._calibration_inputs),
                self._reference_excitation,
                self._payload_changes,
                self._excitation_at_change,
            ),
            {name: channel.learned() for name, channel in self.channels.items()},
        )

    def resume(self, learned: HealthLearned) -> None:
        """Carry on from ``learned``: every channel judges from its first block again."""
        self.resume_engine_constants(learned.reference_torque_nm, learned.engine_inertia_kgm2)
        self.friction_map = copy.deepcopy(learned.friction_map)
        self.fuel_map = copy.deepcopy(learned.fuel_map)
        self.oil_law = copy.deepcopy(learned.oil_law)
        reference = learned.force_balance
        self.road_load = reference.road_load
        self._loads = list(reference.lagged)
        self._calibration_inputs = list(reference.calibration_inputs)
        self._reference_excitation = reference.reference_excitation_s
        self._payload_changes = reference.payload_changes
        self._excitation_at_change = reference.excitation_at_change_s
        for name, channel in self.channels.items():
            channel.resume(learned.channels[name])

    def describe(self) -> str:
        parts = []
        for name, channel in self.channels.items():
            if channel.mean is None:
                parts.append(f"{name} learning")
            else:
                state = "ALARM" if channel.alarm else "ok"
                parts.append(f"{name} {state} ({channel.raised} raised, {channel.blocks} blocks)")
        dtcs = ", ".join(
            f"SPN {d.spn} FMI {d.fmi} x{d.occurrence} from {d.source:#04x}" for d in self.dtcs.active.values()
        )
        counts = dict(self.dtcs.counters)
        return (
            "health: " + "; ".join(parts) + f"\nactive DTCs: {dtcs or 'none'} "
            f"(DM1 {counts.get('dm1', 0)}, malformed {counts.get('dm1_malformed', 0)})"
        )


# The signals the monitor reads, from the vehicle state or as its handlers' samples: what it asks the
# state to hold (merged with the other parts', so the decoder unpacks each group once).
WANTED_GROUPS: dict[str, tuple[str, ...]] = {
    "EEC1": ("ActualEnginePctTorque", "ActualEnginePctTorqueFrac", "EngineSpeed"),
    "EEC2": ("AccelPedalPosition1",),
    "EEC3": ("NominalFrictionPctTorque",),
    "EC1": ("EngineReferenceTorque", "EngineMomentOfInertia"),
    "ETC1": ("TransShiftInProcess", "TorqueConverterLockupEngaged"),
    "EBC1": ("BrakePedalPosition", "EBSBrakeSwitch"),
    "CCVS1": ("BrakeSwitch", "WheelBasedVehicleSpeed"),
    "LFE1": ("EngineFuelRate",),
    "ET1": ("EngineCoolantTemperature", "EngineOilTemperature1"),
    "EFL_P1": ("EngineOilPressure1",),
    "SSI": ("PitchAngle", "PitchAngleFigureOfMerit"),
}
_HANDLERS: dict[str, Callable[[HealthMonitor, float, dict[str, float | None]], None]] = {
    "EEC1": HealthMonitor._on_eec1,
    "EEC2": HealthMonitor._on_idle_input,
    "EEC3": HealthMonitor._on_eec3,
    "EBC1": HealthMonitor._on_idle_input,
    "CCVS1": HealthMonitor._on_idle_input,
    "LFE1": HealthMonitor._on_lfe1,
    "ET1": HealthMonitor._on_et1,
    "EFL_P1": HealthMonitor._on_eflp1,
}


def merge_wanted(*mappings: dict[str, tuple[str, ...]]) -> dict[str, tuple[str, ...]]:
    """The union of several consumers' wanted groups and signals."""
    merged: dict[str, tuple[str, ...]] = {}
    for mapping in mappings:
        for group, signals in mapping.items():
            merged[group] = tuple(dict.fromkeys(merged.get(group, ()) + tuple(signals)))
    return merged
