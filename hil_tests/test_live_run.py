"""Emulator and agent as two OS processes on udp_multicast, judged from the zenoh streams alone."""

from __future__ import annotations

import time

from fume_hil.streams import Sample
from tools.processes import AGENT_DRAIN_S, AGENT_READY_S, prior_mass_args, running, wait_for
from tools.rrd import entity_rows
from tools.scoring import score

CYCLE_S = 120.0


def assert_live_estimates_meet_floors(
    truth: dict[str, list[Sample]], estimates: dict[str, list[Sample]], cycle_s: float
) -> None:
    """A live run's floors, on any bus: truth at 10 Hz, mass and grade accuracy, no estimate gap over a
    second, and estimates for the whole cycle."""
    assert len(truth["speed_mps"]) >= 10 * cycle_s * 0.95, "truth must arrive at >= 10 Hz"
    result = score(truth, estimates, live=True)
    print(result.describe())
    assert abs(result.final_mass_error_pct) <= 5.0
    assert result.grade_rms_pct <= 1.0
    assert result.max_estimate_gap_s <= 1.0
    assert estimates["mass_kg"][-1].t_wall - estimates["mass_kg"][0].t_wall >= cycle_s - 10


def test_live_run_meets_accuracy_floors(bench, hub, tmp_path):
    # The prior 20 % off the truth: the floors below hold only if the agent learned the mass.
    agent_run = bench.agent_args(*prior_mass_args(bench.vehicle_id, 1500), save_to=tmp_path)
    emulator_run = bench.emulator_args(
        CYCLE_S, "--payload-kg", "1500", "--seed", "7", cycle="vecto_regional", save_to=tmp_path
    )
    with running("fume_agent.cli", agent_run, log=tmp_path / "agent.log") as agent:
        time.sleep(AGENT_READY_S)
        with running("emulator.cli", emulator_run, log=tmp_path / "emulator.log") as emulator:
            assert wait_for(emulator, CYCLE_S + 60) == 0, (tmp_path / "emulator.log").read_text()
        time.sleep(AGENT_DRAIN_S)
    agent_status = agent.returncode
    agent_log = (tmp_path / "agent.log").read_text()
    assert agent_status == 0, agent_log
    print((tmp_path / "emulator.log").read_text(), agent_log, sep="\n")

    truth = {name: hub.samples("truth", name) for name in ("mass_kg", "grade", "speed_mps")}
    estimates = {name: hub.samples("estimate", name) for name in ("mass_kg", "grade", "accel_mps2")}
    assert_live_estimates_meet_floors(truth, estimates, CYCLE_S)

    agent_rows = entity_rows(tmp_path / "agent.rrd")
    emulator_rows = entity_rows(tmp_path / "emulator.rrd")
    for entity in ("/estimate/speed_mps", "/estimate/grade", "/estimate/mass_kg"):
        assert agent_rows.get(entity, 0) >= 0.5 * CYCLE_S, (entity, agent_rows)
    for entity in ("/truth/speed_mps", "/truth/grade", "/truth/mass_kg"):
        assert emulator_rows.get(entity, 0) >= 9 * CYCLE_S, (entity, emulator_rows)
