"""The advisors: each an explicit rule over one-second ticks of the drive, with its estimated saving.

- cruise_speed: at a steady cruise, the speed within CRUISE_TOLERANCE_MPS below the reference cruise
  that needs the least fuel per km (road load × learned fuel map, best gear), if it saves at least
  CRUISE_MIN_SAVING. Saving: the difference in fuel per km between the two speeds (L/100 km, %), and
  in L/h at the current speed.
- gear: driving steadily in a gear whose fuel rate, for the same force at the same speed, exceeds
  the best known gear's by GEAR_MIN_SAVING. Saving: the fuel-rate difference, L/h and %.
- idle: a stop with the engine running longer than IDLE_ALLOWANCE_S. Saving: idle fuel rate (learned
  from the stops) × the time beyond the allowance; L/h is the idle rate itself.
- harsh_acceleration: an acceleration above HARSH_ACCEL_MPS2. Saving: the fuel it used less the
  wheel work it did at the map's best specific consumption (what a gentle, early-upshifting
  acceleration approaches), L and %.
- harsh_braking: a braking above HARSH_BRAKE_MPS2. Saving (an upper bound): the energy the brakes
  took (the deceleration the road load, the slope and the engine's drag did not give) as the fuel it
  took to put it into the truck at the best specific consumption, L.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from fume_agent.economy.fuel_map import fuel_map_rate, fuel_map_seen, specific_consumption
from fume_agent.economy.model import VehicleModel

CRUISE_MIN_SPEED_MPS = 50 / 3.6
CRUISE_WINDOW_S = 20  # ticks of steady speed that make a cruise
CRUISE_SPREAD_MPS = 4 / 3.6  # speed range inside the window
CRUISE_TOLERANCE_MPS = 10 / 3.6  # how far below the driver's cruise the advice may go
CRUISE_STEP_MPS = 0.5 / 3.6
CRUISE_MIN_SAVING = 0.02
CRUISE_FOLLOWING_MPS = 1.5 / 3.6  # a cruise this close to the advice is the driver following it
ADVICE_REPEAT_S = 10.0  # standing advice is repeated, so that a listener that joins late hears it

GEAR_STEADY_S = 5
GEAR_MIN_SAVING = 0.05
GEAR_REPEAT_S = 30.0
STEADY_ACCEL_MPS2 = 0.3

IDLE_ALLOWANCE_S = 60.0
STANDSTILL_MPS = 0.3

HARSH_ACCEL_MPS2 = 0.7
GENTLE_ACCEL_MPS2 = 0.5  # what the advice asks for instead
ACCEL_END_MPS2 = 0.3
HARSH_BRAKE_MPS2 = 1.2


class Tick(NamedTuple):
    """One second of the drive, as the bus saw it (speed, fuel, engine) and the pipeline estimated it
    (grade)."""

    t: float
    speed_mps: float  # mean over the second
    accel_mps2: float  # change of the mean speed from the previous second
    grade: float
    rpm: float
    torque_nm: float  # net brake torque
    fuel_lph: float
    gear: int
    locked: bool  # torque converter locked and no shift in progress
    braking: bool


@dataclass(frozen=True)
class Advice:
    kind: str
    t: float
    message: str
    saving_pct: float
    saving_lph: float = math.nan
    saving_l_per_100km: float = math.nan
    saving_l: float = math.nan  # for one episode (an idle stop, an acceleration, a braking)
    action: dict[str, float] = field(default_factory=dict)  # what a driver model can act on

    def fields(self) -> dict[str, Any]:
        """The sample's extra fields on the advice stream (NaN savings left out)."""
        body: dict[str, Any] = {"message": self.message}
        for key in ("saving_lph", "saving_l_per_100km", "saving_l"):
            value = getattr(self, key)
            if math.isfinite(value):
                body[key] = round(value, 4)
        body.update(self.action)
        return body


def best_specific_consumption(model: VehicleModel) -> float:
    """The lowest L/kWh where the map has data (the engine's sweet spot as learned), NaN before."""
    rpm, pct = np.meshgrid(np.arange(600.0, 3000.0, 50.0), np.arange(10.0, 100.0, 5.0))
    torque = pct / 100.0 * model.fuel_map.reference_torque_nm
    seen = fuel_map_seen(model.fuel_map, rpm, torque)
    sfc = np.where(seen, specific_consumption(model.fuel_map, rpm, torque), np.nan)
    return float(np.nanmin(sfc)) if np.isfinite(sfc).any() else math.nan


@dataclass
class CruiseSpeedAdvisor:
    tolerance_mps: float = CRUISE_TOLERANCE_MPS
    recent: list[float] = field(default_factory=list)
    reference_mps: float | None = None  # the driver's own cruise, before any advice
    recommended_mps: float | None = None  # the advice standing now
    advised_mps: float | None = None  # the last advice given, standing or not
    saving_per_km_l: float = 0.0
    last_sent: float = -math.inf
    trip_saving_l: float = 0.0
    # (when, reference, best speed, L/km at the reference, L/km saved at the best speed)
    _evaluated: tuple[float, float, float, float, float] = (-math.inf, math.nan, math.nan, math.nan, math.nan)

    def _evaluate(self, reference: float, model: VehicleModel) -> tuple[float, float, float]:
        """The speed in the band below `reference` with the least fuel per km on the flat, the fuel
        per km at the reference, and how much less the best speed needs."""
        now = model.fuel_per_km(reference)
        # On a fixed grid, so that the advice does not wander with every estimate of the reference.
        lowest = math.ceil((reference - self.tolerance_mps) / CRUISE_STEP_MPS) * CRUISE_STEP_MPS
        speeds = np.arange(lowest, reference + 1e-9, CRUISE_STEP_MPS)
        speeds = speeds[speeds >= CRUISE_MIN_SPEED_MPS]
        costs = np.array([model.fuel_per_km(float(v)) for v in speeds])
        if not math.isfinite(now) or not np.isfinite(costs).any():
            return math.nan, now, math.nan
        best = int(np.nanargmin(costs))
        return float(speeds[best]), now, now - float(costs[best])

    def update(self, tick: Tick, model: VehicleModel) -> list[Advice]:
        self.recent.append(tick.speed_mps)
        del self.recent[:-CRUISE_WINDOW_S]
        cruising = (
            len(self.recent) == CRUISE_WINDOW_S
            and min(self.recent) >= CRUISE_MIN_SPEED_MPS
            and max(self.recent) - min(self.recent) <= CRUISE_SPREAD_MPS
            and not tick.braking
        )
        if not cruising or not model.ready:
            return []
        cruise = float(np.mean(self.recent))
        # A cruise between the advised speed and the reference is the driver following the advice
        # (or part of it): the reference stays, or the advice would ratchet down with every step.
        # Faster than the advice, or slower than any advice would go, is the driver's own new cruise.
        reference = self.reference_mps
        advised = self.advised_mps
        if (
            reference is None
            or advised is None
            or not reference - self.tolerance_mps - CRUISE_FOLLOWING_MPS
            <= cruise
            <= advised + CRUISE_FOLLOWING_MPS
        ):
            reference = self.reference_mps = cruise
        # The curve changes only as slowly as the map and road load learn: re-evaluated when the
        # reference moves or the advice is due again.
        stale = tick.t - self._evaluated[0] >= ADVICE_REPEAT_S or abs(reference - self._evaluated[1]) > 0.5
        if stale:
            self._evaluated = (tick.t, reference, *self._evaluate(reference, model))
        target, now, saving = self._evaluated[2:]
        # Half the threshold keeps advice already given, so that it does not flicker at the margin.
        threshold = CRUISE_MIN_SAVING * (0.5 if self.recommended_mps is not None else 1.0)
        # A modelled consumption of nothing (downhill, overrun) leaves nothing to save.
        if not (math.isfinite(saving) and now > 0) or saving < threshold * now:
            self.recommended_mps = None
            return []
        # The driver is above the advice: this second's distance could have been driven for less.
        if tick.speed_mps > target + CRUISE_FOLLOWING_MPS:
            self.trip_saving_l += saving * tick.speed_mps / 1000.0
        changed = self.recommended_mps is None or abs(self.recommended_mps - target) > 1 / 3.6
        self.recommended_mps = self.advised_mps = target
        self.saving_per_km_l = saving
        if not changed and tick.t - self.last_sent < ADVICE_REPEAT_S:
            return []
        self.last_sent = tick.t
        return [
            Advice(
                "cruise_speed",
                tick.t,
                f"cruise at {3.6 * target:.0f} km/h instead of {3.6 * reference:.0f} km/h: "
                f"saves {100 * saving:.1f} L/100 km ({100 * saving / now:.1f} %)",
                saving_pct=100 * saving / now,
                saving_lph=saving * 3.6 * reference,
                saving_l_per_100km=100 * saving,
                action={"speed_mps": round(target, 3)},
            )
        ]


@dataclass
class GearAdvisor:
    steady: int = 0
    last_sent: float = -math.inf
    trip_saving_l: float = 0.0

    def update(self, tick: Tick, model: VehicleModel) -> list[Advice]:
        steady = tick.locked and tick.speed_mps > 5.0 and abs(tick.accel_mps2) < STEADY_ACCEL_MPS2
        self.steady = self.steady + 1 if steady else 0
        if self.steady < GEAR_STEADY_S or model.road is None or tick.torque_nm <= 0:
            return []
        force = tick.torque_nm * (tick.rpm / tick.speed_mps) * (math.pi / 30.0) * model.driveline_efficiency
        # The map at the operating point as driven, whether or not the gear is one the model would pick.
        current = float(fuel_map_rate(model.fuel_map, tick.rpm, tick.torque_nm))
        best = model.best_point(tick.speed_mps, force)
        if best is None or best.gear == tick.gear:
            return []
        saving = current - best.fuel_lph
        if current <= 0 or saving < GEAR_MIN_SAVING * current:
            return []
        self.trip_saving_l += saving / 3600.0
        if tick.t - self.last_sent < GEAR_REPEAT_S:
            return []
        self.last_sent = tick.t
        direction = "up" if best.gear > tick.gear else "down"
        return [
            Advice(
                "gear",
                tick.t,
                f"shift {direction} to gear {best.gear} ({best.rpm:.0f} rpm instead of {tick.rpm:.0f}): "
                f"saves {saving:.1f} L/h ({100 * saving / current:.0f} %)",
                saving_pct=100 * saving / current,
                saving_lph=saving,
                saving_l_per_100km=100 * saving / (3.6 * tick.speed_mps),
                action={"gear": float(best.gear)},
            )
        ]


@dataclass
class IdleAdvisor:
    idle_since: float | None = None
    idle_fuel: list[float] = field(default_factory=list)  # fuel rates seen while stopped
    advised: bool = False
    trip_saving_l: float = 0.0

    @property
    def idle_lph(self) -> float:
        return float(np.median(self.idle_fuel)) if self.idle_fuel else math.nan

    def update(self, tick: Tick, model: VehicleModel) -> list[Advice]:
        if tick.speed_mps >= STANDSTILL_MPS or tick.rpm <= 0:
            self.idle_since, self.advised = None, False
            return []
        if self.idle_since is None:
            self.idle_since = tick.t
        self.idle_fuel.append(tick.fuel_lph)
        del self.idle_fuel[:-600]
        idle = tick.t - self.idle_since
        if idle > IDLE_ALLOWANCE_S:
            self.trip_saving_l += self.idle_lph / 3600.0
        if idle < IDLE_ALLOWANCE_S or self.advised:
            return []
        self.advised = True
        rate = self.idle_lph
        return [
            Advice(
                "idle",
                tick.t,
                f"engine idling {idle:.0f} s at {rate:.1f} L/h: shut it down at stops longer than "
                f"{IDLE_ALLOWANCE_S:.0f} s, saves {rate:.1f} L/h",
                saving_pct=100.0,
                saving_lph=rate,
                action={"shutdown_after_s": IDLE_ALLOWANCE_S},
            )
        ]


@dataclass
class HarshAccelerationAdvisor:
    active: bool = False
    fuel_l: float = 0.0
    work_kwh: float = 0.0
    peak_mps2: float = 0.0
    trip_saving_l: float = 0.0

    def update(self, tick: Tick, model: VehicleModel) -> list[Advice]:
        if tick.accel_mps2 > HARSH_ACCEL_MPS2 and model.road is not None:
            self.active = True
        if not self.active:
            return []
        if tick.accel_mps2 >= ACCEL_END_MPS2 and model.road is not None:
            force = model.road.force(tick.speed_mps, tick.grade, tick.accel_mps2)
            self.work_kwh += max(force, 0.0) * tick.speed_mps / model.driveline_efficiency / 3.6e6
            self.fuel_l += tick.fuel_lph / 3600.0
            self.peak_mps2 = max(self.peak_mps2, tick.accel_mps2)
            return []
        fuel, work, peak = self.fuel_l, self.work_kwh, self.peak_mps2
        self.active, self.fuel_l, self.work_kwh, self.peak_mps2 = False, 0.0, 0.0, 0.0
        sfc = best_specific_consumption(model)
        if not math.isfinite(sfc) or fuel <= 0:
            return []
        saving = max(fuel - work * sfc, 0.0)
        self.trip_saving_l += saving
        return [
            Advice(
                "harsh_acceleration",
                tick.t,
                f"accelerated at up to {peak:.1f} m/s²: at most {GENTLE_ACCEL_MPS2} m/s² with early upshifts "
                f"would have saved up to {saving:.2f} L of {fuel:.2f} L",
                saving_pct=100 * saving / fuel,
                saving_l=saving,
                action={"max_accel_mps2": GENTLE_ACCEL_MPS2},
            )
        ]


@dataclass
class HarshBrakingAdvisor:
    active: bool = False
    energy_kwh: float = 0.0
    peak_mps2: float = 0.0
    trip_saving_l: float = 0.0

    def update(self, tick: Tick, model: VehicleModel) -> list[Advice]:
        if tick.braking and model.road is not None:
            # Whatever decelerates the truck beyond road load and slope (engine drag is small) is brakes.
            brake_force = -model.road.force(tick.speed_mps, tick.grade, tick.accel_mps2)
            self.energy_kwh += max(brake_force, 0.0) * tick.speed_mps / 3.6e6
            self.peak_mps2 = max(self.peak_mps2, -tick.accel_mps2)
            self.active = True
            return []
        if not self.active:
            return []
        energy, peak = self.energy_kwh, self.peak_mps2
        self.active, self.energy_kwh, self.peak_mps2 = False, 0.0, 0.0
        sfc = best_specific_consumption(model)
        if peak < HARSH_BRAKE_MPS2 or not math.isfinite(sfc):
            return []
        saving = energy / model.driveline_efficiency * sfc
        self.trip_saving_l += saving
        return [
            Advice(
                "harsh_braking",
                tick.t,
                f"braked at up to {peak:.1f} m/s², {energy * 3600:.0f} kJ into the brakes: lifting off "
                f"earlier and coasting saves up to {saving:.2f} L",
                saving_pct=math.nan,
                saving_l=saving,
                action={"anticipate": 1.0},
            )
        ]
