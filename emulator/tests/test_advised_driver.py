"""The driver following fuel-economy advice, on the real FumeTruck FMU: the advised cruise speed is
reached by lifting off, never braking, and held; the advised acceleration is not exceeded."""

from __future__ import annotations

import numpy as np

from bus_profiles import load_bus_profile
from emulator.advice import apply_advice
from emulator.cycles import load_cycle
from emulator.plant import open_plant
from emulator.runner import Emulation, RunSettings
from emulator.vehicles import load_vehicle
from fume_hil.streams import Sample


def advised_drive(cycle: str, duration_s: float, advice: dict[str, float], at_s: float) -> np.ndarray:
    """(t, speed, brake pedal, fuel used, distance) every step, the advice taken at `at_s`."""
    settings = RunSettings(load_vehicle("lmtv"), load_bus_profile("lmtv"), load_cycle(cycle), 1500.0, seed=1)
    rows = []
    with open_plant("builtin") as plant:
        emulation = Emulation(settings, plant)
        dt = settings.step_s
        for step in range(round(duration_s / dt)):
            t = step * dt
            if abs(t - at_s) < dt / 2:
                for kind, value in advice.items():
                    field = {"cruise_speed": "speed_mps", "harsh_acceleration": "max_accel_mps2"}[kind]
                    taken = apply_advice(emulation.driver, Sample(kind, 5.0, t, 0.0, 0, {field: value}))
                    assert taken == (kind, value)
            emulation._advance(t, dt)
            s = emulation.state
            rows.append((t + dt, s["speed_mps"], s["brake_pedal"], s["fuel_used_l"], s["distance_m"]))
    return np.array(rows)


def test_advised_cruise_speed_is_reached_by_lifting_off_and_saves_fuel():
    cap = 22.0  # from 24.7 m/s (89 km/h)
    advised = advised_drive("epa_55mph", 60.0, {"cruise_speed": cap}, at_s=5.0)
    plain = advised_drive("epa_55mph", 60.0, {}, at_s=-1.0)
    t, speed, brake, fuel, distance = advised.T
    assert brake.max() == 0.0
    assert np.all(np.abs(speed[t > 25] - cap) < 0.3)
    per_km = fuel[-1] / distance[-1]
    assert per_km < 0.95 * plain[-1, 3] / plain[-1, 4]


def test_advised_acceleration_is_not_exceeded():
    advised = advised_drive("vecto_regional", 40.0, {"harsh_acceleration": 0.3}, at_s=0.0)
    plain = advised_drive("vecto_regional", 40.0, {}, at_s=-1.0)
    # Over 5 s, past the catching up after each shift's torque gap (the rate limits the reference).
    advised_accel = np.diff(advised[::500, 1]) / 5.0
    plain_accel = np.diff(plain[::500, 1]) / 5.0
    assert advised_accel.max() <= 0.33
    assert plain_accel.max() > 0.5
    assert advised[-1, 1] > 5.0


def test_advice_the_driver_cannot_act_on_is_ignored():
    settings = RunSettings(
        load_vehicle("lmtv"), load_bus_profile("lmtv"), load_cycle("epa_55mph"), 0.0, seed=1
    )
    with open_plant("builtin") as plant:
        driver = Emulation(settings, plant).driver
        for sample in (
            Sample("idle", 100.0, 0.0, 0.0, 0, {"shutdown_after_s": 60.0}),
            Sample("cruise_speed", 5.0, 0.0, 0.0, 0, {"speed_mps": "fast"}),
            Sample("cruise_speed", 5.0, 0.0, 0.0, 0, {}),
        ):
            assert apply_advice(driver, sample) is None
        assert not driver.advised


def test_following_advice_on_an_open_session_is_warned_of(capsys):
    """The default zenoh session is open (issue 21): a run that acts on advice from it says so, once."""
    from emulator.cli import main
    from emulator.commands.run import OPEN_ADVICE_WARNING
    from tools.processes import free_tcp_port

    args = ["run", "--follow-advice", "--bus", "virtual:open-advice", "--duration", "0.2", "--quiet"]
    listen, nobody = free_tcp_port(), free_tcp_port()
    args += ["--zenoh-listen", f"tcp/127.0.0.1:{listen}", "--zenoh-connect", f"tcp/127.0.0.1:{nobody}"]
    assert main(args) == 0
    assert capsys.readouterr().err.splitlines().count(OPEN_ADVICE_WARNING) == 1
