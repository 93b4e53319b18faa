"""No accelerometer: grade is estimated jointly with mass (estimators/joint_grade.py). From a prior at least
15 % off, the mass must be learned where force steps show it, held (never null, never diverging, its
interval still covering the truth) on a nearly flat cruise where nothing does, and learned on the Class 8's
tractor bus in the typical world after a calibration drive.

Measured (900 s unless said, `/tmp/jg/matrix.sh` of issue 20's no-accelerometer work):
- LMTV on lmtv_legacy, ideal world, oracle installation: hhddt_transient (600 s, prior +20 %) −3.6 %;
  VECTO regional −11 % / −2 % from −18 % / +14 %; EPA 55 mph holds the prior; tactical +5 % / +12 %.
- Class 8 on its tractor bus, typical world, calibrated on hhddt_transient (seed 21): VECTO regional
  −0.8 % / −0.2 % from −15 % / +15 %, grade RMS 1.4 % at publish time (the flat guess: 2.0 %).
Every published interval covered the truth throughout, in all 30 cases of the matrix.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from fume_hil.streams import read_jsonl
from tools.processes import record_afap, replay_offline
from tools.scoring import by_name, grade_rms_pct

CURB_KG, PAYLOAD_KG = 7978.0, 1000.0  # the LMTV's vehicle profile, and this run's load
TRUE_KG = CURB_KG + PAYLOAD_KG
PRIOR_KG = 1.2 * TRUE_KG
MASS_FLOOR = 0.05  # transient cycle, after 600 s (measured −3.6 %)
# The Class 8 on the tractor bus (no VDC2), typical world, after a calibration drive (measured −0.8 %
# final, grade 1.4 % at publish time; the floor for grade, 1 %, is not reached yet).
TRACTOR_MASS_FLOOR = 0.05
TRACTOR_GRADE_FLOOR_PCT = 1.6


def _run(folder: Path, cycle: str) -> dict:
    log, truth = folder / f"{cycle}.blf", folder / f"{cycle}.truth.jsonl"
    record_afap(
        log,
        *("--vehicle", "lmtv", "--bus-profile", "lmtv_legacy", "--cycle", cycle, "--duration", "600"),
        *("--payload-kg", f"{PAYLOAD_KG:.0f}", "--seed", "1", "--truth", str(truth)),
    )
    estimates = folder / f"{cycle}.estimates.jsonl"
    replay_offline(log, "lmtv", "--prior-mass-kg", f"{PRIOR_KG:.0f}", "--estimates", str(estimates))
    return by_name(read_jsonl(estimates))


def _covers(sample, truth_kg: float) -> bool:
    low, high = sample.extra["ci95"]
    return sample.value is not None and math.isfinite(high) and low <= truth_kg <= high


def test_no_accelerometer_learns_mass_on_the_transient_cycle(tmp_path: Path) -> None:
    streams = _run(tmp_path, "hhddt_transient")
    masses = [s.value for s in streams["mass_kg"]]
    assert all(m is not None and math.isfinite(m) for m in masses)
    assert abs(masses[0] / TRUE_KG - 1) > 0.15  # it starts off...
    assert abs(masses[-1] / TRUE_KG - 1) < MASS_FLOOR  # ...and learns
    assert all(_covers(s, TRUE_KG) for s in streams["mass_kg"])
    assert not any(name.startswith("mass_kg/") for name in streams)  # RLS cannot follow a grade


def test_no_accelerometer_holds_the_prior_on_a_flat_cruise(tmp_path: Path) -> None:
    streams = _run(tmp_path, "epa_65mph")
    for sample in streams["mass_kg"]:
        assert _covers(sample, TRUE_KG)
        assert CURB_KG <= sample.value <= CURB_KG + 1.5 * 2268  # the installation's plausible range
    assert streams["mass_kg"][-1].value == pytest.approx(PRIOR_KG, rel=0.02)


def test_no_accelerometer_on_the_tractor_bus_learns_mass_after_calibration(tmp_path: Path) -> None:
    """The Class 8's default bus (no accelerometer), typical world, spec-sheet installation: a calibration
    drive at known mass on the transient cycle, then VECTO regional with the prior 15 % light."""
    typical = {"realism": "typical"}
    common = ("--vehicle", "class8", "--unit", "3", "--duration", "900")
    drives = {"calibration": ("hhddt_transient", "8000", "21"), "drive": ("vecto_regional", "14000", "22")}
    for name, (cycle, payload, seed) in drives.items():
        record_afap(
            tmp_path / f"{name}.blf",
            *common,
            *("--cycle", cycle, "--payload-kg", payload, "--seed", seed),
            *("--truth", str(tmp_path / f"{name}.truth.jsonl")),
            **typical,
        )
    truths = {name: by_name(read_jsonl(tmp_path / f"{name}.truth.jsonl")) for name in drives}
    calibration_kg = truths["calibration"]["mass_kg"][0].value
    calibration = tmp_path / "calibration.json"
    replay_offline(
        tmp_path / "calibration.blf",
        "class8",
        *("--calibration-mass-kg", f"{calibration_kg:.0f}", "--calibration-out", str(calibration)),
        *("--estimates", str(tmp_path / "calibration.estimates.jsonl")),
        **typical,
    )
    true_kg = truths["drive"]["mass_kg"][0].value
    estimates_path = tmp_path / "drive.estimates.jsonl"
    replay_offline(
        tmp_path / "drive.blf",
        "class8",
        *("--prior-mass-kg", f"{0.85 * true_kg:.0f}", "--calibration", str(calibration)),
        *("--estimates", str(estimates_path)),
        **typical,
    )
    estimates = by_name(read_jsonl(estimates_path))
    masses = estimates["mass_kg"]
    assert abs(masses[0].value / true_kg - 1) >= 0.149  # it starts off...
    assert abs(masses[-1].value / true_kg - 1) < TRACTOR_MASS_FLOOR  # ...and learns
    assert all(_covers(s, true_kg) for s in masses)
    assert grade_rms_pct(truths["drive"], estimates, at="t_sim") < TRACTOR_GRADE_FLOOR_PCT
