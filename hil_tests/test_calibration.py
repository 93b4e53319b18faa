"""A calibration drive at known mass teaches the agent the tractive gain k, and a later drive of the
same truck (same ``--unit``, another cycle and seed) reads its mass with it: the real emulator's typical
world, the shipped spec-sheet installation, the prior 15 % off."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from fume_agent import checkpoint
from tools.processes import record_afap, replay_offline

TYPICAL = "typical"
UNIT = "5"


def _truth_mass(truth: Path) -> float:
    with truth.open() as file:
        for line in file:
            sample = json.loads(line)
            if sample["name"] == "mass_kg":
                return sample["value"]
    raise AssertionError(f"{truth}: no mass_kg")


def _final(estimates: Path, name: str) -> dict:
    last = None
    with estimates.open() as file:
        for line in file:
            sample = json.loads(line)
            if sample["name"] == name:
                last = sample
    assert last is not None, f"{estimates}: no {name}"
    return last


@pytest.fixture(scope="module")
def drives(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("calibration")
    files = {}
    for name, cycle, payload, seed, duration in (
        ("calibration", "hhddt_transient", "2000", "11", "700"),
        ("drive", "vecto_regional", "500", "12", "900"),
    ):
        log, truth = folder / f"{name}.blf", folder / f"{name}.truth.jsonl"
        record_afap(
            log,
            *("--vehicle", "lmtv", "--cycle", cycle, "--payload-kg", payload),
            *("--seed", seed, "--unit", UNIT, "--duration", duration, "--truth", str(truth)),
            realism=TYPICAL,
        )
        files[name], files[f"{name}_truth"] = log, truth
    files["folder"] = folder
    return files


def test_a_calibration_drive_learns_k_and_the_next_drive_weighs_with_it(drives):
    folder = drives["folder"]
    known = _truth_mass(drives["calibration_truth"])
    calibration = folder / "lmtv.calibration.json"
    replay_offline(
        drives["calibration"],
        "lmtv",
        *("--calibration-mass-kg", f"{known:.0f}", "--calibration-out", str(calibration)),
        realism=TYPICAL,
    )
    learned = json.loads(calibration.read_text())
    # The spec sheets' force is not the truck's: k is measured, well away from 1, to a few percent.
    assert learned["tractive_gain"] > 1.02 and learned["tractive_gain_sigma"] < 0.04
    assert 0.004 < learned["crr"] < 0.02

    truth = _truth_mass(drives["drive_truth"])
    prior = f"{1.15 * truth:.0f}"
    calibrated, uncalibrated = folder / "calibrated.jsonl", folder / "uncalibrated.jsonl"
    replay_offline(
        drives["drive"],
        "lmtv",
        *("--calibration", str(calibration), "--prior-mass-kg", prior, "--estimates", str(calibrated)),
        realism=TYPICAL,
    )
    replay_offline(
        drives["drive"], "lmtv", "--prior-mass-kg", prior, "--estimates", str(uncalibrated), realism=TYPICAL
    )
    with_k, without_k = _final(calibrated, "mass_kg"), _final(uncalibrated, "mass_kg")
    error = abs(with_k["value"] / truth - 1)
    print(f"calibrated {100 * error:.2f} %, uncalibrated {100 * (without_k['value'] / truth - 1):+.2f} %")
    # Measured: +3.9 % calibrated against -8.1 % uncalibrated; k moves between drives with the tyres' and
    # the driveline oil's warm-up, which one drive's calibration cannot know.
    assert error < 0.06 and error < 0.6 * abs(without_k["value"] / truth - 1)
    # Uncalibrated, k's uncertainty is in the interval, which covers the truth; calibrated it is narrower.
    low, high = without_k["ci95"]
    assert low <= truth <= high
    assert (with_k["ci95"][1] - with_k["ci95"][0]) < 0.5 * (high - low)


def test_a_checkpoint_keeps_the_calibration_in_force(drives):
    folder = drives["folder"]
    calibration = folder / "lmtv.calibration.json"
    if not calibration.exists():  # run alone: make it
        replay_offline(
            drives["calibration"],
            "lmtv",
            *("--calibration-mass-kg", f"{_truth_mass(drives['calibration_truth']):.0f}"),
            *("--calibration-out", str(calibration)),
            realism=TYPICAL,
        )
    saved = folder / "checkpoint.json"
    replay_offline(
        drives["drive"],
        "lmtv",
        *("--calibration", str(calibration), "--checkpoint", str(saved)),
        realism=TYPICAL,
    )
    kept = checkpoint.load(saved, "lmtv")
    assert kept is not None and kept.pipeline.calibration is not None
    assert kept.pipeline.calibration.tractive_gain == json.loads(calibration.read_text())["tractive_gain"]


@pytest.mark.parametrize(
    "body, field",
    [
        ("not json", "not JSON"),
        ('{"format": "fume-agent-calibration", "version": 1, "vehicle": "mrap"}', "vehicle"),
        (
            '{"format": "fume-agent-calibration", "version": 1, "vehicle": "lmtv", "tractive_gain": 7.0,'
            ' "tractive_gain_sigma": 0.01, "crr": 0.008, "crr_sigma": 0.001, "mass_kg": 9000,'
            ' "valid_excitation_s": 100}',
            "tractive_gain",
        ),
    ],
)
def test_a_bad_calibration_file_is_one_line_and_exit_2(drives, tmp_path, body, field):
    bad = tmp_path / "bad.json"
    bad.write_text(body)
    estimates = tmp_path / "e.jsonl"
    agent = [sys.executable, "-m", "fume_agent.cli", "replay", str(drives["drive"]), "--vehicle", "lmtv"]
    done = subprocess.run(
        [*agent, "--calibration", str(bad), "--estimates", str(estimates), "--no-zenoh", "--quiet"],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0] and field in lines[0], done.stderr
    assert not estimates.exists() and not list(tmp_path.glob("*.part*"))


def test_calibration_out_without_a_known_mass_is_refused(drives, tmp_path):
    agent = [sys.executable, "-m", "fume_agent.cli", "replay", str(drives["drive"]), "--vehicle", "lmtv"]
    done = subprocess.run(
        [*agent, "--calibration-out", str(tmp_path / "c.json"), "--no-zenoh", "--quiet"],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2 and "--calibration-out" in done.stderr
    assert not (tmp_path / "c.json").exists()
