"""Coolant and oil temperatures and oil pressure of the FumeTruck FMU, with the thermostat and oil-pump
faults, against the real FMU through FmuPlant."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from emulator.plant import FmuPlant
from emulator.plant.builtin.build import build_fmu
from emulator.vehicles import load_vehicle

DT = 0.1  # the FMU substeps internally; the thermal time constants are minutes


@pytest.fixture(scope="module")
def plant() -> Iterator[FmuPlant]:
    with FmuPlant(build_fmu()) as p:
        yield p


def params(name: str = "lmtv", **overrides: float) -> dict[str, float]:
    profile = load_vehicle(name)
    return {**profile.parameters_for(profile.payload_max_kg), **overrides}


def drive(plant: FmuPlant, speed_kmh: float, grade: float, seconds: float) -> list[dict[str, float]]:
    """Hold `speed_kmh` with a proportional pedal, like a driver on cruise control."""
    outs = []
    pedal = 0.0
    for _ in range(round(seconds / DT)):
        v = plant.read_dict()["speed_mps"]
        pedal = min(max(pedal + 0.02 * (speed_kmh / 3.6 - v), 0.0), 1.0)
        plant.set_inputs(pedal, 0.0, grade)
        plant.step(DT)
        outs.append(plant.read_dict())
    return outs


@pytest.mark.parametrize("name", ["lmtv", "mrap", "class8"])
def test_warm_up_from_cold(plant: FmuPlant, name: str) -> None:
    """20 min of moderate driving (60 km/h, 1 % grade) from a 20 C cold soak reaches 85-95 C."""
    plant.initialize(params(name, ambient_temp_c=20, initial_coolant_temp_c=20, initial_oil_temp_c=20))
    outs = drive(plant, 60, 0.01, 20 * 60)
    coolant = [o["coolant_temp_c"] for o in outs]
    print(f"\n{name}: coolant {coolant[3000]:.1f} C at 5 min, {coolant[-1]:.1f} C at 20 min")
    assert coolant[3000] < 80  # it takes a while: warm-up is not instantaneous
    assert 85 <= coolant[-1] <= 95
    assert outs[-1]["oil_temp_c"] > coolant[-1]  # friction heats the oil above the coolant


def steady_coolant(plant: FmuPlant, thermostat_state: float, speed_kmh: float, grade: float) -> float:
    plant.initialize(params(thermostat_state=thermostat_state))
    return drive(plant, speed_kmh, grade, 20 * 60)[-1]["coolant_temp_c"]


def test_thermostat_faults(plant: FmuPlant) -> None:
    normal = steady_coolant(plant, 0, 85, 0.0)
    stuck_open = steady_coolant(plant, 1, 85, 0.0)
    stuck_closed = steady_coolant(plant, 2, 60, 0.03)
    print(
        f"\nhighway coolant: normal {normal:.1f} C, stuck open {stuck_open:.1f} C; "
        f"stuck closed under load {stuck_closed:.1f} C"
    )
    assert 85 <= normal <= 92
    assert stuck_open <= normal - 10
    assert stuck_closed >= 105


def test_oil_pressure_follows_speed_temperature_and_pump_health(plant: FmuPlant) -> None:
    def pressure(speed_mps: float, **overrides: float) -> dict[str, float]:
        plant.initialize(params(initial_speed_mps=speed_mps, **overrides))
        return plant.read_dict()

    idle = pressure(0.0)
    assert idle["engine_speed_rpm"] == params()["idle_rpm"]
    fast = pressure(25.0)
    assert fast["engine_speed_rpm"] > 2000
    print(
        f"\noil pressure warm: {idle['oil_pressure_kpa']:.0f} kPa at idle, "
        f"{fast['oil_pressure_kpa']:.0f} kPa at {fast['engine_speed_rpm']:.0f} rpm"
    )
    assert 150 <= idle["oil_pressure_kpa"] <= 200
    assert 350 <= fast["oil_pressure_kpa"] <= 450
    cold = pressure(0.0, initial_oil_temp_c=20.0)
    assert cold["oil_pressure_kpa"] > 1.5 * idle["oil_pressure_kpa"]  # thick oil
    worn = pressure(25.0, oil_pump_health=0.5)
    assert worn["oil_pressure_kpa"] == pytest.approx(0.5 * fast["oil_pressure_kpa"])
    assert pressure(25.0, oil_pump_health=0.0)["oil_pressure_kpa"] == 0.0
