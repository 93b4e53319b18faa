"""The learned vehicle as the advisors use it: road load from the pipeline's estimates, the gears
seen on the bus, the engine's published full-load curve and the learned fuel map.

Everything here answers one question, "what fuel rate would it take to push force F at speed v, in
gear g", so that any two ways of driving the same road can be compared.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fume_agent.economy.fuel_map import FuelMapState, fuel_map_init, fuel_map_rate, fuel_map_seen
from fume_agent.estimators.road_load import RoadLoad

RPM_PER_RADPS = 30.0 / math.pi
MIN_GEAR_SAMPLES = 10  # locked-in-gear samples before a gear's ratio counts as known
RPM_MARGIN_IDLE = 150.0  # a gear that would run the engine this close to idle lugs it
RPM_MARGIN_HIGH_IDLE = 300.0  # ...or this close to the governor, which would take the power away
WOT_SHARE = 0.9  # a gear that needs more than this share of full-load torque has no reserve


@dataclass
class GearRatios:
    """Engine speed per road speed (rpm per m/s) of each gear, learned while locked in it."""

    _sums: dict[int, list[float]] = field(default_factory=dict)

    def add(self, gear: int, rpm: float, speed_mps: float) -> None:
        if gear < 1 or speed_mps < 3.0 or rpm <= 0:
            return
        total = self._sums.setdefault(gear, [0.0, 0.0])
        total[0] += rpm / speed_mps
        total[1] += 1.0

    @property
    def ratios(self) -> dict[int, float]:
        return {g: s / n for g, (s, n) in sorted(self._sums.items()) if n >= MIN_GEAR_SAMPLES}


@dataclass
class EngineLimits:
    """The engine's full-load curve as EC1 publishes it: (rpm, net torque N·m) points, and high idle."""

    points: tuple[tuple[float, float], ...] = ()
    high_idle_rpm: float = math.inf

    @property
    def idle_rpm(self) -> float:
        return self.points[0][0] if self.points else 0.0

    def full_load_nm(self, rpm: float) -> float:
        if not self.points:
            return math.inf
        xs, ys = zip(*self.points, strict=True)
        return float(np.interp(rpm, xs, ys))

    def allows(self, rpm: float, torque_nm: float) -> bool:
        return (
            self.idle_rpm + RPM_MARGIN_IDLE <= rpm <= self.high_idle_rpm - RPM_MARGIN_HIGH_IDLE
            and torque_nm <= WOT_SHARE * self.full_load_nm(rpm)
        )


@dataclass(frozen=True)
class OperatingPoint:
    gear: int
    rpm: float
    torque_nm: float
    fuel_lph: float
    seen: bool  # whether the fuel map has data around this point


@dataclass
class VehicleModel:
    driveline_efficiency: float
    road: RoadLoad | None = None
    gears: GearRatios = field(default_factory=GearRatios)
    engine: EngineLimits = field(default_factory=EngineLimits)
    fuel_map: FuelMapState = field(default_factory=lambda: fuel_map_init(1000.0))

    @property
    def ready(self) -> bool:
        return self.road is not None and bool(self.gears.ratios) and bool(self.engine.points)

    def point(self, gear: int, speed_mps: float, force_n: float) -> OperatingPoint | None:
        """Where the engine would run, and its fuel rate, pushing `force_n` at `speed_mps` in `gear`;
        None when the gear's ratio is unknown or the engine could not do it there. On overrun (force
        not positive) the injectors are off."""
        ratio = self.gears.ratios.get(gear)
        if ratio is None:
            return None
        rpm = ratio * speed_mps
        if force_n <= 0:
            return OperatingPoint(gear, rpm, 0.0, 0.0, True)
        torque = force_n * speed_mps / self.driveline_efficiency / (rpm / RPM_PER_RADPS)
        if not self.engine.allows(rpm, torque):
            return None
        fuel = float(fuel_map_rate(self.fuel_map, rpm, torque))
        return OperatingPoint(gear, rpm, torque, fuel, bool(fuel_map_seen(self.fuel_map, rpm, torque)))

    def best_point(self, speed_mps: float, force_n: float, seen_only: bool = True) -> OperatingPoint | None:
        """The gear with the lowest fuel rate for this force and speed."""
        points = [self.point(g, speed_mps, force_n) for g in self.gears.ratios]
        usable = [p for p in points if p is not None and (p.seen or not seen_only)]
        return min(usable, key=lambda p: p.fuel_lph, default=None)

    def fuel_per_km(self, speed_mps: float, grade: float = 0.0) -> float:
        """Litres per km holding `speed_mps` on `grade` in the best gear; NaN if no gear can."""
        if self.road is None or speed_mps <= 0:
            return math.nan
        best = self.best_point(speed_mps, self.road.force(speed_mps, grade), seen_only=False)
        return math.nan if best is None else best.fuel_lph / (3.6 * speed_mps)
