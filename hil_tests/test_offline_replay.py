"""An as-fast-as-possible recording, replayed through the agent: same floors, deterministic for a seed."""

from __future__ import annotations

import subprocess
import sys

from fume_hil.streams import read_jsonl
from tools.ideal_world import IDEAL, agent_installation_args
from tools.processes import prior_mass_args, record_afap
from tools.scoring import by_name, score

PAYLOAD_KG = 1500


def _run(module: str, *args: str) -> subprocess.CompletedProcess:
    result = subprocess.run(
        [sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=600
    )
    assert result.returncode == 0, result.stderr
    return result


def _record(tmp_path, name: str, seed: int = 7):
    log, truth = tmp_path / f"{name}.blf", tmp_path / f"{name}.truth.jsonl"
    route = ("--route", "epa_55mph", "--route-start-m", "1000")
    record_afap(
        log,
        "--vehicle",
        "lmtv",
        "--cycle",
        "hhddt_transient",
        *route,
        "--payload-kg",
        str(PAYLOAD_KG),
        "--seed",
        str(seed),
        "--truth",
        str(truth),
    )
    return log, truth


def _replay(log, estimates):
    # Recorded in the ideal world: the agent knows the truck as the floors were set (tools/ideal_world.py).
    outputs = ("--estimates", str(estimates), "--no-zenoh")
    installation = (*agent_installation_args("lmtv", IDEAL), *prior_mass_args("lmtv", PAYLOAD_KG, -0.2))
    return _run("fume_agent.cli", "replay", str(log), *installation, *outputs)


def test_offline_replay_meets_floors_and_is_deterministic(tmp_path):
    log, truth_path = _record(tmp_path, "run")
    replay = _replay(log, tmp_path / "estimates.jsonl")
    print(replay.stderr)
    truth = by_name(read_jsonl(truth_path))
    estimates = by_name(read_jsonl(tmp_path / "estimates.jsonl"))
    assert truth["speed_mps"][0].t_sim == 0.0
    result = score(truth, estimates, live=False)
    print(result.describe())
    assert abs(result.final_mass_error_pct) <= 5.0
    assert result.grade_rms_pct <= 1.0

    # The same seed gives the same bus log, and the same log the same estimates.
    log_again, _ = _record(tmp_path, "again")
    assert log_again.read_bytes() == log.read_bytes() or _frames(log_again) == _frames(log)
    _replay(log, tmp_path / "estimates-again.jsonl")
    assert _values(tmp_path / "estimates-again.jsonl") == _values(tmp_path / "estimates.jsonl")


def _frames(path):
    import can

    return [(m.timestamp, m.arbitration_id, bytes(m.data)) for m in can.LogReader(str(path))]


def _values(path):
    return [(s.name, s.value, s.t_sim, s.extra.get("t_ref")) for s in read_jsonl(path)]
