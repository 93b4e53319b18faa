"""Checkpoints of what the agent has learned (``fume-agent run --checkpoint FILE``), so that an agent
killed and started again knows the vehicle's mass at once instead of learning it from scratch, and its
health monitor judges from the first block instead of learning and calibrating for a quarter of an
hour (fume_agent/health/learned.py). Version 1 files, from before the health monitor was kept, resume
the estimators alone.

The file is JSON (plain numbers, nothing executable: a checkpoint from elsewhere is data, not code),
written by a background thread under a temporary name, flushed to disk and renamed over the old one,
so a crash at any instant leaves either the previous checkpoint or the new one, never a torn file.
"""

from __future__ import annotations

import json
import os
import threading
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any, NamedTuple

from fume_agent import calibration as calibration_file
from fume_agent.estimators.mass import ParameterState
from fume_agent.estimators.offset import InclinometerOffset, OrientationCheck
from fume_agent.estimators.payload import FILTER_KINDS
from fume_agent.health import learned as health_learned
from fume_agent.health.learned import HealthLearned
from fume_agent.health.monitor import CHANNELS
from fume_agent.shared_types import LearnedState
from fume_agent.state_json import finite_array
from fume_hil.atomic import partial_path
from fume_hil.errors import InputError, OutputError, read_json

FORMAT = "fume-agent-checkpoint"
VERSION = 3  # 3: the calibration in force
READS = (1, 2, 3)
INTERVAL_S = 1.0  # of frame time, and of wall time, between checkpoints


class Checkpoint(NamedTuple):
    pipeline: LearnedState
    health: HealthLearned | None  # None: a version 1 file


def to_json(learned: LearnedState, vehicle: str, health: HealthLearned | None = None) -> dict[str, Any]:
    filters = {
        kind: {
            "theta": state.theta.tolist(),
            "covariance": state.covariance.tolist(),
            "noise_var": state.noise_var,
            "accepted": state.accepted,
            "log_likelihood": state.log_likelihood,
            "drift": drift.tolist(),
            "changes": changes,
        }
        for kind, (state, drift, changes) in learned.filters.items()
    }
    return {
        "format": FORMAT,
        "version": VERSION,
        "vehicle": vehicle,
        "joint_grade": learned.joint_grade,
        "filters": filters,
        "samples": learned.samples,
        "accepted": learned.accepted,
        "reference_torque_nm": learned.reference_torque_nm,
        "engine_inertia_kgm2": learned.engine_inertia_kgm2,
        "friction_points": learned.friction_points,
        "inclinometer": asdict(learned.inclinometer),
        "orientation": asdict(learned.orientation),
        "health": None if health is None else health_learned.to_json(health),
        "calibration": None
        if learned.calibration is None
        else calibration_file.to_json(learned.calibration, vehicle),
    }


def from_json(body: Any, vehicle: str, where: str) -> Checkpoint:
    """The learned state in a checkpoint; InputError naming ``where`` and the field when it is not one
    for this installation."""
    if not isinstance(body, dict) or body.get("format") != FORMAT:
        raise InputError(where, f"not a {FORMAT} file")
    version = body.get("version")
    if version not in READS:
        raise InputError(where, f"version {version!r}, this agent reads versions {READS[0]} to {READS[-1]}")
    if body.get("vehicle") != vehicle:
        raise InputError(where, f"vehicle: checkpoint is for {body.get('vehicle')!r}, not {vehicle!r}")
    field = "filters"
    try:
        filters = {}
        for kind, entry in body["filters"].items():
            field = f"filters.{kind}"
            if kind not in FILTER_KINDS:
                raise ValueError(f"unknown filter kind {kind!r}")
            theta = finite_array(entry["theta"], (5,))
            state = ParameterState(
                theta,
                finite_array(entry["covariance"], (5, 5)),
                float(entry["noise_var"]),
                int(entry["accepted"]),
                float(entry["log_likelihood"]),
            )
            filters[kind] = (state, finite_array(entry["drift"], (5,)), int(entry["changes"]))
        field = "filters"
        # Without an accelerometer the Kalman filter runs alone (estimators/joint_grade.py).
        if filters and set(filters) not in (set(FILTER_KINDS), {"kalman"}):
            raise ValueError(f"expected one of each of {', '.join(FILTER_KINDS)}, or kalman alone")
        field = "state"
        joint_grade = body["joint_grade"]
        if (
            joint_grade not in (True, False, None)
            or (joint_grade is None) != (not filters)
            or (joint_grade is False and set(filters) != set(FILTER_KINDS))
        ):
            raise ValueError("joint_grade and filters disagree")
        torque = body["reference_torque_nm"]
        pipeline = LearnedState(
            joint_grade=joint_grade,
            filters=filters,
            samples=int(body["samples"]),
            accepted=int(body["accepted"]),
            reference_torque_nm=None if torque is None else float(torque),
            engine_inertia_kgm2=float(body["engine_inertia_kgm2"]),
            friction_points=[(float(rpm), float(pct)) for rpm, pct in body["friction_points"]],
            inclinometer=InclinometerOffset(**body["inclinometer"]),
            orientation=OrientationCheck(**body["orientation"]),
            calibration=None
            if body.get("calibration") is None
            else calibration_file.from_json(body["calibration"], vehicle, f"{where}: calibration"),
        )
    except (KeyError, TypeError, ValueError) as err:
        raise InputError(where, f"{field}: missing or malformed ({err!s})") from None
    if version == 1 or body.get("health") is None:
        return Checkpoint(pipeline, None)
    try:
        health = health_learned.from_json(body["health"], tuple(spec.name for spec in CHANNELS))
    except ValueError as err:
        raise InputError(where, str(err)) from None
    return Checkpoint(pipeline, health)


def load(path: Path, vehicle: str) -> Checkpoint | None:
    """The checkpoint at ``path``; None when there is none yet (a first start)."""
    if not path.exists():
        return None
    return from_json(read_json(path, "checkpoint"), vehicle, str(path))


def write_atomically(path: Path, body: dict[str, Any]) -> None:
    partial = partial_path(path)  # the same temporary name as every other output
    try:
        with partial.open("w", encoding="utf-8") as file:
            json.dump(body, file, separators=(",", ":"))
            file.flush()
            os.fsync(file.fileno())
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    partial.replace(path)
    directory = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(directory)  # the rename itself must survive a power cut, not only the data
    finally:
        os.close(directory)


class CheckpointWriter:
    """Writes the newest submitted checkpoint in a thread of its own, so the live loop never waits on
    the disk; a checkpoint submitted while one is being written replaces any still waiting."""

    def __init__(self, path: Path, on_failure: Callable[[str], None] | None = None) -> None:
        """``on_failure``: told in one line, once until a write succeeds again, that one failed (a full
        disk); the last checkpoint written stays in place and the next one is tried."""
        self.path = path
        self.written = 0
        self.failure: str | None = None  # why the newest write failed; None once one succeeds
        self._on_failure = on_failure
        self._pending: dict[str, Any] | None = None
        self._wake = threading.Condition()
        self._closing = False
        self._thread = threading.Thread(target=self._run, name="checkpoint", daemon=True)
        self._thread.start()

    def submit(self, body: dict[str, Any]) -> None:
        with self._wake:
            self._pending = body
            self._wake.notify()

    def _run(self) -> None:
        while True:
            with self._wake:
                while self._pending is None and not self._closing:
                    self._wake.wait()
                body, self._pending = self._pending, None
                if body is None:
                    return
            try:
                write_atomically(self.path, body)
            except OSError as err:
                first = self.failure is None
                self.failure = f"checkpoint {OutputError.writing(self.path, err)}"
                if first and self._on_failure is not None:
                    self._on_failure(self.failure)
                continue
            self.failure = None
            self.written += 1

    def close(self) -> None:
        """Writes what is pending, then stops."""
        with self._wake:
            self._closing = True
            self._wake.notify()
        self._thread.join()
