"""The built-in FumeTruck FMU, the plant seam and the LMTV profile, against the real FMU (no mocks)."""

from __future__ import annotations

import math
import re
import time
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from emulator.plant import FmuPlant, open_plant
from emulator.plant.builtin import variables
from emulator.plant.builtin.build import build_fmu
from emulator.vehicles import ProfileError, load_vehicle

G = 9.80665
LMTV = load_vehicle("lmtv")
PAYLOAD_KG = LMTV.payload_max_kg


@pytest.fixture(scope="session")
def fmu_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Built once per session into a private cache, so the test also covers a cold build."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("XDG_CACHE_HOME", str(tmp_path_factory.mktemp("cache")))
        return build_fmu()


@pytest.fixture
def plant(fmu_path: Path) -> Iterator[FmuPlant]:
    with FmuPlant(fmu_path) as p:
        yield p


def params(**overrides: float) -> dict[str, float]:
    return {**LMTV.parameters_for(PAYLOAD_KG), **overrides}


def road_load(p: dict[str, float], v: float, grade: float = 0.0) -> float:
    """C1 + C2 v + C3 v^2 + m g sin a, from the profile numbers, independent of the FMU."""
    alpha = math.atan(grade)
    m = p["mass_kg"]
    c1 = p["crr"] * p["rolling_multiplier"] * m * G * math.cos(alpha)
    c3 = 0.5 * p["air_density"] * p["cda_m2"]
    return c1 + p["c2_n_per_mps"] * v + c3 * v * v + m * G * math.sin(alpha)


def run(plant: FmuPlant, seconds: float, dt: float = 0.01) -> list[dict[str, float]]:
    return [(plant.step(dt), plant.read_dict())[1] for _ in range(round(seconds / dt))]


# ------------------------------------------------------------------ the FMU artefact


def test_build_is_valid_and_cached(fmu_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert validate_fmu(str(fmu_path)) == []
    monkeypatch.setenv("XDG_CACHE_HOME", str(fmu_path.parent.parent))
    mtime = fmu_path.stat().st_mtime_ns
    t0 = time.perf_counter()
    assert build_fmu() == fmu_path
    assert time.perf_counter() - t0 < 0.5, "a cache hit must not rebuild"
    assert fmu_path.stat().st_mtime_ns == mtime


def test_model_description_and_header_agree(fmu_path: Path) -> None:
    md = read_model_description(str(fmu_path))
    with zipfile.ZipFile(fmu_path) as zf:
        header = zf.read("sources/variables.h").decode()
    refs = {m[1].lower(): int(m[2]) for m in re.finditer(r"#define VR_(\w+) (\d+)", header)}
    assert refs == {v.name: v.valueReference for v in md.modelVariables}
    assert [v.name for v in md.modelVariables] == [v.name for v in variables.VARIABLES]
    assert re.search(r'#define FUME_GUID "(.*)"', header)[1] == md.guid
    assert int(re.search(r"#define N_VARS (\d+)", header)[1]) == len(md.modelVariables)
    for v in md.modelVariables:
        if v.causality == "parameter":
            assert v.variability == "tunable"
            assert float(v.start) == variables.BY_NAME[v.name].start


def test_output_names_are_the_table_outputs(plant: FmuPlant) -> None:
    assert plant.output_names == variables.OUTPUT_NAMES
    plant.initialize(params())
    out = plant.read()
    assert out.dtype == np.float64 and out.shape == (len(variables.OUTPUT_NAMES),)


# ------------------------------------------------------------------ physics


def test_coast_down_without_engine_is_pure_road_load(plant: FmuPlant) -> None:
    # friction_multiplier = 0 takes the engine out of the balance, like a coast-down in neutral
    p = params(initial_speed_mps=80 / 3.6, friction_multiplier=0.0)
    plant.initialize(p)
    plant.set_inputs(0.0, 0.0, 0.0)
    checked = 0
    targets = [75, 60, 45, 30, 15]
    for out in run(plant, 400):
        if targets and out["speed_mps"] * 3.6 <= targets[0]:
            targets.pop(0)
            v = out["speed_mps"]
            expected = -road_load(p, v) / p["mass_kg"]
            assert out["accel_mps2"] == pytest.approx(expected, rel=0.02)
            assert out["resistance_n"] == pytest.approx(road_load(p, v), rel=1e-9)
            checked += 1
    assert checked == 5


def test_coast_down_in_gear_adds_engine_braking(plant: FmuPlant) -> None:
    """In gear the motoring friction acts through the driveline, divided by the efficiency."""
    p = params(initial_speed_mps=80 / 3.6)
    plant.initialize(p)
    plant.set_inputs(0.0, 0.0, 0.0)
    checked = 0
    last_shift = -math.inf
    for i, out in enumerate(run(plant, 120)):
        if out["shift_in_progress"] or not out["lockup_engaged"]:
            last_shift = i
        # sample every 2 s, once the torque has settled after the last shift
        if i % 200 or i - last_shift < 200 or out["speed_mps"] < 3:
            continue
        assert out["indicated_torque_pct"] < 1e-6 and out["fuel_rate_lph"] == 0.0  # overrun fuel cut
        n, v = out["engine_speed_rpm"], out["speed_mps"]
        ratio = p[f"gear_ratio_{int(out['gear'])}"]
        f_idle, f_gov = p["friction_nm_at_idle"], p["friction_nm_at_governed"]
        friction = f_idle + (f_gov - f_idle) * (n - p["idle_rpm"]) / (p["governed_rpm"] - p["idle_rpm"])
        drag = friction * ratio * p["final_drive"] / (p["driveline_efficiency"] * p["wheel_radius_m"])
        expected = -(road_load(p, v) + drag) / p["mass_kg"]
        assert out["accel_mps2"] == pytest.approx(expected, rel=0.02)
        checked += 1
    assert checked >= 5


def test_steady_speed_on_3_percent_grade(plant: FmuPlant) -> None:
    grade = 0.03
    p = params()
    plant.initialize(p)
    plant.set_inputs(0.5, 0.0, grade)
    out = run(plant, 300)[-1]
    assert abs(out["accel_mps2"]) < 1e-4 and not out["shift_in_progress"]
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


def test_lmtv_top_speed(plant: FmuPlant) -> None:
    plant.initialize(params())
    plant.set_inputs(1.0, 0.0, 0.0)
    out = run(plant, 150)[-1]
    print(f"\nLMTV top speed at GVW: {out['speed_mps'] * 3.6:.1f} km/h in gear {out['gear']:.0f}")
    assert 85 <= out["speed_mps"] * 3.6 <= 100
    assert out["gear"] == LMTV.plant_parameters["n_gears"]


@pytest.mark.parametrize("grade", [0.25, 0.30])
def test_lmtv_climbs_steep_grades_in_gear_1(plant: FmuPlant, grade: float) -> None:
    plant.initialize(params())
    plant.set_inputs(1.0, 0.0, grade)
    outs = run(plant, 30)
    assert {o["gear"] for o in outs} == {1.0}
    assert outs[-1]["speed_mps"] > 1.5 and outs[-1]["distance_m"] > 30


def test_holds_at_standstill_and_idles(plant: FmuPlant) -> None:
    p = params()
    plant.initialize(p)
    plant.set_inputs(0.0, 0.0, 0.10)  # no rolling backwards
    out = run(plant, 5)[-1]
    assert out["speed_mps"] == 0.0 and out["distance_m"] == 0.0
    assert out["engine_speed_rpm"] == p["idle_rpm"]
    assert out["fuel_rate_lph"] == pytest.approx(p["idle_fuel_lph"], rel=1e-6)


def test_brakes_stop_the_truck(plant: FmuPlant) -> None:
    plant.initialize(params(initial_speed_mps=15.0))
    plant.set_inputs(0.0, 1.0, 0.0)
    outs = run(plant, 10)
    assert outs[0]["brake_force_n"] == LMTV.plant_parameters["brake_max_force_n"]
    assert outs[-1]["speed_mps"] == 0.0
    assert min(o["speed_mps"] for o in outs) >= 0.0


def test_friction_fault_raises_torque_and_fuel_at_same_speed(plant: FmuPlant) -> None:
    """The paper's fault: more friction shows as more indicated torque and fuel for the same road load."""
    readings = []
    for multiplier in (1.0, 1.5):
        plant.initialize(params(initial_speed_mps=15.0, friction_multiplier=multiplier))
        plant.set_inputs(0.0, 0.0, 0.0)
        plant.step(0.01)
        plant.set_parameter("torque_tau_s", 0.0)
        # pedal that holds 15 m/s: solve net torque = road load / driveline gain, by bisection
        lo, hi = 0.0, 1.0
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            plant.set_inputs(mid, 0.0, 0.0)
            plant.step(1e-6)
            out = plant.read_dict()
            lo, hi = (mid, hi) if out["wheel_force_n"] < out["resistance_n"] else (lo, mid)
        readings.append(out)
    healthy, worn = readings
    assert worn["wheel_force_n"] == pytest.approx(healthy["wheel_force_n"], rel=1e-3)
    assert worn["indicated_torque_pct"] > healthy["indicated_torque_pct"] + 1
    assert worn["fuel_rate_lph"] > healthy["fuel_rate_lph"]


def test_throughput(plant: FmuPlant) -> None:
    """Informational: steps/s of set_inputs + step + read at dt = 0.01 s (no timing assertion)."""
    plant.initialize(params())
    n = 50_000
    t0 = time.perf_counter()
    for i in range(n):
        plant.set_inputs(0.6 if i % 2000 < 1500 else 0.0, 0.0, 0.01)
        plant.step(0.01)
        plant.read()
    rate = n / (time.perf_counter() - t0)
    print(f"\nFmuPlant set_inputs + step(0.01) + read: {rate:,.0f} steps/s")


# ------------------------------------------------------------------ seam errors


def test_open_plant_specs(fmu_path: Path, tmp_path: Path) -> None:
    with open_plant(f"fmu:{fmu_path}") as p:
        assert "speed_mps" in p.output_names
    with pytest.raises(ValueError, match="unknown plant spec 'nosuch:x'"):
        open_plant("nosuch:x")
    with pytest.raises(ValueError, match="no such file"):
        open_plant(f"fmu:{tmp_path / 'missing.fmu'}")


def test_parameter_errors_name_parameter_and_fmu(plant: FmuPlant, fmu_path: Path) -> None:
    with pytest.raises(ValueError, match=f"'no_such_thing'.*{re.escape(str(fmu_path))}"):
        plant.set_parameter("no_such_thing", 1.0)
    with pytest.raises(ValueError, match=r"mass_kg = -5 is outside \[1, inf\]"):
        plant.initialize({"mass_kg": -5.0})
    plant.initialize(params())
    plant.set_parameter("crr", 0.02)  # tunable at run time
    assert plant.read_dict()["c1_n"] == pytest.approx(0.02 * params()["mass_kg"] * G)


def test_fmu_state_round_trip(plant: FmuPlant) -> None:
    """getFMUstate/setFMUstate restore everything (declared canGetAndSetFMUstate)."""
    plant.initialize(params())
    plant.set_inputs(0.8, 0.0, 0.02)
    run(plant, 5)
    state = plant._slave.getFMUstate()
    first = run(plant, 3)[-1]
    plant._slave.setFMUstate(state)
    plant._slave.freeFMUstate(state)
    assert run(plant, 3)[-1] == first


def test_time_advances_from_start_time(plant: FmuPlant) -> None:
    plant.initialize(params(), start_time=100.0)
    for _ in range(10):
        plant.step(0.1)
    assert plant.time == pytest.approx(101.0)


# ------------------------------------------------------------------ vehicle profile


def test_lmtv_profile() -> None:
    p = LMTV.plant_parameters
    assert LMTV.id == "lmtv" and LMTV.curb_mass_kg == 7978
    assert set(p) == set(variables.PARAMETER_NAMES) == set(LMTV.sources)
    top = 2 * math.pi * p["wheel_radius_m"] * p["governed_rpm"] / 60 / (p["gear_ratio_7"] * p["final_drive"])
    assert top * 3.6 == pytest.approx(94, abs=0.5)
    assert LMTV.parameters_for(1000)["mass_kg"] == 8978
    with pytest.raises(ValueError, match="payload"):
        LMTV.parameters_for(LMTV.payload_max_kg + 1)


_GOOD = (Path(__file__).parents[1] / "vehicles" / "lmtv.toml").read_text()


@pytest.mark.parametrize(
    ("edit", "field", "problem"),
    [
        (("curb_mass_kg = 7978", "curb_mass_kg = -1"), "vehicle.curb_mass_kg", "must be positive"),
        (("payload_max_kg = 2268", ""), "vehicle.payload_max_kg", "missing"),
        (("crr = 0.010", 'crr = "low"'), "plant.crr", "expected a finite number"),
        (("crr = 0.010", "crr = 0.010\nwarp_drive = 1"), "plant.warp_drive", "unknown plant parameter"),
        (("\nmass_kg = 7978", "\nmass_kg = -7978"), "plant.mass_kg", "outside"),
        (("idle_rpm = 700\n", ""), "plant.idle_rpm", "missing"),
        (('crr = "395', 'xcrr = "395'), "sources.xcrr", "names no plant parameter"),
        (("[plant]", "[plantx]"), "[plant]", "missing table"),
    ],
)
def test_profile_errors_are_one_line(tmp_path: Path, edit: tuple[str, str], field: str, problem: str) -> None:
    assert edit[0] in _GOOD
    path = tmp_path / "bad.toml"
    path.write_text(_GOOD.replace(edit[0], edit[1], 1))
    with pytest.raises(ProfileError) as info:
        load_vehicle(str(path))
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: {field}: ") and problem in message


def test_profile_missing_files() -> None:
    with pytest.raises(ProfileError, match=r"^nosuch\.toml: file: no built-in vehicle profile 'nosuch'"):
        load_vehicle("nosuch")
    with pytest.raises(ProfileError, match=r"^/no/such/dir/x\.toml: file: "):
        load_vehicle("/no/such/dir/x.toml")
