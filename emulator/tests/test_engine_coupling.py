"""The truck cut in two for an engine bench, joined again in one process through J1939 frames: the vehicle
around the engine (coupling 1, --engine external) and the engine on its dynamometer (coupling 2,
fume-engine), each frame built by the sender's encoders and read by the receiver's decoders with no bus
and no latency between them, drive the cycle as the whole truck does."""

import functools

import numpy as np
import pytest

from bus_profiles import load_bus_profile
from emulator.cycles import load_cycle
from emulator.engine.ecu import EngineBench, EngineBenchSettings
from emulator.engine.link import EngineLink, LinkSettings
from emulator.engine.split import engine_side, vehicle_side
from emulator.plant import open_plant
from emulator.runner import Emulation, RunSettings
from emulator.vehicles import load_vehicle
from fume_hil.j1939.override import DEFAULT_LOAD_PGN

DURATION_S = 60.0
PAYLOAD_KG = 1500.0
DT = 0.01


def _settings(bus_profile):
    vehicle = load_vehicle("lmtv")
    cycle = load_cycle("vecto_regional")
    return RunSettings(vehicle, bus_profile, cycle, PAYLOAD_KG, seed=3, duration_s=DURATION_S)


@functools.cache
def whole_truck() -> dict[str, np.ndarray]:
    settings = _settings(load_bus_profile("lmtv"))
    with open_plant("builtin") as plant:
        emulation = Emulation(settings, plant)
        rows = []
        for step in range(round(DURATION_S / DT)):
            emulation._advance(step * DT, DT)
            rows.append((emulation.state["speed_mps"], emulation.state["fuel_used_l"]))
    speed, fuel = np.array(rows).T
    return {"speed_mps": speed, "fuel_used_l": fuel}


def bench_in_one_process(absorber: str) -> dict[str, np.ndarray]:
    profile = load_bus_profile("lmtv")
    settings = _settings(vehicle_side(profile))
    vehicle = settings.vehicle
    link = EngineLink(
        LinkSettings(absorber=absorber, inertia_kgm2=vehicle.plant_parameters["engine_inertia_kgm2"])
    )
    with open_plant("builtin") as engine_plant, open_plant("builtin") as vehicle_plant:
        engine = EngineBench(
            EngineBenchSettings(address=0x00, absorber_address=0x00, load_pgn=DEFAULT_LOAD_PGN),
            engine_side(profile),
            engine_plant,
            vehicle.parameters_for(0.0),
            seed=4,
        )
        emulation = Emulation(settings, vehicle_plant, link)

        def to_vehicle(frames, t):
            for frame in frames:
                link.receive(frame.arbitration_id, frame.data, t + frame.delay_s)

        def to_engine(frames, t):
            for frame in frames:
                engine._take(frame.arbitration_id, frame.data, t)

        # Both sides claim their addresses; once the engine's claim has settled, the emulator's Request
        # for EC1 is answered by BAM, and EEC1 and the rest follow as they fall due.
        to_vehicle(engine.network.start(0.0, engine.state), 0.0)
        emulation.network.start(0.0, emulation.state)
        settle = 30
        for step in range(settle):
            to_vehicle(engine.network.tick(step * DT, engine.state), step * DT)
        request = link.request_configuration()
        to_vehicle(engine.network.receive(*request, settle * DT, engine.state), settle * DT)
        assert link.ready
        rows = []
        for step in range(round(DURATION_S / DT)):
            t = (settle + step) * DT  # bus time; the cycle's is step * DT
            link.supervise(t, t, t)
            assert link.fault is None
            to_engine(emulation.network.tick(t, emulation.state), t)
            to_engine(link.commands(t, emulation.state["engine_speed_rpm"], t), t)
            engine._advance(t, DT)
            to_vehicle(engine.network.tick(t + DT, engine.state), t + DT)
            emulation._advance(step * DT, DT)
            rows.append(
                (emulation.state["speed_mps"], emulation.state["fuel_used_l"], engine.absorber.mode.value)
            )
    speed, fuel, modes = zip(*rows, strict=True)
    return {"speed_mps": np.array(speed), "fuel_used_l": np.array(fuel), "modes": set(modes)}


@pytest.mark.parametrize("absorber", ["speed", "torque"])
def test_the_halves_drive_the_cycle_as_the_whole_truck(absorber):
    whole, halves = whole_truck(), bench_in_one_process(absorber)
    assert halves["modes"] == {absorber}  # the absorber obeyed its command throughout
    speed_rms_kmh = 3.6 * np.sqrt(np.mean((halves["speed_mps"] - whole["speed_mps"]) ** 2))
    distance = [np.sum(run["speed_mps"]) * DT for run in (whole, halves)]
    fuel = [run["fuel_used_l"][-1] for run in (whole, halves)]
    print(f"\n{absorber}: speed RMS difference {speed_rms_kmh:.3f} km/h, distance {distance}, fuel {fuel}")
    assert speed_rms_kmh <= 0.5
    assert distance[1] == pytest.approx(distance[0], rel=0.005)
    # LFE1's 0.05 L/h steps and the profile's 0.2 L/h noise, integrated at 10 Hz, against the plant's own.
    assert fuel[1] == pytest.approx(fuel[0], rel=0.02)
