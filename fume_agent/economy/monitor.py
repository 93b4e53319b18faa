"""The economy monitor: decoded groups and the pipeline's estimates in, advice and a trip summary out.

Groups build one-second ticks of the drive (mean speed from CCVS1, fuel rate from LFE1, engine speed
and net torque from EEC1, EEC3 and EC1, gear from ETC2, lock-up and shifts from ETC1, brakes from EBC1
and CCVS1) and each LFE1 sample teaches the fuel map. The pipeline's mass, C1, C2, C3 and grade give
the road load. Each tick runs every advisor and adds to the trip's three totals: the fuel measured,
the fuel the learned model puts on the same operating points, and the model's best for the same
route: each second's distance driven at the advised cruise speed where the driver was above it, in
the best known gear, with the same accelerations and decelerations (fuel cut where the wheels need no
force), and idling only up to the allowance at each stop.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fume_agent.decoder import Decoded
from fume_agent.economy.advisors import (
    IDLE_ALLOWANCE_S,
    STANDSTILL_MPS,
    Advice,
    CruiseSpeedAdvisor,
    GearAdvisor,
    HarshAccelerationAdvisor,
    HarshBrakingAdvisor,
    IdleAdvisor,
    Tick,
)
from fume_agent.economy.fuel_map import fuel_map_init, fuel_map_rate, fuel_map_update
from fume_agent.economy.model import EngineLimits, RoadLoad, VehicleModel
from fume_agent.shared_types import Estimate
from fume_agent.vehicle_state import VehicleState

TICK_S = 1.0
ROAD_LOAD_ESTIMATES = ("mass_kg", "c1_n", "c2_n_per_mps", "c3_n_per_mps2")

# The signals the monitor reads, from the vehicle state or as samples of the groups it is told of:
# what it asks the state to hold (the agent merges them with the other parts').
WANTED_GROUPS: dict[str, tuple[str, ...]] = {
    "EEC1": ("ActualEnginePctTorque", "ActualEnginePctTorqueFrac", "EngineSpeed"),
    "EEC3": ("NominalFrictionPctTorque",),
    "EC1": (
        "EngineReferenceTorque",
        "EngineSpeedAtIdlePoint1",
        "EnginePctTorqueAtIdlePoint1",
        *(f"EngineSpeedAtPoint{k}" for k in range(2, 6)),
        *(f"EnginePctTorqueAtPoint{k}" for k in range(2, 6)),
        "EngineSpeedAtHighIdlePoint6",
    ),
    "ETC1": ("TransShiftInProcess", "TorqueConverterLockupEngaged"),
    "ETC2": ("TransCurrentGear",),
    "EBC1": ("EBSBrakeSwitch",),
    "CCVS1": ("BrakeSwitch", "WheelBasedVehicleSpeed"),
    "LFE1": ("EngineFuelRate",),
}


@dataclass
class TripSummary:
    distance_km: float
    duration_s: float
    fuel_l: float  # measured (LFE1 integrated)
    modelled_l: float  # the learned map on the operating points driven
    best_l: float  # the model's best for the same route
    savings_l: dict[str, float]  # by advisor

    def per_100km(self, litres: float) -> float:
        return 100.0 * litres / self.distance_km if self.distance_km > 0 else math.nan

    @property
    def potential_pct(self) -> float:
        """How much less the model's best uses than the model on the drive as driven."""
        return 100.0 * (1.0 - self.best_l / self.modelled_l) if self.modelled_l > 0 else math.nan

    def describe(self) -> str:
        by_advisor = ", ".join(f"{kind} {litres:.2f} L" for kind, litres in self.savings_l.items())
        return (
            f"trip {self.distance_km:.2f} km in {self.duration_s:.0f} s: fuel {self.fuel_l:.2f} L, "
            f"{self.per_100km(self.fuel_l):.1f} L/100 km measured "
            f"({self.per_100km(self.modelled_l):.1f} modelled); the model's best for the route "
            f"{self.per_100km(self.best_l):.1f} L/100 km ({self.potential_pct:.1f} % less); "
            f"advisors' estimated savings: {by_advisor}"
        )


class EconomyMonitor:
    def __init__(
        self,
        driveline_efficiency: float,
        publish: Callable[[Advice], None],
        vehicle_state: VehicleState | None = None,
    ) -> None:
        """It reads ``vehicle_state`` (None: its own, fed by on_group: the monitor run alone)."""
        self.publish = publish
        self._feeds_state = vehicle_state is None
        self.state = VehicleState(WANTED_GROUPS) if vehicle_state is None else vehicle_state
        self.model = VehicleModel(driveline_efficiency)
        self.advisors = {
            "cruise_speed": CruiseSpeedAdvisor(),
            "gear": GearAdvisor(),
            "idle": IdleAdvisor(),
            "harsh_acceleration": HarshAccelerationAdvisor(),
            "harsh_braking": HarshBrakingAdvisor(),
        }
        self._estimates: dict[str, float] = {}
        self._map_reference_nm: float | None = None  # the reference torque the fuel map is made for
        # The second being gathered, and the last closed one's mean speed.
        self._window_start: float | None = None
        self._speeds: list[float] = []
        self._fuel: list[float] = []
        self._engine: list[tuple[float, float]] = []
        self._window_braking = False
        self._window_unlocked = False
        self._previous_speed: float | None = None
        self._map_batch: list[tuple[float, float, float]] = []
        self._last_fuel_lph = math.nan
        self._stop_s = 0.0
        self.ticks = 0
        self.distance_m = 0.0
        self.fuel_l = 0.0
        self.modelled_l = 0.0
        self.best_l = 0.0
        self.first_t: float | None = None
        self.last_t = 0.0

    # --- input --------------------------------------------------------------------------------

    def on_estimate(self, estimate: Estimate) -> None:
        if estimate.name in (*ROAD_LOAD_ESTIMATES, "grade") and math.isfinite(estimate.value):
            self._estimates[estimate.name] = estimate.value
            if all(name in self._estimates for name in ROAD_LOAD_ESTIMATES):
                self.model.road = RoadLoad(*(self._estimates[name] for name in ROAD_LOAD_ESTIMATES))

    def on_group(self, group: Decoded) -> None:
        """The event of a group: the samples it brings, read with the state's latest values."""
        if self._feeds_state:
            self.state.feed(group)
        v, t = group.values, group.timestamp
        name = group.name
        if name == "EEC1":
            if self._window_start is not None:
                self._engine.append((self._rpm(), self._net_torque()))
        elif name == "EC1":
            self._on_ec1(v)
        elif name == "ETC1":
            self._window_unlocked |= self._shifting() or not self._locked()
        elif name == "EBC1":
            self._window_braking |= self._braking()
        elif name == "LFE1" and v["EngineFuelRate"] is not None:
            self._on_fuel(v["EngineFuelRate"])
        elif name == "CCVS1":
            self._window_braking |= bool(v["BrakeSwitch"])
            if v["WheelBasedVehicleSpeed"] is not None:
                self._on_speed(t, v["WheelBasedVehicleSpeed"] / 3.6)

    # --- the vehicle state's latest values ------------------------------------------------------

    def _rpm(self) -> float:
        rpm = self.state.engine_speed_rpm
        return math.nan if rpm is None else rpm

    def _shifting(self) -> bool:
        return (self.state.value("ETC1", "TransShiftInProcess") or 0) > 0

    def _locked(self) -> bool:
        return (self.state.value("ETC1", "TorqueConverterLockupEngaged") or 0) > 0

    def _braking(self) -> bool:
        return (self.state.value("EBC1", "EBSBrakeSwitch") or 0) > 0

    def _gear(self) -> int:
        gear = self.state.current_gear
        return 0 if gear is None else int(gear)

    def _net_torque(self) -> float:
        state = self.state
        reference, pct = state.reference_torque_nm, state.engine_torque_pct
        if reference is None or pct is None:
            return math.nan
        return (pct - (state.friction_torque_pct or 0.0)) / 100.0 * reference

    def _on_ec1(self, v: dict[str, float | None]) -> None:
        reference = v["EngineReferenceTorque"]
        if not reference:
            return
        if self._map_reference_nm != reference:
            self._map_reference_nm = reference
            self.model.fuel_map = fuel_map_init(reference)
        speeds = [v["EngineSpeedAtIdlePoint1"], *(v[f"EngineSpeedAtPoint{k}"] for k in range(2, 6))]
        torques = [v["EnginePctTorqueAtIdlePoint1"], *(v[f"EnginePctTorqueAtPoint{k}"] for k in range(2, 6))]
        points = tuple(
            (rpm, pct / 100.0 * reference)
            for rpm, pct in zip(speeds, torques, strict=True)
            if rpm is not None and pct is not None
        )
        if points:
            high_idle = v["EngineSpeedAtHighIdlePoint6"]
            self.model.engine = EngineLimits(points, math.inf if high_idle is None else high_idle)

    def _on_fuel(self, fuel_lph: float) -> None:
        self._last_fuel_lph = fuel_lph
        if self._window_start is not None:
            self._fuel.append(fuel_lph)
        # EEC1 comes five times as often as LFE1: its latest values are at most one period old.
        torque, rpm = self._net_torque(), self._rpm()
        if math.isfinite(rpm) and math.isfinite(torque) and not self._shifting():
            self._map_batch.append((rpm, torque, fuel_lph))

    def _on_speed(self, t: float, speed: float) -> None:
        if self._window_start is None:
            self._window_start = t
            self.first_t = t
        elif t >= self._window_start + TICK_S - 1e-6:
            self._close_tick(self._window_start + TICK_S)
            # A gap in the speed skips whole seconds, so ticks stay on the first sample's grid.
            self._window_start += TICK_S * max(1, math.floor((t - self._window_start) / TICK_S + 1e-6))
        self._speeds.append(speed)
        self.last_t = t

    # --- processing ---------------------------------------------------------------------------

    def _close_tick(self, t: float) -> None:
        if self._map_batch:
            rpm, torque, fuel = (np.array(column) for column in zip(*self._map_batch, strict=True))
            self.model.fuel_map = fuel_map_update(self.model.fuel_map, rpm, torque, fuel)
            self._map_batch.clear()
        if not self._speeds:
            return
        speed = float(np.mean(self._speeds))
        accel = 0.0 if self._previous_speed is None else (speed - self._previous_speed) / TICK_S
        self._previous_speed = speed
        engine = np.array(self._engine) if self._engine else np.array([[self._rpm(), self._net_torque()]])
        fuel = float(np.mean(self._fuel)) if self._fuel else self._last_fuel_lph
        locked = not self._window_unlocked and self._locked()
        tick = Tick(
            t,
            speed,
            accel,
            self._estimates.get("grade", 0.0),
            float(np.mean(engine[:, 0])),
            float(np.mean(engine[:, 1])),
            fuel if math.isfinite(fuel) else 0.0,
            self._gear(),
            locked,
            self._window_braking or self._braking(),
        )
        self._speeds.clear()
        self._fuel.clear()
        self._engine.clear()
        self._window_braking = False
        self._window_unlocked = False
        if locked:
            self.model.gears.add(tick.gear, tick.rpm, tick.speed_mps)
        self.ticks += 1
        for advisor in self.advisors.values():
            for advice in advisor.update(tick, self.model):
                self.publish(advice)
        self._add_to_trip(tick)

    def _add_to_trip(self, tick: Tick) -> None:
        self.distance_m += tick.speed_mps * TICK_S
        self.fuel_l += tick.fuel_lph * TICK_S / 3600.0
        if tick.speed_mps < STANDSTILL_MPS:
            self._stop_s += TICK_S
            self.modelled_l += tick.fuel_lph * TICK_S / 3600.0
            if self._stop_s <= IDLE_ALLOWANCE_S:
                self.best_l += tick.fuel_lph * TICK_S / 3600.0
            return
        self._stop_s = 0.0
        if math.isfinite(tick.torque_nm) and tick.torque_nm > 0:
            modelled = float(fuel_map_rate(self.model.fuel_map, tick.rpm, tick.torque_nm))
        else:
            modelled = 0.0
        self.modelled_l += modelled * TICK_S / 3600.0
        best = self._best_fuel_l(tick)
        self.best_l += modelled * TICK_S / 3600.0 if best is None else best

    def _best_fuel_l(self, tick: Tick) -> float | None:
        """The model's best fuel for this second's distance, or None where the model cannot say."""
        road = self.model.road
        if road is None or not self.model.ready:
            return None
        cruise = self.advisors["cruise_speed"]
        assert isinstance(cruise, CruiseSpeedAdvisor)
        speed = tick.speed_mps
        if cruise.recommended_mps is not None:
            speed = min(speed, cruise.recommended_mps)
        point = self.model.best_point(speed, road.force(speed, tick.grade, tick.accel_mps2), seen_only=False)
        if point is None:
            return None
        return point.fuel_lph * (tick.speed_mps * TICK_S / speed) / 3600.0

    def finish(self) -> TripSummary:
        return TripSummary(
            distance_km=self.distance_m / 1000.0,
            duration_s=self.ticks * TICK_S,
            fuel_l=self.fuel_l,
            modelled_l=self.modelled_l,
            best_l=self.best_l,
            savings_l={kind: advisor.trip_saving_l for kind, advisor in self.advisors.items()},
        )
