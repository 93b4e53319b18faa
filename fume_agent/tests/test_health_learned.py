"""What the health monitor learned survives a checkpoint: each model answers as before, each channel
judges from its first block after the restart, and a bad health section names its part."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from fume_agent import checkpoint
from fume_agent.estimators.road_load import RoadLoad
from fume_agent.health import HealthConfig, HealthMonitor
from fume_agent.health import learned as health_learned
from fume_agent.health.force_balance import ForceSample
from fume_agent.health.fuel import BIN_SAMPLES, FuelMap
from fume_agent.health.learned import ForceBalanceReference, HealthLearned
from fume_agent.health.monitor import CHANNELS
from fume_agent.health.thermal import OIL_FIT_SAMPLES, OilPressureLaw
from fume_agent.signals import SpeedMap
from fume_agent.tests.test_checkpoint import _learned as pipeline_learned
from fume_hil.errors import InputError

NAMES = tuple(spec.name for spec in CHANNELS)
CONFIG = HealthConfig(0.9, 300.0, 96.0, 82.0)


def _round_trip(learned: HealthLearned) -> HealthLearned:
    return health_learned.from_json(json.loads(json.dumps(health_learned.to_json(learned))), NAMES)


def _taught_monitor(rng: np.random.Generator) -> HealthMonitor:
    """A monitor whose models and channels have learned from synthetic healthy operation."""
    monitor = HealthMonitor(lambda *sample: None, CONFIG)
    for rpm in rng.uniform(700, 2200, 400):
        monitor.friction_map.add(float(rpm), round(4.0 + 0.002 * rpm))
    for _ in range(3000):
        rpm, work = rng.uniform(800, 2100), rng.uniform(10, 90)
        monitor.fuel_map.learn(rpm, work, 2.0 + 0.0004 * rpm * work * (1 + 0.01 * rng.standard_normal()))
    monitor.fuel_map.fit()
    for rpm, work in rng.uniform((800, 10), (2100, 90), (BIN_SAMPLES * 3, 2)):
        monitor.fuel_map.residual_pct(rpm, work, 2.0 + 0.0004 * rpm * work)  # bins learn their factors
    for _ in range(OIL_FIT_SAMPLES):
        rpm, oil = rng.uniform(700, 2200), rng.uniform(80, 105)
        monitor.oil_law.learn(rpm, oil, 400 * (rpm / 2200) ** 0.8 * math.exp(-0.2 * (oil - 90) / 10))
    for name, channel in monitor.channels.items():
        for t in np.arange(0.0, channel.spec.block_s * (channel.spec.calibration_blocks + 3), 0.5):
            channel.add(float(t), 0.1 * rng.standard_normal() + (90.0 if "coolant" in name else 0.0), 0.5)
    load = RoadLoad(9100.0, 900.0, 20.0, 3.0, 0.01)
    monitor.resume(
        HealthLearned(
            1100.0,
            2.5,
            monitor.friction_map,
            monitor.fuel_map,
            monitor.oil_law,
            ForceBalanceReference(
                load,
                ((300.0, load, np.array([150.0, 200.0])),),
                (ForceSample(1.0, 0.2, 15.0, 0.01, 40.0, 1500.0, 1100.0, 2.5, 0.01),),
                250.0,
                0.0,
                0.0,
            ),
            {name: channel.learned() for name, channel in monitor.channels.items()},
        )
    )
    return monitor


def test_every_model_answers_the_same_after_a_round_trip():
    rng = np.random.default_rng(3)
    monitor = _taught_monitor(rng)
    restored = HealthMonitor(lambda *sample: None, CONFIG)
    restored.resume(_round_trip(monitor.learned()))
    for rpm in (650.0, 1000.0, 1733.0, 2400.0):
        assert restored.friction_map.at(rpm) == monitor.friction_map.at(rpm)
    for rpm, work in ((900.0, 20.0), (1500.0, 55.0), (2000.0, 85.0)):
        fuel = 2.0 + 0.0004 * rpm * work * 1.05
        assert restored.fuel_map.residual_pct(rpm, work, fuel) == monitor.fuel_map.residual_pct(
            rpm, work, fuel
        )
    assert restored.oil_law.residual_pct(1500.0, 95.0, 250.0) == monitor.oil_law.residual_pct(
        1500.0, 95.0, 250.0
    )
    assert restored.road_load == monitor.road_load
    for name, channel in monitor.channels.items():
        again = restored.channels[name]
        assert (again.mean, again.sigma, again.raised, again.blocks) == (
            channel.mean,
            channel.sigma,
            channel.raised,
            channel.blocks,
        )
        assert not again.calibrating


def test_a_resumed_channel_judges_from_its_first_block_with_a_fresh_cusum():
    rng = np.random.default_rng(4)
    monitor = _taught_monitor(rng)
    emitted: list = []
    restored = HealthMonitor(lambda *sample: emitted.append(sample), CONFIG)
    restored.resume(_round_trip(monitor.learned()))
    channel = restored.channels["oil_pressure"]
    assert channel.quiet
    for t in np.arange(0.0, channel.spec.block_s, 0.5):
        channel.add(float(t), -10.0, 0.5)  # a worn pump's shortfall, in the first block after the restart
    (block,) = [sample for sample in emitted if sample[0] == "residual/oil_pressure"]
    assert block[1] == pytest.approx((10.0 + channel.mean) / channel.sigma, rel=1e-9)
    assert not [sample for sample in emitted if sample[0] == "calibration/oil_pressure"]


def test_a_channel_still_calibrating_keeps_its_blocks_so_far():
    monitor = HealthMonitor(lambda *sample: None, CONFIG)
    channel = monitor.channels["fuel_efficiency"]
    for t in np.arange(0.0, channel.spec.block_s * 5, 0.1):
        channel.add(float(t), 0.5, 0.1)
    calibration = _round_trip(monitor.learned()).channels["fuel_efficiency"]
    assert calibration.mean is None and len(calibration.blocks) == 5


def test_checkpoint_carries_the_health_monitor_and_still_reads_version_1(tmp_path):
    rng = np.random.default_rng(5)
    learned = _taught_monitor(rng).learned()
    path = tmp_path / "agent.checkpoint.json"
    checkpoint.write_atomically(path, checkpoint.to_json(pipeline_learned(), "lmtv", learned))
    loaded = checkpoint.load(path, "lmtv")
    assert loaded.health is not None
    assert loaded.health.channels["force_balance"].sigma == learned.channels["force_balance"].sigma
    old = checkpoint.to_json(pipeline_learned(), "lmtv")
    old["version"] = 1
    del old["health"]
    path.write_text(json.dumps(old))
    assert checkpoint.load(path, "lmtv").health is None


def _corrupt(body: dict, how: str) -> None:
    health = body["health"]
    if how == "sigma":
        health["channels"]["force_balance"]["sigma"] = -1.0
    elif how == "channel":
        del health["channels"]["coolant_low"]
    elif how == "fuel":
        health["fuel_map"]["normal"] = [[1.0]]
    elif how == "load":
        health["force_balance"]["road_load"][0] = math.nan
    elif how == "inputs":
        health["force_balance"]["calibration_inputs"][0] = [1.0, 2.0]


@pytest.mark.parametrize(
    ("how", "message"),
    [
        ("sigma", "health.channels.force_balance: missing or malformed (mean and a positive sigma"),
        ("channel", "health.channels: missing or malformed (expected one of each of engine_friction"),
        ("fuel", "health.fuel_map: missing or malformed (expected (7, 7) finite numbers)"),
        ("load", "health.force_balance: missing or malformed (expected (5,) finite numbers)"),
        ("inputs", "health.force_balance: missing or malformed"),
    ],
)
def test_bad_health_section_names_file_and_part(tmp_path, how, message):
    body = checkpoint.to_json(pipeline_learned(), "lmtv", _taught_monitor(np.random.default_rng(6)).learned())
    _corrupt(body, how)
    path = tmp_path / "agent.checkpoint.json"
    path.write_text(json.dumps(body))
    with pytest.raises(InputError) as err:
        checkpoint.load(path, "lmtv")
    assert str(err.value).startswith(str(path)) and message in str(err.value)


def test_an_empty_map_and_an_unfitted_law_round_trip():
    assert SpeedMap.from_json(SpeedMap().to_json()).at(1200.0) == 0.0
    assert not FuelMap.from_json(FuelMap().to_json()).fitted
    assert not OilPressureLaw.from_json(OilPressureLaw().to_json()).fitted
