"""The fuel-map learner and the advisors, on synthetic data with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fume_agent.economy.advisors import (
    CRUISE_TOLERANCE_MPS,
    IDLE_ALLOWANCE_S,
    CruiseSpeedAdvisor,
    GearAdvisor,
    HarshAccelerationAdvisor,
    HarshBrakingAdvisor,
    IdleAdvisor,
    Tick,
)
from fume_agent.economy.fuel_map import (
    fuel_map_init,
    fuel_map_rate,
    fuel_map_seen,
    fuel_map_update,
    specific_consumption,
)
from fume_agent.economy.model import EngineLimits, RoadLoad, VehicleModel

REFERENCE_NM = 1100.0
ETA = 0.9


def true_fuel_lph(rpm: np.ndarray, torque: np.ndarray) -> np.ndarray:
    """A diesel-like map: friction/idle fuel rising with speed, 0.24 L/kWh at 1400 rpm, worse away."""
    power_kw = torque * rpm * math.pi / 30 / 1000
    sfc = 0.24 * (1 + 0.2 * ((rpm - 1400) / 1000) ** 2)
    return 1.5 + 2.0 * (rpm / 1000 - 0.7) + sfc * power_kw


def learned_map(seed: int = 1, n: int = 6000):
    rng = np.random.default_rng(seed)
    rpm = rng.uniform(800, 2500, n)
    torque = rng.uniform(50, 900, n)
    fuel = true_fuel_lph(rpm, torque) + rng.normal(0, 0.2, n)
    state = fuel_map_init(REFERENCE_NM)
    # In batches, as the monitor feeds it once a second: the same fit as all at once.
    for chunk in np.array_split(np.arange(n), 30):
        state = fuel_map_update(state, rpm[chunk], torque[chunk], fuel[chunk])
    return state


def test_fuel_map_recovers_a_known_map_where_it_has_data():
    state = learned_map()
    rpm, torque = np.meshgrid(np.linspace(900, 2400, 16), np.linspace(100, 850, 16))
    error = fuel_map_rate(state, rpm, torque) - true_fuel_lph(rpm, torque)
    assert np.sqrt(np.mean(error**2)) < 0.5  # L/h, against 5..60 L/h
    assert fuel_map_seen(state, rpm, torque).all()
    assert not fuel_map_seen(state, 3500.0, 100.0)
    # The best specific consumption is where the map puts it.
    sfc = specific_consumption(state, rpm, np.full_like(rpm, 800.0))
    best_rpm = rpm[np.unravel_index(np.nanargmin(sfc), sfc.shape)]
    assert 1100 <= best_rpm <= 1700


def test_fuel_map_ignores_overrun_and_bad_samples():
    state = fuel_map_init(REFERENCE_NM)
    after = fuel_map_update(state, [1500.0, 1500.0, math.nan], [-100.0, 0.0, 300.0], [0.0, 0.0, 10.0])
    assert after is state
    # Before any data the prior gives a usable, plausible map (about 0.25 L/kWh).
    assert 0.2 < float(specific_consumption(state, 1500.0, 600.0)) < 0.35


def model(mass_kg: float = 10_000.0) -> VehicleModel:
    vehicle = VehicleModel(ETA, RoadLoad(mass_kg, 900.0, 20.0, 3.0))
    vehicle.fuel_map = learned_map()
    vehicle.engine = EngineLimits(((700, 560), (1100, 950), (1600, 1100), (2000, 990), (2400, 816)), 2750.0)
    for gear, ratio in ((5, 140.0), (6, 105.0), (7, 91.0)):
        for _ in range(20):
            vehicle.gears.add(gear, ratio * 20.0, 20.0)
    return vehicle


def tick(t: float, speed: float, **overrides: float) -> Tick:
    values = dict(
        t=t, speed_mps=speed, accel_mps2=0.0, grade=0.0, rpm=91.0 * speed, torque_nm=400.0,
        fuel_lph=20.0, gear=7, locked=True, braking=False,
    )  # fmt: skip
    values.update(overrides)
    return Tick(**values)


def test_cruise_advice_lowers_speed_within_tolerance_and_says_what_it_saves():
    vehicle = model()
    advisor = CruiseSpeedAdvisor()
    cruise = 88 / 3.6
    advice = [a for t in range(40) for a in advisor.update(tick(float(t), cruise), vehicle)]
    assert advice and advice[0].kind == "cruise_speed"
    target = advice[0].action["speed_mps"]
    assert cruise - CRUISE_TOLERANCE_MPS - 1e-9 <= target < cruise
    # The saving is the model's own fuel per km at the two speeds.
    expected = vehicle.fuel_per_km(cruise) - vehicle.fuel_per_km(target)
    assert advice[0].saving_l_per_100km == pytest.approx(100 * expected, rel=1e-3)
    assert advice[0].saving_pct > 2.0


def test_no_advice_where_the_model_needs_no_fuel_to_cruise():
    # Early estimates can make road load vanish (here a truck that glides): nothing to save, no crash.
    vehicle = model()
    vehicle.road = RoadLoad(10_000.0, -5000.0, 0.0, 0.0)
    advisor, gears = CruiseSpeedAdvisor(), GearAdvisor()
    assert not [a for t in range(40) for a in advisor.update(tick(float(t), 88 / 3.6), vehicle)]
    assert not [a for t in range(40) for a in gears.update(tick(float(t), 88 / 3.6, torque_nm=1.0), vehicle)]


def test_cruise_advice_does_not_ratchet_down_when_followed():
    vehicle = model()
    advisor = CruiseSpeedAdvisor()
    first = next(a for t in range(25) for a in advisor.update(tick(float(t), 88 / 3.6), vehicle))
    target = first.action["speed_mps"]
    later = [a for t in range(25, 200) for a in advisor.update(tick(float(t), target), vehicle)]
    assert later, "standing advice is repeated"
    assert all(a.action["speed_mps"] == pytest.approx(target) for a in later)


def test_gear_advice_picks_the_higher_gear_for_the_same_force():
    vehicle = model()
    advisor = GearAdvisor()
    speed = 16.0  # 2240 rpm in 5th, 1460 rpm in 7th
    advice = [
        a
        for t in range(10)
        for a in advisor.update(tick(float(t), speed, gear=5, rpm=140.0 * speed, torque_nm=400.0), vehicle)
    ]
    assert advice and advice[0].action["gear"] in (6.0, 7.0)
    assert advice[0].saving_lph > 0


def test_idle_advice_after_the_allowance_with_the_idle_rate():
    advisor = IdleAdvisor()
    vehicle = model()
    advice = [
        a
        for t in range(120)
        for a in advisor.update(tick(float(t), 0.0, rpm=700.0, fuel_lph=2.0, torque_nm=0.0), vehicle)
    ]
    assert len(advice) == 1 and advice[0].t == pytest.approx(IDLE_ALLOWANCE_S)
    assert advice[0].saving_lph == pytest.approx(2.0)
    assert advisor.trip_saving_l == pytest.approx(2.0 * (119 - IDLE_ALLOWANCE_S) / 3600)


def test_harsh_acceleration_counts_fuel_above_the_best_efficiency():
    vehicle = model()
    advisor = HarshAccelerationAdvisor()
    ticks = [tick(float(t), 5.0 + 1.2 * t, accel_mps2=1.2, fuel_lph=60.0, rpm=2300.0) for t in range(8)]
    ticks.append(tick(8.0, 15.0, accel_mps2=0.0))
    advice = [a for item in ticks for a in advisor.update(item, vehicle)]
    assert len(advice) == 1 and advice[0].kind == "harsh_acceleration"
    assert 0 < advice[0].saving_l < 8 * 60.0 / 3600
    assert advice[0].action["max_accel_mps2"] < 1.2


def test_harsh_braking_prices_the_energy_the_brakes_took():
    vehicle = model(mass_kg=10_000.0)
    advisor = HarshBrakingAdvisor()
    ticks = [tick(float(t), 20.0 - 2.0 * t, accel_mps2=-2.0, braking=True) for t in range(10)]
    ticks.append(tick(10.0, 0.0))
    advice = [a for item in ticks for a in advisor.update(item, vehicle)]
    assert len(advice) == 1
    # Brakes took m·a less the road load over the stop: at most the kinetic energy, ½ m v².
    kinetic_kwh = 0.5 * 10_000.0 * 20.0**2 / 3.6e6
    sfc_range = (0.2 / ETA * kinetic_kwh * 0.7, 0.35 / ETA * kinetic_kwh)
    assert sfc_range[0] < advice[0].saving_l < sfc_range[1]
