"""The zenoh hub restarted mid-run: the emulator's session connects again, its streams resume, and every
sample lost meanwhile is counted by sequence number (checked against the emulator's own truth file)."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

import zenoh

from fume_hil.streams import SequenceGaps, StreamCollector, read_jsonl, zenoh_config
from tools.processes import running, wait_for

RUN_S = 16.0
DOWN_S = 2.0


def _wait(condition, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.1)


@contextmanager
def _hub(bench, gaps: SequenceGaps, heard: list[tuple[str, int]]) -> Iterator[StreamCollector]:
    """One life of the hub: a session listening on the bench endpoint; what it heard goes into ``heard``."""
    session = zenoh.open(zenoh_config(listen=[bench.zenoh_endpoint]))
    collector = StreamCollector(session, bench.vehicle_id, gaps=gaps)
    try:
        yield collector
    finally:
        collector.close()
        session.close()
        heard += [(n, s.seq) for n in collector.names("truth") for s in collector.samples("truth", n)]


def test_streams_resume_after_a_hub_restart_and_every_gap_is_counted(bench, tmp_path):
    gaps = SequenceGaps()
    heard: list[tuple[str, int]] = []  # (name, seq) of every truth sample either life of the hub received
    emulator_run = bench.emulator_args(RUN_S, "--quiet", "--truth", str(tmp_path / "truth.jsonl"))
    with running("emulator.cli", emulator_run, log=tmp_path / "emulator.log") as emulator:
        with _hub(bench, gaps, heard) as hub:
            _wait(lambda: len(hub.samples("truth", "speed_mps")) >= 30, 60, "truth")
        went_down = time.time()
        time.sleep(DOWN_S)
        with _hub(bench, gaps, heard):
            assert wait_for(emulator, RUN_S + 60) == 0, (tmp_path / "emulator.log").read_text()
            time.sleep(0.5)
    published = read_jsonl(tmp_path / "truth.jsonl")
    report = gaps.report()
    print(report)
    received = set(heard)
    last_heard = {name: max(seq for n, seq in heard if n == name) for name, _ in heard}
    for name in sorted(last_heard):
        # Lost: what the emulator published and no session received, before that stream's last sample
        # (a sample lost after it has nothing behind it to reveal the gap).
        lost = [
            s.seq
            for s in published
            if s.name == name and s.seq < last_heard[name] and (name, s.seq) not in received
        ]
        assert gaps.missing[f"{bench.vehicle_id}/truth/{name}"] == len(lost), name
    speed_lost = gaps.missing[f"{bench.vehicle_id}/truth/speed_mps"]
    assert 10 * DOWN_S * 0.8 <= speed_lost <= 10 * (DOWN_S + 3.0), report  # truth runs at 10 Hz
    resumed = [s for s in published if s.name == "speed_mps" and s.t_wall > went_down + DOWN_S + 3.0]
    assert resumed and all(("speed_mps", s.seq) in received for s in resumed[:-5]), "streams resumed"
    assert report["sequence_restarts"] == 0
