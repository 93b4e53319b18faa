"""Checkpoints: what the pipeline learned survives a round trip through the file; the file is replaced
whole or not at all; a bad one gets one line naming the file and field."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from fume_agent import checkpoint
from fume_agent.decoder import Decoded
from fume_agent.estimators.mass import DEFAULT_DRIFT, parameter_prior, physical
from fume_agent.estimators.offset import InclinometerOffset, OrientationCheck
from fume_agent.pipeline import Pipeline
from fume_agent.shared_types import LearnedState
from fume_hil.errors import InputError


def _learned() -> LearnedState:
    state = parameter_prior(prior_mass_kg=11_000.0)
    return LearnedState(
        joint_grade=False,
        filters={"kalman": (state, DEFAULT_DRIFT, 1), "rls": (parameter_prior(12_000.0), DEFAULT_DRIFT, 0)},
        samples=5000,
        accepted=1200,
        reference_torque_nm=1100.0,
        engine_inertia_kgm2=2.5,
        friction_points=[(800.0, 6.0), (1500.0, 9.0)],
        inclinometer=InclinometerOffset(0.05, 123.0, 30.0),
        orientation=OrientationCheck(10.0, 11.0, 40),
    )


def test_round_trip_resumes_the_same_filters(tmp_path):
    path = tmp_path / "agent.checkpoint.json"
    checkpoint.write_atomically(path, checkpoint.to_json(_learned(), "lmtv"))
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary file left
    loaded = checkpoint.load(path, "lmtv")
    assert loaded.health is None  # none was given
    pipeline = Pipeline(lambda estimate: None)
    pipeline.resume(loaded.pipeline)
    again = pipeline.learned()
    assert again.accepted == 1200 and again.joint_grade is False
    assert again.filters["kalman"][2] == 1
    assert physical(again.filters["kalman"][0]).mass_kg == pytest.approx(11_000.0)
    np.testing.assert_array_equal(again.filters["rls"][0].covariance, _learned().filters["rls"][0].covariance)
    assert again.friction_points == [(800.0, 6.0), (1500.0, 9.0)]
    assert again.inclinometer == InclinometerOffset(0.05, 123.0, 30.0)


def test_resumed_mass_is_published_at_the_first_frame():
    published = []
    pipeline = Pipeline(published.append)
    pipeline.resume(_learned())
    pipeline.on_group(Decoded("AMB", 0xFEF5, 0x17, 42.0, {}))
    mass = [estimate for estimate in published if estimate.name == "mass_kg"]
    assert len(mass) == 1 and mass[0].value == pytest.approx(11_000.0) and mass[0].t_sim == 42.0


def test_a_failed_write_leaves_the_previous_checkpoint(tmp_path):
    path = tmp_path / "agent.checkpoint.json"
    checkpoint.write_atomically(path, checkpoint.to_json(_learned(), "lmtv"))
    before = path.read_bytes()
    with pytest.raises(TypeError):
        checkpoint.write_atomically(path, {"not serialisable": object()})
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == [path.name]


def test_no_file_yet_is_a_first_start(tmp_path):
    assert checkpoint.load(tmp_path / "absent.json", "lmtv") is None


def _corrupt(body: dict, how: str) -> dict:
    if how == "vehicle":
        body["vehicle"] = "class8"
    elif how == "nan":
        body["filters"]["kalman"]["theta"][0] = math.nan
    elif how == "shape":
        body["filters"]["rls"]["covariance"] = [[1.0]]
    elif how == "missing":
        del body["accepted"]
    elif how == "one filter":
        del body["filters"]["rls"]
    elif how == "version":
        body["version"] = 99
    return body


@pytest.mark.parametrize(
    ("how", "message"),
    [
        ("vehicle", "vehicle: checkpoint is for 'class8', not 'lmtv'"),
        ("nan", "filters.kalman: missing or malformed"),
        ("shape", "filters.rls: missing or malformed"),
        ("missing", "state: missing or malformed ('accepted')"),
        ("one filter", "state: missing or malformed (joint_grade and filters disagree)"),
        ("version", "version 99"),
    ],
)
def test_bad_checkpoint_names_file_and_field(tmp_path, how, message):
    path = tmp_path / "agent.checkpoint.json"
    path.write_text(json.dumps(_corrupt(checkpoint.to_json(_learned(), "lmtv"), how)))
    with pytest.raises(InputError) as err:
        checkpoint.load(path, "lmtv")
    assert str(err.value).startswith(str(path)) and message in str(err.value)


def test_truncated_checkpoint_is_not_json(tmp_path):
    path = tmp_path / "agent.checkpoint.json"
    path.write_text(json.dumps(checkpoint.to_json(_learned(), "lmtv"))[:100])
    with pytest.raises(InputError, match="not JSON"):
        checkpoint.load(path, "lmtv")


def test_a_truck_without_an_accelerometer_resumes_its_kalman_filter_alone(tmp_path):
    state = parameter_prior(prior_mass_kg=25_000.0, joint_grade=True)
    joint = replace(_learned(), joint_grade=True, filters={"kalman": (state, DEFAULT_DRIFT, 0)})
    path = tmp_path / "class8.json"
    checkpoint.write_atomically(path, checkpoint.to_json(joint, "class8"))
    resumed = checkpoint.load(path, "class8")
    assert resumed is not None and set(resumed.pipeline.filters) == {"kalman"}
    # With an accelerometer both filters run: one alone is a damaged file.
    checkpoint.write_atomically(path, checkpoint.to_json(replace(joint, joint_grade=False), "class8"))
    with pytest.raises(InputError, match="joint_grade and filters disagree"):
        checkpoint.load(path, "class8")
