"""Driveline physics of the FumeTruck FMU for every vehicle profile: road load with rotating inertia,
force balance on grades, top speed and gradeability, torque converter, lock-up and shift schedule.

Runs the real FMU through FmuPlant (no mocks)."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator

import pytest

from emulator.plant import FmuPlant
from emulator.plant.builtin.build import build_fmu
from emulator.vehicles import VehicleProfile, load_vehicle

G = 9.80665
PROFILES = ("lmtv", "mrap", "class8")
LOCKUP_HYST_RPM = 150  # fume_truck.c: lock-up opens this far below lockup_rpm


@pytest.fixture(scope="module")
def plant() -> Iterator[FmuPlant]:
    with FmuPlant(build_fmu()) as p:
        yield p


def loaded(name: str, **overrides: float) -> dict[str, float]:
    profile: VehicleProfile = load_vehicle(name)
    return {**profile.parameters_for(profile.payload_max_kg), **overrides}


def road_load(p: dict[str, float], v: float, grade: float = 0.0) -> float:
    """C1 + C2 v + C3 v^2 + m g sin a, from the profile numbers, independent of the FMU."""
    alpha = math.atan(grade)
    m = p["mass_kg"]
    c1 = p["crr"] * p["rolling_multiplier"] * m * G * math.cos(alpha)
    c3 = 0.5 * p["air_density"] * p["cda_m2"]
    return c1 + p["c2_n_per_mps"] * v + c3 * v * v + m * G * math.sin(alpha)


def equivalent_mass(p: dict[str, float], gear_ratio: float, locked: bool) -> float:
    """m + J_w / r^2 + J_e (i_g i_fd / r)^2, the engine term only while the lock-up couples it rigidly."""
    r = p["wheel_radius_m"]
    k = gear_ratio * p["final_drive"] / r
    return (
        p["mass_kg"] + p["wheel_inertia_kgm2"] / r**2 + (p["engine_inertia_kgm2"] * k**2 if locked else 0.0)
    )


def run(plant: FmuPlant, seconds: float, dt: float = 0.01) -> list[dict[str, float]]:
    return [(plant.step(dt), plant.read_dict())[1] for _ in range(round(seconds / dt))]


def settled(outs: list[dict[str, float]], i: int, hold: int = 200) -> bool:
    """Locked, not shifting, and neither for the last `hold` samples (the torque lag has settled)."""
    window = outs[max(0, i - hold) : i + 1]
    return len(window) > hold and all(o["lockup_engaged"] and not o["shift_in_progress"] for o in window)


# ------------------------------------------------------------------ road load and force balance


@pytest.mark.parametrize("name", PROFILES)
@pytest.mark.parametrize("engine_drag", [False, True], ids=["no-drag", "engine-drag"])
def test_coast_down_from_80_kmh(plant: FmuPlant, name: str, engine_drag: bool) -> None:
    """a = -(C1 + C2 v + C3 v^2 + engine drag) / m_eq within 2 %, with m_eq from the profile's inertias.

    friction_multiplier = 0 takes the engine's drag out but not its inertia (it still turns locked)."""
    p = loaded(name, initial_speed_mps=80 / 3.6, friction_multiplier=1.0 if engine_drag else 0.0)
    plant.initialize(p)
    plant.set_inputs(0.0, 0.0, 0.0)
    outs = run(plant, 200)
    checked = 0
    for i, out in enumerate(outs):
        if i % 100 or not settled(outs, i) or out["speed_mps"] < 3:
            continue
        n, v, ratio = out["engine_speed_rpm"], out["speed_mps"], out["gear_ratio"]
        drag = 0.0
        if engine_drag:
            f_idle, f_gov = p["friction_nm_at_idle"], p["friction_nm_at_governed"]
            friction = f_idle + (f_gov - f_idle) * (n - p["idle_rpm"]) / (p["governed_rpm"] - p["idle_rpm"])
            drag = friction * ratio * p["final_drive"] / (p["driveline_efficiency"] * p["wheel_radius_m"])
            assert out["fuel_rate_lph"] == 0.0  # overrun fuel cut
        m_eq = equivalent_mass(p, ratio, locked=True)
        assert out["equivalent_mass_kg"] == pytest.approx(m_eq, rel=1e-9)
        assert out["accel_mps2"] == pytest.approx(-(road_load(p, v) + drag) / m_eq, rel=0.02)
        assert out["resistance_n"] == pytest.approx(road_load(p, v), rel=1e-9)
        checked += 1
    assert checked >= 5


@pytest.mark.parametrize("name", PROFILES)
def test_steady_speed_on_3_percent_grade(plant: FmuPlant, name: str) -> None:
    grade = 0.03
    p = loaded(name)
    plant.initialize(p)
    plant.set_inputs(0.5, 0.0, grade)
    out = run(plant, 300)[-1]
    assert abs(out["accel_mps2"]) < 1e-4 and not out["shift_in_progress"] and out["lockup_engaged"]
    v = out["speed_mps"]
    assert out["wheel_force_n"] == pytest.approx(road_load(p, v, grade), rel=0.01)
    wheel_from_engine = (
        out["engine_torque_nm"]
        * out["gear_ratio"]
        * p["final_drive"]
        * p["driveline_efficiency"]
        / p["wheel_radius_m"]
    )
    assert out["wheel_force_n"] == pytest.approx(wheel_from_engine, rel=1e-6)
    # J1939 view: net torque = (SPN 513 - SPN 514) x reference torque
    net = (out["indicated_torque_pct"] - out["friction_torque_pct"]) / 100 * p["ref_torque_nm"]
    assert net == pytest.approx(out["engine_torque_nm"], rel=1e-9)


# Top speed at full payload, flat road. LMTV: 94 km/h / 58 mph (vehicle-facts.md: piglix FMTV,
# militarytrader [S]). MRAP: ~65 mph = 105 km/h (vehicle-facts.md [U]). Class 8: speed limited to 65-70 mph
# (vehicle-facts.md [U]), the profile's road-speed governor at 65 mph.
TOP_SPEED_KMH = {"lmtv": (85, 100), "mrap": (95, 115), "class8": (100, 115)}


@pytest.mark.parametrize("name", PROFILES)
def test_top_speed(plant: FmuPlant, name: str) -> None:
    plant.initialize(loaded(name))
    plant.set_inputs(1.0, 0.0, 0.0)
    out = run(plant, 200)[-1]
    kmh = out["speed_mps"] * 3.6
    print(f"\n{name} top speed at full payload: {kmh:.1f} km/h in gear {out['gear']:.0f}")
    lo, hi = TOP_SPEED_KMH[name]
    assert lo <= kmh <= hi
    assert abs(out["accel_mps2"]) < 1e-3


# Gradeability from standstill at full payload. Military tactical trucks: the FMTV/MRAP requirement is
# 60 % on some vehicles; 25 % is asked here (a plausible floor, not the requirement). Loaded Class 8
# tractor-trailers: ~15 % is the usual startability floor. Engineering estimates [U].
GRADEABILITY = {"lmtv": 0.25, "mrap": 0.25, "class8": 0.15}


@pytest.mark.parametrize("name", PROFILES)
def test_gradeability_from_standstill(plant: FmuPlant, name: str) -> None:
    plant.initialize(loaded(name))
    plant.set_inputs(1.0, 0.0, GRADEABILITY[name])
    outs = run(plant, 30)
    assert outs[-1]["speed_mps"] > 1.5 and outs[-1]["distance_m"] > 30
    assert min(o["engine_speed_rpm"] for o in outs) >= loaded(name)["idle_rpm"] - 10


# ------------------------------------------------------------------ torque converter and lock-up


@pytest.mark.parametrize("name", PROFILES)
def test_converter_stall_multiplies_torque(plant: FmuPlant, name: str) -> None:
    """Held at stall (brakes stronger than the stall pull), the turbine gives stall ratio x engine torque."""
    p = loaded(name, brake_max_force_n=1e7)
    plant.initialize(p)
    plant.set_inputs(1.0, 1.0, 0.0)
    out = run(plant, 5)[-1]
    assert out["speed_mps"] == 0.0 and out["converter_slip"] == 1.0 and not out["lockup_engaged"]
    direct = out["engine_torque_nm"] * out["gear_ratio"] * p["final_drive"] * p["driveline_efficiency"]
    direct /= p["wheel_radius_m"]
    assert out["wheel_force_n"] == pytest.approx(p["converter_stall_ratio"] * direct, rel=0.01)
    # stall speed from the capacity factor: engine torque = (n / K)^2
    assert out["engine_speed_rpm"] == pytest.approx(
        p["converter_k_factor"] * math.sqrt(out["engine_torque_nm"]), rel=0.01
    )
    assert 1400 <= out["engine_speed_rpm"] <= 2300  # plausible stall speeds of these engines


@pytest.mark.parametrize("name", PROFILES)
def test_launch_lockup_and_idle(plant: FmuPlant, name: str) -> None:
    """Full-pedal launch: multiplication at first, lock-up only from lockup_gear above its speed, then a
    stop on the brakes; the engine never falls below idle."""
    p = loaded(name)
    plant.initialize(p)
    plant.set_inputs(1.0, 0.0, 0.0)
    outs = run(plant, 40)
    k = p["final_drive"] * p["driveline_efficiency"] / p["wheel_radius_m"]
    multiplied = [o["wheel_force_n"] / (o["engine_torque_nm"] * o["gear_ratio"] * k) for o in outs[:300]]
    assert max(multiplied) > 1.3
    plant.set_inputs(0.0, 0.6, 0.0)
    outs += run(plant, 40)
    assert outs[-1]["speed_mps"] == 0.0
    assert any(o["lockup_engaged"] for o in outs)
    for o in outs:
        if o["lockup_engaged"]:
            assert o["gear"] >= p["lockup_gear"] and o["speed_mps"] >= p["lockup_speed_mps"]
            assert o["turbine_speed_rpm"] >= p["lockup_rpm"] - LOCKUP_HYST_RPM - 1
            assert o["converter_slip"] == 0.0
    assert min(o["engine_speed_rpm"] for o in outs) >= p["idle_rpm"] - 10
    assert outs[-1]["engine_speed_rpm"] == pytest.approx(p["idle_rpm"], abs=1)


def test_creeps_at_idle_without_brakes(plant: FmuPlant) -> None:
    """Off the brakes the idling converter creeps the truck (gently, to about turbine = pump speed)."""
    p = loaded("lmtv")
    plant.initialize(p)
    plant.set_inputs(0.0, 0.0, 0.0)
    out = run(plant, 20)[-1]
    assert 0.5 < out["speed_mps"] * 3.6 < 5
    assert out["engine_speed_rpm"] == pytest.approx(p["idle_rpm"], abs=10)


def test_payload_change_at_a_stop(plant: FmuPlant) -> None:
    """mass_kg is tunable at run time: loading at a stop changes C1, m_eq and the launch."""
    p = loaded("lmtv")
    plant.initialize({**p, "mass_kg": load_vehicle("lmtv").curb_mass_kg})
    plant.set_inputs(0.0, 0.25, 0.0)
    run(plant, 1)
    before = plant.read_dict()
    plant.set_parameter("mass_kg", p["mass_kg"])
    after = plant.read_dict()
    assert after["c1_n"] == pytest.approx(p["crr"] * p["mass_kg"] * G)
    assert after["equivalent_mass_kg"] - before["equivalent_mass_kg"] == pytest.approx(
        p["mass_kg"] - load_vehicle("lmtv").curb_mass_kg
    )


# ------------------------------------------------------------------ shift schedule


def upshift_speeds(plant: FmuPlant, name: str, pedal: float) -> list[float]:
    plant.initialize(loaded(name))
    plant.set_inputs(pedal, 0.0, 0.0)
    speeds, gear = [], 1.0
    for o in run(plant, 90):
        if o["gear"] > gear:
            speeds.append(o["speed_mps"])
        gear = o["gear"]
    return speeds


@pytest.mark.parametrize("name", PROFILES)
def test_light_pedal_upshifts_earlier(plant: FmuPlant, name: str) -> None:
    light, full = upshift_speeds(plant, name, 0.3), upshift_speeds(plant, name, 1.0)
    assert len(light) >= 3 and len(full) >= 3
    # compare the same upshifts (2->3 onwards: 1->2 at light pedal waits for the wide first step)
    for v_light, v_full in zip(light[1:3], full[1:3], strict=True):
        assert v_light < 0.85 * v_full


def test_kick_down(plant: FmuPlant) -> None:
    p = loaded("lmtv", initial_speed_mps=60 / 3.6)
    plant.initialize(p)
    plant.set_inputs(0.3, 0.0, 0.0)
    cruising = run(plant, 20)[-1]
    plant.set_inputs(1.0, 0.0, 0.0)
    floored = run(plant, 1)
    assert min(o["gear"] for o in floored) < cruising["gear"]


@pytest.mark.parametrize("name", PROFILES)
@pytest.mark.parametrize("pedal", [0.6, 1.0])
def test_no_gear_hunting_on_5_percent_grade(plant: FmuPlant, name: str, pedal: float) -> None:
    plant.initialize(loaded(name))
    plant.set_inputs(pedal, 0.0, 0.05)
    run(plant, 120)  # reach steady state
    outs = run(plant, 60)
    shifts = sum(1 for a, b in itertools.pairwise(outs) if a["gear"] != b["gear"])
    lockups = sum(1 for a, b in itertools.pairwise(outs) if a["lockup_engaged"] != b["lockup_engaged"])
    assert shifts == 0 and lockups == 0
    assert outs[-1]["speed_mps"] > 3
