"""Frames lost: 5 % of a recording's dropped (``fume lose-frames``) and the agent's estimates still meet
issue 5's accuracy floors, its count of frames missing by schedule matches what was dropped, and its
estimates say they are degraded; a whole recording has nothing missing; a live flood's losses are
all in the agent's counters."""

from __future__ import annotations

import concurrent.futures
import json
import random
import re
import threading
import time

import can
import pytest

from fume_hil.bus import open_bus
from fume_hil.errors import InputError
from fume_hil.streams import read_jsonl
from hil_tests.test_accuracy_floors import MASS_FLOOR_PCT, PUBLISHED_GRADE_FLOOR_PCT
from tools.lose_frames import lose_frames
from tools.processes import (
    Bench,
    prior_mass_args,
    record_afap,
    replay_offline,
    running,
    stop,
    wait_for,
    wait_for_output,
)
from tools.scoring import by_name, grade_rms_pct, mass_error_at_excitation

LOSS = 0.05
RUN_S = 720  # of the hilly tactical course: ~150 s of valid excitation, 120 s needed


def test_estimates_meet_the_floors_with_5_percent_of_frames_lost(tmp_path):
    log, truth_path = tmp_path / "run.blf", tmp_path / "run.truth.jsonl"
    record_afap(
        log,
        *("--vehicle", "lmtv", "--cycle", "tactical:2", "--payload-kg", "2041", "--seed", "4"),
        *("--duration", str(RUN_S), "--truth", str(truth_path)),
    )
    lossy = tmp_path / "lossy.blf"
    read, kept = lose_frames(log, lossy, LOSS, seed=1)
    assert abs((read - kept) / read - LOSS) < 0.005
    estimates_path, health_path = tmp_path / "estimates.jsonl", tmp_path / "health.jsonl"
    prior = prior_mass_args("lmtv", 2041, 0.2)  # 20 % off: the floor holds only if the mass was learned
    outputs = ("--estimates", str(estimates_path), "--health", str(health_path))
    replay_offline(lossy, "lmtv", *outputs, *prior, timeout_s=600)
    truth, estimates = by_name(read_jsonl(truth_path)), by_name(read_jsonl(estimates_path))
    # The agent counts what is missing from each group's schedule: all of the dropped frames but the
    # frames of transport sessions and of groups still being learned, which have no schedule to miss.
    (missing,) = (s for s in read_jsonl(health_path) if s.name == "bus/frames_missing")
    print(f"frames missing by schedule {missing.value:.0f}, dropped {read - kept}")
    assert 0.9 * (read - kept) <= missing.value <= read - kept
    degraded = [e for e in estimates["mass_kg"] if e.extra.get("degraded")]
    assert len(degraded) > 0.9 * len(estimates["mass_kg"])  # 5 % missing throughout: every estimate says so
    (mass_error_pct,) = mass_error_at_excitation(truth, estimates, (120,))
    grade_pct = grade_rms_pct(truth, estimates, at="t_sim")  # what a live user of it gets (measured 0.33 %)
    print(
        f"{read - kept} of {read} frames lost: mass@120s {mass_error_pct:+.2f} %, grade RMS {grade_pct:.3f} %"
    )
    assert abs(mass_error_pct) <= MASS_FLOOR_PCT
    assert grade_pct <= PUBLISHED_GRADE_FLOOR_PCT


def test_a_whole_recording_has_nothing_missing_and_nothing_degraded(tmp_path):
    log = tmp_path / "run.blf"
    record_afap(log, "--vehicle", "lmtv", "--cycle", "tactical:2", "--duration", "300", realism="typical")
    estimates_path, health_path = tmp_path / "estimates.jsonl", tmp_path / "health.jsonl"
    replay_offline(log, "lmtv", "--estimates", str(estimates_path), "--health", str(health_path))
    health = list(read_jsonl(health_path))
    (missing,) = (s for s in health if s.name == "bus/frames_missing")
    assert missing.value == 0 and missing.extra["expected"] > 50_000
    assert not [s for s in health if s.name == "bus/degraded"]
    assert not [e for e in read_jsonl(estimates_path) if e.extra.get("degraded")]


@pytest.mark.parametrize(
    ("share", "burst", "field"), [(1.0, 1, "--share"), (-0.1, 1, "--share"), (0.05, 0, "--burst")]
)
def test_impossible_loss_is_refused(tmp_path, share, burst, field):
    with pytest.raises(InputError, match=field):
        lose_frames(tmp_path / "absent.blf", tmp_path / "out.blf", share, burst)
    assert not list(tmp_path.iterdir())


FLOOD_FPS = 1500  # random traffic at a bus-realistic rate, beside the truck's own
FLOOD_S = 20.0


def _flood(spec: str, stop: threading.Event) -> int:
    """Random extended frames on the bus at FLOOD_FPS, in batches every 10 ms, until ``stop``."""
    rng = random.Random(9)
    bus = open_bus(spec)
    sent, started = 0, time.perf_counter()
    try:
        while not stop.is_set():
            for _ in range(FLOOD_FPS // 100):
                arbitration_id = rng.getrandbits(29)
                bus.send(
                    can.Message(arbitration_id=arbitration_id, data=rng.randbytes(8), is_extended_id=True)
                )
                sent += 1
            time.sleep(max(0.0, started + sent / FLOOD_FPS - time.perf_counter()))
    finally:
        bus.shutdown()
    return sent


def test_a_live_flood_is_counted_beside_the_frames_sent(bench, tmp_path):
    health, summary = tmp_path / "health.jsonl", tmp_path / "summary.json"
    agent_log = tmp_path / "agent.log"
    agent_args = ["run", "--vehicle", "lmtv", "--bus", bench.bus, "--no-zenoh", "--health", str(health)]
    emulator_args = Bench(bench.bus, None).emulator_args(
        FLOOD_S + 5, "--quiet", "--summary-json", str(summary)
    )
    with running("fume_agent.cli", agent_args, log=agent_log) as agent:
        wait_for_output(agent_log, "listening on")
        stop_flood = threading.Event()
        with running("emulator.cli", emulator_args) as emulator:
            with concurrent.futures.ThreadPoolExecutor(1) as pool:
                flood = pool.submit(_flood, bench.bus, stop_flood)
                time.sleep(FLOOD_S)
                stop_flood.set()
                flooded = flood.result()
            assert wait_for(emulator, 60) == 0
        time.sleep(1.0)  # what is in flight is read before the agent is told to stop
        assert stop(agent) == 0
    text = agent_log.read_text()
    sent = json.loads(summary.read_text())["frames"]
    read = int(re.search(r"^frames (\d+)", text, re.M).group(1))
    (missing,) = (s for s in read_jsonl(health) if s.name == "bus/frames_missing")
    kernel_drops = missing.extra["kernel_drops"]
    lost = sent + flooded - read
    print(
        f"emulator sent {sent}, flood {flooded}, agent read {read} (lost {lost}); agent counted "
        f"{missing.value:.0f} missing by schedule of {missing.extra['expected']}, kernel drops {kernel_drops}"
    )
    assert isinstance(kernel_drops, int) and 0 <= kernel_drops <= max(lost, 0)
    # The schedule covers most of the truck's traffic, on a loaded host too (measured 83-87 %): all but
    # the groups too slow to learn in a run this short, transport sessions and Requests.
    assert missing.extra["expected"] >= 0.75 * sent
    # Whatever the agent did not read is in its counters: the kernel's, or the schedule's.
    assert missing.value + kernel_drops >= 0.9 * lost - 20
