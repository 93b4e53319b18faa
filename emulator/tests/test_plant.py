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


# ------------------------------------------------------------------ physics (more in test_plant_physics.py)


def test_holds_at_standstill_and_idles(plant: FmuPlant) -> None:
    """Stopped on the brakes the converter is unloaded (reduced engine load at stop): exact idle fuel."""
    p = params()
    plant.initialize(p)
    plant.set_inputs(0.0, 0.25, 0.10)  # the driver model's standstill brake; no rolling backwards
    out = run(plant, 5)[-1]
    assert out["speed_mps"] == 0.0 and out["distance_m"] == 0.0
    assert out["engine_speed_rpm"] == pytest.approx(p["idle_rpm"], abs=1e-3)
    assert out["fuel_rate_lph"] == pytest.approx(p["idle_fuel_lph"], rel=1e-4)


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
    assert LMTV.payload_max_kg == 2268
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


@pytest.mark.parametrize("name", ["lmtv", "mrap", "class8"])
def test_every_profile_is_complete_and_sourced(name: str) -> None:
    profile = load_vehicle(name)
    assert profile.id == name
    assert set(profile.plant_parameters) == set(variables.PARAMETER_NAMES) == set(profile.sources)
    p = profile.plant_parameters
    # the shift schedule must have hysteresis and the lock-up must open above idle
    assert p["upshift_light_rpm"] > p["downshift_light_rpm"] and p["upshift_rpm"] > p["downshift_rpm"]
    assert p["lockup_rpm"] - 150 > p["idle_rpm"]


def test_class8_carries_the_nrel_numbers() -> None:
    """vehicle-facts.md: FASTSim Line_Haul_Conv / T3CO Class 8 sleeper [V]."""
    c8 = load_vehicle("class8")
    p = c8.parameters_for(c8.payload_max_kg)
    assert p["mass_kg"] == 31978 and c8.payload_max_kg == 17236
    assert p["cda_m2"] == pytest.approx(0.546 * 10.4, rel=1e-3)
    assert (p["crr"], p["wheel_radius_m"], p["driveline_efficiency"]) == (0.0061, 0.506, 0.97)
    rated_kw = max(p[f"wot_nm_{i}"] * p[f"wot_rpm_{i}"] for i in range(1, 7)) * math.pi / 30 / 1000
    assert rated_kw == pytest.approx(331, rel=0.01)


def test_profile_missing_files() -> None:
    with pytest.raises(ProfileError, match=r"^nosuch\.toml: file: no built-in vehicle profile 'nosuch'"):
        load_vehicle("nosuch")
    with pytest.raises(ProfileError, match=r"^/no/such/dir/x\.toml: file: "):
        load_vehicle("/no/such/dir/x.toml")
