"""Outputs that fail during the run, on a real full file system (a 512 KiB tmpfs), and outputs that two
runs share or a killed run left: one line, a non-zero status, nothing torn under a final name, and what
was written kept."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fume_hil.streams import Sample, read_jsonl
from tools.processes import AGENT_DRAIN_S, AGENT_READY_S, Bench, hub, record_afap, running, wait_for

SMALL_DISK = "512k"
NO_SPACE = "No space left on device"


@pytest.fixture
def small_disk(tmp_path) -> Path:
    """A 512 KiB tmpfs: a disk that fills within seconds of a run."""
    mount = tmp_path / "small"
    mount.mkdir()
    if os.geteuid() != 0:
        pytest.fail("mounting a tmpfs needs root (CI and these machines run as root)")
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={SMALL_DISK}", "tmpfs", str(mount)], check=True)
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], check=False)


def _fill(disk: Path, leave_bytes: int) -> None:
    """Takes all but ``leave_bytes`` of the disk's free space."""
    free = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
    with contextlib.suppress(OSError), (disk / "filler").open("wb") as filler:
        filler.write(bytes(max(0, free - leave_bytes)))


def _cli(module: str, *args: str, timeout_s: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=timeout_s
    )


def _whole_lines(path: Path) -> list[Sample]:
    """Every line of a JSON Lines file, each of which must parse (none torn)."""
    text = path.read_text()
    assert text == "" or text.endswith("\n"), f"{path} ends mid-line"
    return [Sample.from_json(line) for line in text.splitlines()]


def _one_error_line(stderr: str) -> str:
    assert "Traceback" not in stderr, stderr
    errors = [line for line in stderr.splitlines() if "error:" in line]
    assert len(errors) == 1, stderr
    return errors[0]


def test_emulator_on_a_full_disk_stops_with_one_line_and_no_half_written_log(small_disk):
    run = _cli(
        "emulator.cli",
        *("run", "--vehicle", "lmtv", "--duration", "600", "--afap", "--no-zenoh", "--quiet"),
        *("--record", str(small_disk / "run.blf"), "--truth", str(small_disk / "truth.jsonl")),
    )
    assert run.returncode == 1, run.stderr
    line = _one_error_line(run.stderr)
    assert NO_SPACE in line and "small/" in line
    names = {path.name for path in small_disk.iterdir()}
    assert not names & {"run.blf", "truth.jsonl"}, names  # nothing under a final name
    assert not [name for name in names if name.endswith(".blf")], names  # a log cut short is removed


def test_a_rerun_recording_on_a_full_disk_is_removed_with_one_line(small_disk, tmp_path):
    run = _cli(
        *("emulator.cli", "run", "--vehicle", "lmtv", "--duration", "300", "--afap", "--no-zenoh", "--quiet"),
        *("--record", str(tmp_path / "run.blf"), "--rerun-save", str(small_disk / "run.rrd")),
    )
    assert run.returncode == 1, run.stderr
    line = _one_error_line(run.stderr)  # Rerun's own log says why as well
    assert str(small_disk / "run.rrd") in line and "removed" in line
    assert not list(small_disk.iterdir())
    assert (tmp_path / "run.blf").exists()  # the log on the healthy disk is whole and in place


def test_replay_on_a_full_disk_stops_with_one_line_and_keeps_whole_lines(small_disk, tmp_path):
    log = tmp_path / "run.blf"
    record_afap(log, "--vehicle", "lmtv", "--duration", "300")
    _fill(small_disk, 64 * 1024)
    estimates = small_disk / "estimates.jsonl"
    run = _cli(
        "fume_agent.cli", "replay", str(log), "--vehicle", "lmtv", "--estimates", str(estimates), "--no-zenoh"
    )
    assert run.returncode == 1, run.stderr
    line = _one_error_line(run.stderr)
    assert NO_SPACE in line and str(estimates) in line and "kept in" in line
    assert not estimates.exists()
    (kept,) = small_disk.glob("estimates.part-*.jsonl")
    assert len(_whole_lines(kept)) > 100  # cut back to its last whole line, and said so


def test_checkpoint_on_a_full_disk_is_said_once_and_the_run_goes_on(small_disk, tmp_path):
    log = tmp_path / "run.blf"
    record_afap(log, "--vehicle", "lmtv", "--duration", "300")
    _fill(small_disk, 0)
    estimates = tmp_path / "estimates.jsonl"
    run = _cli(
        *("fume_agent.cli", "replay", str(log), "--vehicle", "lmtv", "--no-zenoh", "--quiet"),
        *("--checkpoint", str(small_disk / "truck.json"), "--estimates", str(estimates)),
    )
    assert run.returncode == 1, run.stderr
    said = [line for line in run.stderr.splitlines() if "checkpoint" in line and NO_SPACE in line]
    assert len(said) == 2, run.stderr  # when it failed, and in the run's last line
    assert "Traceback" not in run.stderr
    assert len(_whole_lines(estimates)) > 100  # the estimates on the healthy disk are complete
    assert not list(small_disk.glob("truck*"))


def test_live_agent_whose_disk_fills_keeps_estimating_on_zenoh(small_disk, tmp_path):
    bench = Bench.private()
    _fill(small_disk, 48 * 1024)  # an estimates file fills that in a few seconds
    estimates, health = small_disk / "estimates.jsonl", tmp_path / "health.jsonl"
    agent_log = tmp_path / "agent.log"
    agent_args = bench.agent_args("--estimates", str(estimates), "--health", str(health))
    with hub(bench) as collector:
        with running("fume_agent.cli", agent_args, log=agent_log) as agent:
            time.sleep(AGENT_READY_S)
            with running("emulator.cli", bench.emulator_args(25.0, "--quiet")) as emulator:
                assert wait_for(emulator, 60) == 0
            time.sleep(AGENT_DRAIN_S)
            agent.send_signal(signal.SIGINT)
            status = wait_for(agent, 30)
        live = collector.samples("estimate", "mass_kg")
    stderr = agent_log.read_text()
    assert status == 1, stderr
    stopped = [line for line in stderr.splitlines() if "goes on on zenoh" in line]
    assert len(stopped) == 1 and NO_SPACE in stopped[0], stderr  # said once, when it happened
    assert "Traceback" not in stderr
    (kept,) = small_disk.glob("estimates.part-*.jsonl")
    written = [sample for sample in _whole_lines(kept) if sample.name == "mass_kg"]
    assert written, "what was written before the disk filled is kept"
    # The estimates went on on zenoh well past the last one the file holds.
    assert max(sample.t_sim for sample in live) > max(sample.t_sim for sample in written) + 5.0
    # The health file on the healthy disk is put in place, whole.
    assert health.exists() and _whole_lines(health)


def test_two_runs_with_the_same_outputs_leave_one_whole_file_each(tmp_path):
    record, truth = tmp_path / "same.blf", tmp_path / "same.jsonl"
    args = [sys.executable, "-m", "emulator.cli", "run", "--vehicle", "lmtv", "--duration", "120", "--afap"]
    args += ["--no-zenoh", "--quiet", "--record", str(record), "--truth", str(truth)]
    runs = [subprocess.Popen(args, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    for run in runs:
        _, stderr = run.communicate(timeout=300)
        assert run.returncode == 0, stderr
    assert sorted(path.name for path in tmp_path.iterdir()) == ["same.blf", "same.jsonl"]
    samples = _whole_lines(truth)
    assert max(sample.t_sim for sample in samples) > 119.0
    from fume_agent.bus_input import recorded_frames

    assert sum(1 for _ in recorded_frames(record)) > 10_000


def test_what_a_killed_run_left_survives_a_restart_and_is_said(tmp_path):
    log = tmp_path / "run.blf"
    record_afap(log, "--vehicle", "lmtv", "--duration", "900")
    estimates = tmp_path / "estimates.jsonl"
    replay = [sys.executable, "-m", "fume_agent.cli", "replay", str(log), "--vehicle", "lmtv"]
    replay += ["--estimates", str(estimates), "--no-zenoh", "--quiet"]
    killed = subprocess.Popen(replay)
    partial = tmp_path / f"estimates.part-{killed.pid}.jsonl"
    deadline = time.monotonic() + 120
    while not (partial.exists() and partial.stat().st_size > 100_000) and time.monotonic() < deadline:
        time.sleep(0.05)
    killed.kill()
    killed.wait()
    left = partial.read_bytes()
    assert left, "the killed run wrote estimates"
    # A restart that fails on bad input, then one that runs: neither touches what the killed run left.
    bad = _cli(
        "fume_agent.cli",
        "replay",
        str(tmp_path / "absent.blf"),
        "--vehicle",
        "lmtv",
        "--estimates",
        str(estimates),
        "--no-zenoh",
    )
    assert bad.returncode == 2
    again = _cli("fume_agent.cli", *replay[3:])
    assert again.returncode == 0, again.stderr
    assert f"kept {partial}" in again.stderr
    assert partial.read_bytes() == left
    assert len(list(read_jsonl(estimates))) > len(left.splitlines())


def test_a_recorder_whose_disk_fills_stops_with_one_line(small_disk, tmp_path):
    bench = Bench.private()
    _fill(small_disk, 96 * 1024)
    folder = small_disk / "recording"
    record = ["record", "--out", str(folder), "--bus", bench.bus, "--no-zenoh", "--duration", "40"]
    log = tmp_path / "record.log"
    with running("tools.cli", record, log=log) as recorder:
        time.sleep(AGENT_READY_S)
        with running("emulator.cli", bench.emulator_args(30.0, "--quiet")) as emulator:
            wait_for(emulator, 60)
        status = wait_for(recorder, 60)
    stderr = log.read_text()
    assert status == 1, stderr
    line = _one_error_line(stderr)
    assert NO_SPACE in line and "bus.blf" in line
    assert not (folder / "bus.blf").exists() and not (folder / "metadata.json").exists()
    assert list(folder.glob("bus.part-*.blf")), "what was recorded is kept under the temporary name"
