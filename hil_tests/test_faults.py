"""Faults survived, live on udp_multicast with real processes: the emulator killed with SIGKILL mid-run
and started again, then the agent killed with SIGKILL and started again from its checkpoint; the
recorder killed with SIGKILL."""

from __future__ import annotations

import contextlib
import json
import signal
import time

from fume_agent.bus_input import recorded_frames
from fume_hil.errors import InputError
from fume_hil.streams import Sample, StreamCollector
from tools.processes import AGENT_READY_S, running, spawn, stop

ARGS = ("--payload-kg", "1500", "--seed", "7")
CYCLE = "vecto_regional"
LEARN_S = 10.0  # of valid excitation before the emulator is killed: the mass has moved off the prior
MASS_KEPT_PCT = 1.0  # the mass after a restart against the one before the kill
# From the agent's restart to its first mass estimate: issue 21's floor (measured 1.12-1.15 s: the resumed
# mass is published at the first group heard, before the signal chain has a sample).
MASS_AGAIN_S = 2.0
RECORD_S = 3.0  # of the emulator's truth and frames recorded before the recorder is killed


def _after(samples: list[Sample], t_wall: float) -> list[Sample]:
    return [sample for sample in samples if sample.t_wall > t_wall]


def _before(samples: list[Sample], t_wall: float) -> list[Sample]:
    return [sample for sample in samples if sample.t_wall <= t_wall]


def _wait(condition, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.1)


def _sigkill(process) -> float:
    process.send_signal(signal.SIGKILL)
    process.wait()
    return time.time()


def _source_changes(hub: StreamCollector) -> dict[str, list[Sample]]:
    return {name: hub.samples("health", name) for name in hub.names("health") if name.startswith("source/")}


def test_emulator_then_agent_killed_mid_run(bench, hub, tmp_path):
    checkpoint = tmp_path / "agent.checkpoint.json"
    agent_args = bench.agent_args("--checkpoint", str(checkpoint), "--quiet")
    emulator_args = bench.emulator_args(600.0, *ARGS, "--quiet", cycle=CYCLE)
    figures: dict[str, object] = {}

    def mass(after: float = 0.0) -> list[Sample]:
        return _after(hub.samples("estimate", "mass_kg"), after)

    def excitation() -> float:
        samples = hub.samples("estimate", "valid_excitation_s")
        return samples[-1].value if samples else 0.0

    agent = spawn("fume_agent.cli", agent_args, log=tmp_path / "agent.log")
    try:
        time.sleep(AGENT_READY_S)
        # 1. The emulator dies mid-run.
        with running("emulator.cli", emulator_args, log=tmp_path / "emulator-1.log") as emulator:
            _wait(lambda: excitation() >= LEARN_S, 90, f"{LEARN_S} s of valid excitation")
            killed_at = _sigkill(emulator)
        mass_before = mass()[-1].value
        excitation_before = excitation()
        _wait(lambda: len(_source_changes(hub)) >= 3, 5, "sources reported lost")
        time.sleep(1.0)  # every source has had time to be reported
        lost = {name: samples for name, samples in _source_changes(hub).items() if samples[-1].value == 1.0}
        assert lost, _source_changes(hub)
        figures["sources lost"] = {
            name: {
                "period_s": samples[-1].extra["period_s"],
                "reported_after_s": round(samples[-1].t_wall - samples[-1].extra["last_frame_t"], 4),
            }
            for name, samples in lost.items()
        }
        for name, samples in lost.items():
            report = samples[-1]
            assert report.t_wall >= killed_at - 0.5, name  # the kill, not some earlier hiccup
            assert report.t_wall - report.extra["last_frame_t"] <= 3 * report.extra["period_s"], figures
        assert agent.poll() is None, "the agent must outlive its source"

        # 2. The emulator comes back: the sources are heard again, the mass carries on from where it was.
        emulator = spawn("emulator.cli", emulator_args, log=tmp_path / "emulator-2.log")
        try:
            restarted_at = time.time()
            _wait(lambda: len(mass(restarted_at)) >= 3, 30, "estimates after the emulator's restart")
            heard_again = {n: s[-1].value for n, s in _source_changes(hub).items() if n in lost}
            assert heard_again == dict.fromkeys(lost, 0.0)
            mass_resumed = mass(restarted_at)[0].value
            figures["mass before the emulator's kill, after its restart (kg)"] = (mass_before, mass_resumed)
            assert abs(mass_resumed / mass_before - 1) * 100 <= MASS_KEPT_PCT, figures
            assert excitation() >= excitation_before

            # 3. The agent dies; started again it resumes from its checkpoint.
            time.sleep(3.0)  # a checkpoint or two from the new run
            mass_at_kill = mass()[-1].value
            agent_killed_at = _sigkill(agent)
            saved = json.loads(checkpoint.read_text())  # whole: written under another name and renamed
            assert saved["vehicle"] == bench.vehicle_id and saved["accepted"] > 0
            agent = spawn("fume_agent.cli", agent_args, log=tmp_path / "agent-2.log")
            agent_restarted_at = time.time()
            _wait(lambda: len(mass(agent_restarted_at)) > 0, 30, "a mass estimate after the agent's restart")
            first = mass(agent_restarted_at)[0]
            figures["agent restart to mass known (s)"] = round(first.t_wall - agent_restarted_at, 2)
            figures["mass at the agent's kill, after its restart (kg)"] = (mass_at_kill, first.value)
            assert first.seq == 0 and first.t_wall > agent_killed_at  # the new process's own estimate
            assert first.t_wall - agent_restarted_at <= MASS_AGAIN_S, figures
            assert abs(first.value / mass_at_kill - 1) * 100 <= MASS_KEPT_PCT, figures
        finally:
            stop(emulator)
    finally:
        stop(agent)
    print(json.dumps(figures, indent=1))
    log = (tmp_path / "agent-2.log").read_text()
    assert agent.returncode == 0, log
    assert _before(hub.samples("estimate", "mass_kg"), killed_at)  # the first agent did publish


def _partial(folder, name: str, pid: int | None = None):
    """The temporary file a recorder writes ``name`` under (``bus.part-<pid>.blf``), or None yet."""
    stem, suffix = name.split(".")
    found = sorted(folder.glob(f"{stem}.part-{'*' if pid is None else pid}.{suffix}"))
    return found[0] if found else None


def _readable_frames(log) -> list:
    """The frames of a log cut short, up to where it stops being readable."""
    frames = []
    with contextlib.suppress(InputError):
        for frame in recorded_frames(log):
            frames.append(frame)
    return frames


def test_recorder_killed_leaves_its_files_readable_to_the_last_second(bench, tmp_path):
    folder = tmp_path / "recording"
    recorder_args = ["record", "--out", str(folder), "--bus", bench.bus, "--vehicle-id", bench.vehicle_id]
    recorder_args += ["--zenoh-listen", bench.zenoh_endpoint, "--zenoh-connect", bench.zenoh_endpoint]
    recorder = spawn("tools.cli", recorder_args, log=tmp_path / "record.log")
    try:
        _wait(lambda: _partial(folder, "bus.blf"), 30, "the recorder to start")
        emulator_run = bench.emulator_args(30.0, "--quiet")
        with running("emulator.cli", emulator_run, log=tmp_path / "emulator.log"):
            started_at = time.time()
            # Killed once both the frames and the truth have been flowing a while.
            _wait(lambda: _partial(folder, "truth.jsonl"), 60, "the first truth sample")
            time.sleep(RECORD_S)
            killed_at = _sigkill(recorder)
    finally:
        stop(recorder)
    frames = _readable_frames(_partial(folder, "bus.blf", recorder.pid))
    lines = _partial(folder, "truth.jsonl", recorder.pid).read_text().splitlines()
    truth = []
    for number, line in enumerate(lines, 1):
        try:
            truth.append(Sample.from_json(line))
        except ValueError:
            assert number == len(lines), f"line {number} of {len(lines)} torn"  # only the last may be
    figures = {
        "frames readable": len(frames),
        "bus log ends before the kill (s)": round(killed_at - frames[-1].timestamp, 3),
        "truth samples readable": len(truth),
        "truth ends before the kill (s)": round(killed_at - truth[-1].t_wall, 3),
    }
    print(figures)
    # The frames carry their absolute receive times (the start time is in the header already).
    assert started_at <= frames[0].timestamp < frames[-1].timestamp <= killed_at
    assert 0.0 <= figures["bus log ends before the kill (s)"] <= 1.0
    assert 0.0 <= figures["truth ends before the kill (s)"] <= 1.0
    assert not (folder / "bus.blf").exists()  # nothing under a final name
