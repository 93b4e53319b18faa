"""fume-engine's engine on its emulated dynamometer, stepped in-process: what it obeys and how it lets go."""

import pytest

from bus_profiles import load_bus_profile
from emulator.engine.absorber import AbsorberMode
from emulator.engine.ecu import EngineBench, EngineBenchSettings
from emulator.engine.split import CAB, engine_side
from emulator.plant import open_plant
from emulator.vehicles import load_vehicle
from fume_hil.j1939.ids import frame_id
from fume_hil.j1939.override import DEFAULT_LOAD_PGN, PGN_TSC1, OverrideMode, Tsc1, encode_tsc1

DT = 0.01
PGN_EEC2 = 0xF003
BENCH_SA = 0x27


@pytest.fixture
def bench():
    with open_plant("builtin") as plant:
        settings = EngineBenchSettings(0x00, 0x00, DEFAULT_LOAD_PGN, command_latency_s=0.0)
        yield EngineBench(
            settings, engine_side(load_bus_profile("lmtv")), plant, load_vehicle("lmtv").parameters_for(0), 1
        )


def _pedal(pedal: float) -> tuple[int, bytes]:
    return frame_id(PGN_EEC2, CAB.address, 3), bytes(
        [0xFF, round(pedal / 0.004), 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF]
    )


def _tsc1(mode: OverrideMode, speed=None, torque=None, counter=0) -> tuple[int, bytes]:
    return frame_id(PGN_TSC1, BENCH_SA, 3, 0x00), encode_tsc1(Tsc1(mode, speed, torque, counter))


def _run(bench, seconds: float, *frames: tuple[int, bytes], start: float = 0.0) -> float:
    """Step ``seconds`` from ``start``, the frames arriving every step; returns the end time."""
    t = start
    for _ in range(round(seconds / DT)):
        for arbitration_id, data in frames:
            bench._take(arbitration_id, data, t)
        bench._advance(t, DT)
        t += DT
    return t


def test_the_absorber_holds_the_speed_tsc1_asks_for_against_the_pedal(bench):
    t = _run(bench, 2.0, _pedal(0.6), _tsc1(OverrideMode.SPEED, speed=1500.0))
    state = bench.state
    assert state["engine_speed_rpm"] == pytest.approx(1500.0, abs=5.0)
    assert bench.absorber.mode is AbsorberMode.SPEED
    # The engine makes the pedal's torque; the absorber takes it all at a steady speed.
    assert state["engine_torque_nm"] > 300.0
    assert bench.absorber.torque_nm == pytest.approx(state["engine_torque_nm"], rel=0.05)
    assert state["fuel_rate_lph"] > 10.0
    # Released: the absorber's torque ramps off and, with the pedal up, the engine falls back to idle.
    t = _run(bench, 3.0, _pedal(0.0), _tsc1(OverrideMode.DISABLED), start=t)
    assert bench.absorber.mode is AbsorberMode.RELEASED and bench.absorber.torque_nm == 0.0
    assert state["engine_speed_rpm"] == pytest.approx(state["idle_rpm"], abs=30.0)


def test_silent_commands_release_the_absorber_and_drop_the_pedal(bench):
    t = _run(bench, 1.0, _pedal(0.5), _tsc1(OverrideMode.SPEED, speed=1300.0))
    assert bench.absorber.mode is AbsorberMode.SPEED
    t = _run(bench, 0.09, start=t)
    assert bench.absorber.mode is AbsorberMode.SPEED  # within the 100 ms the dyno allows
    t = _run(bench, 0.05, start=t)
    assert bench.absorber.mode is AbsorberMode.RELEASED
    # The pedal's last value holds 300 ms, so the unloaded engine runs up to its governor before the
    # pedal drops; friction alone brings it back down.
    _run(bench, 6.0, start=t)
    assert bench.state["accel_pedal"] == 0.0
    assert bench.state["engine_speed_rpm"] == pytest.approx(bench.state["idle_rpm"], abs=30.0)


def test_tsc1_torque_control_to_the_engine_sets_its_net_torque(bench):
    reference = bench.state["ref_torque_nm"]
    _run(
        bench,
        2.0,
        _pedal(0.1),
        _tsc1(OverrideMode.SPEED, speed=1400.0),
        _tsc1(OverrideMode.TORQUE, torque=40.0),
    )
    # The last TSC1 to the engine's address wins there: torque control at 40 % net, whatever the pedal.
    assert bench.state["engine_torque_nm"] == pytest.approx(0.40 * reference, rel=0.05)


def test_injected_command_latency_delays_what_the_absorber_obeys():
    with open_plant("builtin") as plant:
        settings = EngineBenchSettings(0x00, 0x00, DEFAULT_LOAD_PGN, command_latency_s=0.05)
        bench = EngineBench(
            settings, engine_side(load_bus_profile("lmtv")), plant, load_vehicle("lmtv").parameters_for(0), 1
        )
        bench._pending.append((0.05, *_tsc1(OverrideMode.SPEED, speed=1200.0)))
        seen = []
        for step in range(10):
            t = step * DT
            while bench._pending and bench._pending[0][0] <= t + 1e-9:
                _, arbitration_id, data = bench._pending.popleft()
                bench._take(arbitration_id, data, t)
            seen.append(bench._advance(t, DT))
        assert seen[:5] == [AbsorberMode.RELEASED] * 5 and seen[5:] == [AbsorberMode.SPEED] * 5
