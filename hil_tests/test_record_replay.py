"""``fume record`` of a live emulator run, then ``fume replay`` of that recording onto another bus under a
second recorder: every frame, in order, and the streams and metadata beside them."""

from __future__ import annotations

import json
import subprocess
import sys
import time

from fume_agent.bus_input import recorded_frames
from fume_hil.streams import read_jsonl
from tools.processes import Bench, running, stop, wait_for, wait_for_output

RUN_S = 8.0


def _frames(log) -> list[tuple[int, bytes]]:
    return [(frame.arbitration_id, bytes(frame.data)) for frame in recorded_frames(log)]


def _recorder(bench: Bench, folder, *extra: str) -> list[str]:
    return ["record", "--out", str(folder), "--bus", bench.bus, "--vehicle-id", bench.vehicle_id, *extra]


def test_record_a_live_run_then_replay_it_frame_for_frame(bench, tmp_path):
    first, second = tmp_path / "first", tmp_path / "second"
    # The recorder listens on the zenoh endpoint the emulator connects to, as the hub would (and names it
    # as its connect endpoint too, so it dials nothing else, such as the default 7447).
    recorder_args = _recorder(bench, first, "--zenoh-listen", bench.zenoh_endpoint, "--zenoh-connect")
    recorder_args.append(bench.zenoh_endpoint)
    with running("tools.cli", recorder_args, log=tmp_path / "record.log") as recorder:
        wait_for_output(tmp_path / "record.log", "(SIGINT to stop)")
        emulator_run = bench.emulator_args(RUN_S, "--seed", "11", "--quiet")
        with running("emulator.cli", emulator_run, log=tmp_path / "emulator.log") as emulator:
            assert wait_for(emulator, RUN_S + 60) == 0, (tmp_path / "emulator.log").read_text()
        time.sleep(0.5)
        assert stop(recorder) == 0, (tmp_path / "record.log").read_text()
    metadata = json.loads((first / "metadata.json").read_text())
    assert metadata["run"]["seed"] == 11 and metadata["run"]["vehicle"] == bench.vehicle_id
    assert metadata["bus"] == bench.bus and metadata["versions"]["python-can"]
    recorded = _frames(first / "bus.blf")
    assert len(recorded) == metadata["frames"] > 100 * RUN_S
    truth = read_jsonl(first / "truth.jsonl")
    assert sum(sample.name == "speed_mps" for sample in truth) >= 9 * RUN_S
    assert not list(first.glob("*.part*")), "every file renamed into place"

    other = Bench.private(bench.vehicle_id)
    with running("tools.cli", _recorder(other, second, "--no-zenoh"), tmp_path / "again.log") as again:
        wait_for_output(tmp_path / "again.log", "(SIGINT to stop)")
        replay = subprocess.run(
            [sys.executable, "-m", "tools.cli", "replay", str(first), "--bus", other.bus, "--speed", "4"],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert replay.returncode == 0, replay.stderr
        time.sleep(0.5)
        assert stop(again) == 0, (tmp_path / "again.log").read_text()
    print(replay.stderr.splitlines()[-1])
    assert f"sent {len(recorded)} of {len(recorded)} frames" in replay.stderr
    assert _frames(second / "bus.blf") == recorded
    assert json.loads((second / "metadata.json").read_text())["run"] is None
