"""No accelerometer (the LMTV's legacy bus, no VDC2): grade is estimated jointly with mass. From a prior
20 % off, the mass must be learned on the transient cycle and held (never null, never diverging) on the
nearly flat EPA 65 mph cruise, where nothing excites it.

Measured in the ideal world (``--realism ideal``, the oracle installation, k = 1): typical is not yet
reachable for these floors (see the report of issue 20). Figures at 600 s, prior 1.2× the truth
(hhddt_transient: +1 to +2 % final; EPA 65 mph: the prior held, the interval covering the truth).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from fume_hil.streams import read_jsonl
from tools.processes import record_afap, replay_offline
from tools.scoring import by_name

CURB_KG, PAYLOAD_KG = 7978.0, 1000.0  # the LMTV's vehicle profile, and this run's load
TRUE_KG = CURB_KG + PAYLOAD_KG
PRIOR_KG = 1.2 * TRUE_KG
MASS_FLOOR = 0.05  # transient cycle, after 600 s (measured +1.3 %)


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


def test_no_accelerometer_learns_mass_on_the_transient_cycle(tmp_path: Path) -> None:
    streams = _run(tmp_path, "hhddt_transient")
    masses = [s.value for s in streams["mass_kg"]]
    assert all(m is not None and math.isfinite(m) for m in masses)
    assert abs(masses[0] / TRUE_KG - 1) > 0.15  # it starts off...
    assert abs(masses[-1] / TRUE_KG - 1) < MASS_FLOOR  # ...and learns
    assert not any(name.startswith("mass_kg/") for name in streams)  # RLS cannot follow a grade


def test_no_accelerometer_holds_the_prior_on_a_flat_cruise(tmp_path: Path) -> None:
    streams = _run(tmp_path, "epa_65mph")
    for sample in streams["mass_kg"]:
        low, high = sample.extra["ci95"]
        assert sample.value is not None and math.isfinite(high) and low <= TRUE_KG <= high
        assert CURB_KG <= sample.value <= CURB_KG + 1.5 * 2268  # the installation's plausible range
    assert streams["mass_kg"][-1].value == pytest.approx(PRIOR_KG, rel=0.02)
