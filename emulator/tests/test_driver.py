"""The driver on the real FumeTruck FMU: following the certification traces, shifting without hunting, and
holding the truck at a stop against the converter's creep."""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass

import numpy as np
import pytest

from bus_profiles import load_bus_profile
from emulator.cycles import DriveCycle, load_cycle
from emulator.plant import open_plant
from emulator.runner import Emulation, RunSettings
from emulator.vehicles import load_vehicle

PAYLOAD_KG = 1500.0
HUNT_WINDOW_S = 3.0


@dataclass(frozen=True)
class Drive:
    time_s: np.ndarray
    trace_mps: np.ndarray
    speed_mps: np.ndarray
    pedal: np.ndarray
    gear: np.ndarray

    def rms_error_kmh(self, mask: np.ndarray | None = None) -> float:
        error = self.trace_mps - self.speed_mps
        if mask is not None:
            error = error[mask]
        return 3.6 * float(np.sqrt(np.mean(error * error)))

    def shifts(self) -> list[tuple[float, int, int]]:
        """(time, from gear, to gear) of every gear change."""
        changed = np.flatnonzero(np.diff(self.gear))
        return [(float(self.time_s[i + 1]), int(self.gear[i]), int(self.gear[i + 1])) for i in changed]


def drive(vehicle_id: str, cycle: DriveCycle) -> Drive:
    vehicle = load_vehicle(vehicle_id)
    settings = RunSettings(vehicle, load_bus_profile(vehicle_id), cycle, PAYLOAD_KG, seed=1)
    with open_plant("builtin") as plant:
        emulation = Emulation(settings, plant)
        dt = settings.step_s
        steps = round(settings.end_s / dt)
        columns = np.empty((steps, 4))
        for step in range(steps):
            t = step * dt
            emulation._advance(t, dt)
            s = emulation.state
            # compared after the step, at the time the speed belongs to
            columns[step] = (cycle.speed_at(t + dt), s["speed_mps"], s["accel_pedal"], s["gear"])
    return Drive(dt * np.arange(1, steps + 1), *columns.T)


@functools.cache
def drive_builtin(vehicle_id: str, cycle_name: str) -> Drive:
    return drive(vehicle_id, load_cycle(cycle_name))


@pytest.mark.parametrize("vehicle_id", ["lmtv", "mrap", "class8"])
def test_follows_the_transient_cycle(vehicle_id: str) -> None:
    run = drive_builtin(vehicle_id, "hhddt_transient")
    assert run.time_s[-1] == pytest.approx(668.0, abs=0.5)  # the full cycle
    rms = run.rms_error_kmh()
    print(f"\n{vehicle_id} hhddt_transient: RMS {rms:.2f} km/h, {len(run.shifts())} shifts")
    assert rms <= 1.0


def test_follows_55_mph_where_the_engine_can() -> None:
    run = drive_builtin("lmtv", "epa_55mph")
    # Samples on the floored pedal are the engine's limit, not the driver's error.
    unsaturated = run.pedal < 0.999
    assert unsaturated.mean() > 0.9
    assert run.rms_error_kmh(unsaturated) <= 1.0


@pytest.mark.parametrize("vehicle_id", ["lmtv", "mrap", "class8"])
def test_no_gear_hunting(vehicle_id: str) -> None:
    shifts = drive_builtin(vehicle_id, "hhddt_transient").shifts()
    if vehicle_id == "lmtv":
        # 5 launches from rest and a dozen slow-downs to a crawl, up to 7th on the freeway part: ~60 shifts
        assert 40 <= len(shifts) <= 90
    for (t0, a, b), (t1, c, d) in itertools.pairwise(shifts):
        assert not (b == c and d == a and t1 - t0 < HUNT_WINDOW_S), f"{a}->{b}->{d} at {t0:.1f} s"


@pytest.mark.parametrize("vehicle_id", ["lmtv", "mrap", "class8"])
def test_stays_stopped_while_the_trace_is_at_zero(vehicle_id: str) -> None:
    run = drive_builtin(vehicle_id, "hhddt_transient")
    # from one second into each stop of the trace, once the truck has had the time to pull up
    stopped_trace = np.convolve(run.trace_mps < 0.01, np.ones(100), "full")[: run.time_s.size] >= 100
    assert stopped_trace.sum() > 1000
    assert run.speed_mps[stopped_trace].max() < 0.05


def test_holds_against_idle_creep_from_rest() -> None:
    # The LMTV's deep first gear creeps with ~30 kN at idle, twice the driver's usual stopping brake.
    time_s = np.array([0.0, 60.0])
    zeros = np.zeros(2)
    standing = DriveCycle("standing", time_s, zeros, zeros, np.array([0.0, 1.0]), zeros)
    run = drive("lmtv", standing)
    assert run.speed_mps.max() == 0.0
