"""What the force balance takes from the pipeline's estimates: the grade matched to each instant by the
time it refers to, whether it is published ahead of the instant's acceleration and speed (live, on its
own time grid) or after them; and of the mass's uncertainty, only what the tractive gain leaves."""

from __future__ import annotations

import numpy as np
import pytest

from fume_agent.decoder import Decoded
from fume_agent.estimators.road_load import RoadLoad
from fume_agent.health import HealthConfig, HealthMonitor
from fume_agent.shared_types import Estimate

GROUPS = {
    "EC1": {"EngineReferenceTorque": 1100.0, "EngineMomentOfInertia": 2.5},
    "ETC1": {"TransShiftInProcess": 0.0, "TorqueConverterLockupEngaged": 1.0},
    "EBC1": {"BrakePedalPosition": 0.0, "EBSBrakeSwitch": 0.0},
    "EEC1": {"ActualEnginePctTorque": 40.0, "ActualEnginePctTorqueFrac": 0.0, "EngineSpeed": 1500.0},
    "EEC3": {"NominalFrictionPctTorque": 5.0},
}


def _monitor() -> HealthMonitor:
    monitor = HealthMonitor(lambda *sample: None, HealthConfig(0.9, 300.0))
    monitor.road_load = RoadLoad(9000.0, 900.0, 20.0, 3.0, 0.0)
    for t in np.arange(0.0, 6.0, 0.05).tolist():
        for name, values in GROUPS.items():
            monitor.on_group(Decoded(name, 0, 0, t, values))
    return monitor


def _instant(monitor: HealthMonitor, t: float) -> None:
    monitor.on_estimate(Estimate("accel_mps2", 0.1, 5.9, t))
    monitor.on_estimate(Estimate("speed_mps", 15.0, 5.9, t))


def test_a_grade_published_ahead_on_its_own_grid_is_matched_to_each_instant_by_its_time():
    monitor = _monitor()
    for i in range(40):  # live: 0.7 s behind the newest wheel speed, a few ms off the instants' grid
        monitor.on_estimate(Estimate("grade", 0.01 + 0.001 * i, 0.0, 1.003 + 0.1 * i))
    for t in (2.0, 2.5, 3.0):
        _instant(monitor, t)
    grades = [s.grade for s in monitor.learned().force_balance.calibration_inputs]
    assert grades == pytest.approx([0.020, 0.025, 0.030], abs=1e-9)


def test_a_grade_published_after_its_instant_waits_for_it_and_a_gap_is_not_judged():
    monitor = _monitor()
    _instant(monitor, 2.0)
    _instant(monitor, 2.1)
    assert monitor.learned().force_balance.calibration_inputs == ()
    monitor.on_estimate(Estimate("grade", 0.01, 5.9, 2.0))
    monitor.on_estimate(Estimate("grade", 0.02, 5.9, 2.3))  # none for 2.1: that instant is dropped
    assert [s.t for s in monitor.learned().force_balance.calibration_inputs] == [2.0]


def test_the_tractive_gains_share_of_the_mass_interval_does_not_widen_the_blocks():
    monitor = _monitor()
    monitor.on_estimate(Estimate("mass_kg", 10_000.0, 0.0, 0.0, (8_600.0, 11_400.0)))  # ±14 % at 95 %
    monitor.on_estimate(Estimate("c1_n", 900.0, 0.0, 0.0, (800.0, 1_000.0)))
    monitor.on_estimate(Estimate("tractive_gain", 1.0, 0.0, 0.0, (0.868, 1.132)))  # ±13.2 % of it
    mass_sigma, c1_sigma = monitor._road_load_sigma()
    assert mass_sigma == pytest.approx(10_000.0 * np.sqrt(0.14**2 - 0.132**2) / 1.96, rel=1e-6)
    assert c1_sigma == pytest.approx(100.0 / 1.96)
