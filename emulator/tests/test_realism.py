"""Realism (--realism): seeded unit-to-unit draws, and each effect on the bus and in the plant."""

import dataclasses
import math

import numpy as np
import pytest

from bus_profiles import load_bus_profile, load_database
from emulator.cycles import load_cycle, parse_cycle
from emulator.plant import open_plant
from emulator.realism import TABLE, Realism, RoadSurface, check_level
from emulator.realism.draw import Normal
from emulator.runner import Emulation, RunSettings
from emulator.sensors import ToothedWheelSensor
from emulator.vehicles import load_vehicle
from fume_hil.errors import InputError
from fume_hil.j1939.ids import split_id

G = 9.80665
# Rest, a pull-away, cruise with a climb, a stop: low speed (tooth counting) and load (accessories).
CYCLE = "time_s,speed_mps,grade\n0,0,0\n10,0,0\n30,12,0.02\n80,14,0.03\n100,5,0\n110,0,0\n120,0,0\n"


def _settings(vehicle="lmtv", cycle=None, seed=3, quiet_sensors=False, duration_s=None):
    profile = load_vehicle(vehicle)
    bus = load_bus_profile(vehicle)
    if quiet_sensors:  # no noise: the bus carries the realism's values exactly, to the SPN's resolution
        bus = dataclasses.replace(bus, sensors={})
    cycle = cycle or parse_cycle(CYCLE, "test.csv", "test")
    return RunSettings(profile, bus, cycle, 0.5 * profile.payload_max_kg, seed, duration_s=duration_s)


def _stepped(settings, realism, seconds):
    """The emulation's own plant, world and ECUs stepped by hand: (state copy, decoded groups) per tick,
    so a frame can be held against the state it was built from."""
    database = load_database()
    by_pgn = {split_id(m.frame_id).pgn: m for m in database.messages}
    out = []
    with open_plant("builtin") as plant:
        emulation = Emulation(settings, plant, None, realism)
        dt = settings.step_s
        emulation.network.start(0.0, emulation.state)
        for step in range(round(seconds / dt)):
            t = step * dt
            emulation._advance(t, dt)
            decoded = {}
            for _, arbitration_id, data in emulation.network.tick(t + dt, emulation.state):
                message = by_pgn.get(split_id(arbitration_id).pgn)
                if message is not None and len(data) == message.length:
                    decoded[message.name] = message.decode(data, decode_choices=False)
            out.append((dict(emulation.state), decoded))
        return emulation, out


@pytest.fixture(scope="module")
def runs(tmp_path_factory, run_settings):
    """Default (no realism argument), ideal and typical runs of one cycle and seed."""
    out = {}
    for name, level in (("default", None), ("ideal", "ideal"), ("typical", "typical")):
        folder = tmp_path_factory.mktemp(name)
        out[name] = run_settings(folder, _settings(), realism=level)
    return out


def test_levels_are_checked():
    assert check_level("harsh") == "harsh"
    with pytest.raises(InputError, match="'real' is not one of ideal, typical, harsh"):
        check_level("real")


def test_draws_are_reproducible_and_differ_between_seeds():
    vehicle = load_vehicle("class8")
    first = Realism.draw("typical", vehicle, 8000.0, 5)
    assert first == Realism.draw("typical", vehicle, 8000.0, 5)
    other = Realism.draw("typical", vehicle, 8000.0, 6)
    varied = [
        name for name, effect in zip(first.values, TABLE, strict=True) if isinstance(effect.typical, Normal)
    ]
    assert all(first[name] != other[name] for name in varied)
    assert first.values.keys() == {effect.name for effect in TABLE}


def test_ideal_draws_nothing():
    vehicle = load_vehicle("class8")
    ideal = Realism.draw("ideal", vehicle, 0.0, 5)
    profile = load_bus_profile("class8")
    assert not ideal.active and ideal.values == {}
    assert ideal.ecu_state() == {} and ideal.plant_parameters() == {}
    assert ideal.bus_profile(profile) is profile


@pytest.mark.parametrize("level", ["typical", "harsh"])
def test_nominal_unit_is_the_centre_of_the_draws(level):
    vehicle = load_vehicle("class8")
    unit = Realism.nominal(level, vehicle, vehicle.payload_max_kg)
    draws = [Realism.draw(level, vehicle, 8000.0, seed) for seed in range(1000)]
    assert list(unit.values) == [effect.name for effect in TABLE]
    # within sampling error of the draws' mean (the clips are far enough out to move it < 0.01 σ)
    off = {
        name: (nominal, mean)
        for name, nominal in unit.values.items()
        if abs(nominal - (mean := float(np.mean(x := [d[name] for d in draws]))))
        > 4 * np.std(x) / math.sqrt(len(x)) + 1e-12
    }
    assert off == {}
    plant = unit.plant_parameters()
    assert plant["driveline_spin_loss_nm"] == unit["driveline_spin_loss_share"] * 2500
    load_radius = unit["tyre_radius_error"] + 0.5 * unit["tyre_load_sensitivity"]
    assert plant["wheel_radius_m"] == pytest.approx(0.506 * (1 + load_radius), rel=1e-12)
    assert Realism.nominal("ideal", vehicle, 0.0).plant_parameters() == {}


def test_typical_magnitudes_have_the_stated_spread():
    vehicle = load_vehicle("class8")
    draws = [Realism.draw("typical", vehicle, 8000.0, seed) for seed in range(1500)]

    def sigma(name):
        return float(np.std([d[name] for d in draws]))

    # Issue 19: σ 3 % of reading, σ 1 % of reference torque, σ 5 % of friction (clipped at 3σ: ~1 % less).
    assert sigma("torque_gain_error") == pytest.approx(0.03, rel=0.08)
    assert sigma("torque_offset_pct") == pytest.approx(1.0, rel=0.08)
    assert sigma("friction_map_error_idle") == pytest.approx(0.05, rel=0.08)
    assert abs(np.mean([d["torque_gain_error"] for d in draws])) < 0.003
    # The wheel-speed reading is off by up to ±2 %, most units by well under 1 %.
    ratios = np.array([d.radius_ratio for d in draws])
    assert np.all(np.abs(ratios - 1) <= 0.02 + 1e-12)
    assert 0.004 < np.std(ratios) < 0.01
    harsh = [Realism.draw("harsh", vehicle, 8000.0, seed)["torque_gain_error"] for seed in range(400)]
    assert np.std(harsh) > 1.5 * sigma("torque_gain_error")


def test_ideal_run_is_bit_identical_to_no_realism(runs):
    _, default_bus, _ = runs["default"]
    ideal_truth, ideal_bus, ideal_summary = runs["ideal"]
    assert ideal_bus == default_bus
    assert not any(name.startswith("realism/") for name in ideal_truth)
    assert ideal_summary.realism == ()
    _, typical_bus, _ = runs["typical"]
    assert typical_bus != ideal_bus


def test_typical_run_publishes_and_summarizes_every_effect(runs):
    truth, _, summary = runs["typical"]
    constants = [
        "torque_gain_error",
        "torque_offset_pct",
        "friction_map_error_idle",
        "wheel_radius_m",
        "wheel_speed_ratio",
        "driveline_spin_loss_nm",
        "tyre_cold_crr_factor",
        "wind_mean_mps",
        "fan_rated_kw",
        "accel_bias_mps2",
        "accel_mount_pitch_deg",
        "wheel_sensor_teeth",
    ]
    varying = [
        "wind_mps",
        "accessory_torque_nm",
        "surface_crr_multiplier",
        "fan_speed_pct",
        "compressor_loaded",
        "friction_map_error",
        "sensed_wheel_speed_mps",
    ]
    for name in constants:
        assert 1 <= len(truth[f"realism/{name}"]) <= 13  # at the start, then every 10 s of 120
    for name in varying:
        assert len(truth[f"realism/{name}"]) == len(truth["speed_mps"])
    wind = [s.value for s in truth["realism/wind_mps"]]
    assert np.std(wind) > 0.1  # gusts
    assert min(s.value for s in truth["realism/accessory_torque_nm"]) > 0  # alternator at least
    text = "\n".join(summary.realism)
    assert text.startswith("realism typical: torque gain ")
    for word in ("friction map", "tyre radius", "driveline spin", "wind", "fan", "accelerometer bias"):
        assert word in text


def test_accessories_take_engine_power(runs):
    """Same driver, same trace: the typical truck's accessories and losses cost fuel."""
    _, _, ideal = runs["ideal"]
    _, _, typical = runs["typical"]
    assert typical.fuel_used_l > 1.02 * ideal.fuel_used_l


def test_ecu_reports_torque_and_friction_through_the_unit_error():
    settings = _settings(quiet_sensors=True)
    emulation, ticks = _stepped(settings, "typical", 40.0)
    r = emulation.realism
    assert abs(r["torque_gain_error"]) > 0.005 and abs(r["friction_map_error_idle"]) > 0.005
    pairs = []
    for state, decoded in ticks:
        if "EEC1" in decoded and state["indicated_torque_pct"] > 10:
            expected = state["indicated_torque_pct"] * r.torque_gain + r["torque_offset_pct"]
            reported = decoded["EEC1"]["ActualEnginePctTorque"] + decoded["EEC1"].get(
                "ActualEnginePctTorqueFrac", 0.0
            )
            assert reported == pytest.approx(expected, abs=0.07)
            pairs.append((state["indicated_torque_pct"], reported))
        if "EEC3" in decoded and state["engine_speed_rpm"] > 500:
            true_friction = state["friction_torque_pct"]
            idle, governed = state["idle_rpm"], state["governed_rpm"]
            share = min(max((state["engine_speed_rpm"] - idle) / (governed - idle), 0.0), 1.0)
            error = r["friction_map_error_idle"] + share * (
                r["friction_map_error_governed"] - r["friction_map_error_idle"]
            )
            assert decoded["EEC3"]["NominalFrictionPctTorque"] == pytest.approx(
                true_friction * (1 + error), abs=0.51
            )
    assert len(pairs) > 100
    slope, intercept = np.polyfit(*np.array(pairs).T, 1)
    assert slope == pytest.approx(r.torque_gain, abs=0.002)
    assert intercept == pytest.approx(r["torque_offset_pct"], abs=0.1)
    # EC1 publishes the spec's reference torque: the true torque scale is off by the gain.
    assert emulation.state["ref_torque_nm"] == load_vehicle("lmtv").plant_parameters["ref_torque_nm"]


def test_wheel_speed_reads_through_the_calibrated_radius():
    seed = next(
        s
        for s in range(50)
        if abs(Realism.draw("typical", load_vehicle("lmtv"), 1134, s).radius_ratio - 1) > 0.008
    )
    settings = _settings(seed=seed, quiet_sensors=True)
    emulation, ticks = _stepped(settings, "typical", 40.0)
    ratio = emulation.realism.radius_ratio
    spec = load_vehicle("lmtv").plant_parameters["wheel_radius_m"]
    assert emulation.state["wheel_radius_m"] == pytest.approx(spec * ratio)  # the plant's actual radius
    fast = [(s, d) for s, d in ticks if "CCVS1" in d and s["speed_mps"] > 8]
    assert len(fast) > 50
    for state, decoded in fast:
        reading = decoded["CCVS1"]["WheelBasedVehicleSpeed"] / 3.6
        assert reading == pytest.approx(state["speed_mps"] / ratio, abs=0.002)
    # Pulling away: standstill under a tooth per window (0.36 m/s), then whole teeth per window.
    step = 2 * math.pi * spec / (100 * 0.1)
    creeping = [d for s, d in ticks if "CCVS1" in d and 0 < s["speed_mps"] < 0.25]
    assert creeping and all(d["CCVS1"]["WheelBasedVehicleSpeed"] == 0 for d in creeping)
    counted = [
        d["CCVS1"]["WheelBasedVehicleSpeed"] / 3.6
        for s, d in ticks
        if "CCVS1" in d and 0.5 < s["speed_mps"] < 1.2
    ]
    assert counted and all(abs(x / step - round(x / step)) < 0.01 for x in counted)


def test_accelerometer_carries_the_unit_bias_scale_and_pitch():
    vehicle = load_vehicle("lmtv")
    seed = next(
        s
        for s in range(50)
        if abs(
            (r := Realism.draw("harsh", vehicle, 1134, s))["accel_bias_mps2"]
            + G * math.sin(math.radians(r["accel_mount_pitch_deg"]))
        )
        > 0.3
    )
    settings = _settings(seed=seed, quiet_sensors=True)
    emulation, ticks = _stepped(settings, "harsh", 5.0)
    r = emulation.realism
    pitch = math.radians(r["accel_mount_pitch_deg"])
    at_rest = [d["VDC2"]["LongitudinalAcceleration"] for s, d in ticks if "VDC2" in d]
    expected = G * math.sin(pitch) * (1 + r["accel_scale_error"]) + r["accel_bias_mps2"]
    assert at_rest and all(reading == pytest.approx(expected, abs=0.051) for reading in at_rest)


def test_tooth_count_quantizes_low_speed():
    sensor = ToothedWheelSensor(100, 0.5)
    step = sensor.step_mps  # 2π·0.5 / (100 · 0.1 s) = 0.314 m/s
    assert step == pytest.approx(0.314, abs=0.001)
    readings = [sensor.update(0.01, 0.9 / 0.5) for _ in range(300)]  # 0.9 m/s: counted, 2.9 teeth/window
    assert {round(x / step, 6) for x in readings[20:]} <= {2.0, 3.0}
    assert np.mean(readings[20:]) == pytest.approx(0.9, abs=0.03)
    sensor = ToothedWheelSensor(100, 0.5)
    assert all(sensor.update(0.01, 0.2 / 0.5) == 0.0 for _ in range(300))  # under a tooth per window
    sensor = ToothedWheelSensor(100, 0.5)
    assert sensor.update(0.01, 10.0 / 0.5) == pytest.approx(10.0)  # timed above the counting speed


def test_tactical_courses_have_gravel_and_shipped_cycles_are_paved():
    realism = Realism.draw("typical", load_vehicle("lmtv"), 0.0, 1)
    course = RoadSurface.for_cycle(load_cycle("tactical:4"), realism)
    along = [course.at(d) for d in range(0, 8000, 50)]
    assert 0.3 < np.mean([m > 1 for m in along]) < 0.9
    assert all(m == 1.0 or 1.3 <= m <= 1.8 for m in along)
    again = RoadSurface.for_cycle(
        load_cycle("tactical:4"), Realism.draw("typical", load_vehicle("lmtv"), 0.0, 9)
    )
    assert [again.at(d) for d in range(0, 8000, 50)] == along  # the road's, not the run's
    paved = RoadSurface.for_cycle(load_cycle("hhddt_transient"), realism)
    assert paved.at(1234.0) == 1.0


def test_gravel_reaches_the_plant(tmp_path, run_settings):
    settings = _settings(cycle=load_cycle("tactical:4"), duration_s=240.0)
    truth, _, _ = run_settings(tmp_path, settings, realism="typical")
    surface = np.array([s.value for s in truth["realism/surface_crr_multiplier"]])
    crr = np.array([s.value for s in truth["realism/crr_effective"]])
    assert surface.max() > 1.25
    assert crr[surface > 1.25].mean() > 1.2 * crr[surface == 1.0].mean()


def test_one_unit_driven_on_two_runs_keeps_its_losses_and_meets_other_weather():
    vehicle = load_vehicle("class8")
    first = Realism.draw("typical", vehicle, 8000.0, seed=3, unit=11)
    second = Realism.draw("typical", vehicle, 8000.0, seed=4, unit=11)
    per_run = {effect.name for effect in TABLE if effect.per_run}
    assert per_run == {"wind_mean_mps", "ac_compressor_kw"}
    for name, value in first.values.items():
        if name not in per_run:
            assert second[name] == value, name
    assert first["wind_mean_mps"] != second["wind_mean_mps"]
    # Without a unit the run's seed is the unit, as it always was.
    assert (
        Realism.draw("typical", vehicle, 8000.0, seed=11).values["torque_gain_error"]
        == first["torque_gain_error"]
    )
