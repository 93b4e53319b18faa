"""Benchmark: the FUME agent live at 80 % of a 250 kbit/s bus (mrap_stress over udp_multicast): the share
of one core it needs, the frames/s it received, CPU µs per frame and frame-to-estimate latency p50/p99,
against a bare python-can receiver reading the same bus over the same window as the baseline. The normal
MRAP bus (~20 %) is measured the same way for comparison, and the 80 % bus once more with the agent under
SCHED_FIFO (``--realtime-priority``), where this process may grant it (root or CAP_SYS_NICE).

    python -m tools.benchmarks.agent_load [--duration 60] [--stress-only] [--realtime-priority 10]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fume_hil.streams import StreamCollector
from tools.processes import AGENT_DRAIN_S, AGENT_READY_S, Bench, hub, running, stop, wait_for

WARMUP_S = 8.0  # emulator start-up (plant, address claim) and the agent's first estimates stay outside
TAIL_S = 2.0  # the window closes before the emulator stops sending
PROGRESS_S = 10.0
LATENCY_FLOOR_MS = 5.0  # issue 5: live frame-to-estimate p99


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far, from ``/proc/<pid>/stat`` (Linux)."""
    stat = Path(f"/proc/{pid}/stat").read_text()
    # The command name (field 2) is in parentheses and may itself hold spaces or parentheses.
    fields = stat[stat.rindex(")") + 2 :].split()
    utime, stime = int(fields[11]), int(fields[12])  # fields 14 and 15 of proc(5), counted from 3
    return (utime + stime) / os.sysconf("SC_CLK_TCK")


@dataclass(frozen=True)
class _Mark:
    clock: float  # time.monotonic()
    wall: float  # time.time(), the clock of an estimate's t_wall
    cpu: tuple[float, ...]  # per watched process


def _check_running(watched: Sequence[tuple[subprocess.Popen, Path]]) -> None:
    """Raises, with the process's log, if a watched one has exited: its share would read as an idle one's."""
    for process, log in watched:
        if process.poll() is not None:
            raise RuntimeError(
                f"{process.args[2]} exited early with {process.returncode}:\n{log.read_text()}"
            )


def _mark(watched: Sequence[tuple[subprocess.Popen, Path]]) -> _Mark:
    _check_running(watched)
    return _Mark(time.monotonic(), time.time(), tuple(cpu_seconds(process.pid) for process, _ in watched))


def _shares(start: _Mark, end: _Mark) -> tuple[float, ...]:
    """CPU time over wall time between two marks, per process: the share of one core."""
    return tuple((b - a) / (end.clock - start.clock) for a, b in zip(start.cpu, end.cpu, strict=True))


@dataclass(frozen=True)
class Result:
    profile: str
    realtime_priority: int | None
    bus_load: float  # of the bitrate, as the emulator counted what it sent
    sent: int
    agent_frames_per_s: float
    agent_lost: int
    receiver_frames_per_s: float
    agent_share: float  # of one core, over the window
    receiver_share: float
    latency_p50_ms: float  # grade estimates published in the window, as tools.scoring takes them
    latency_p99_ms: float
    estimates: int

    @property
    def agent_us_per_frame(self) -> float:
        return 1e6 * self.agent_share / self.agent_frames_per_s

    @property
    def receiver_us_per_frame(self) -> float:
        return 1e6 * self.receiver_share / self.receiver_frames_per_s

    @property
    def label(self) -> str:
        if self.realtime_priority is None:
            return self.profile
        return f"{self.profile} SCHED_FIFO {self.realtime_priority}"

    @property
    def ratio(self) -> float:
        return self.agent_share / self.receiver_share

    def describe(self) -> str:
        return (
            f"  {self.label:<20} load {100 * self.bus_load:5.1f} %  "
            f"{self.agent_frames_per_s:5.0f} frames/s (lost {self.agent_lost} of {self.sent})  "
            f"agent {100 * self.agent_share:5.1f} % of a core "
            f"({self.agent_us_per_frame:4.0f} µs/frame)  bare receiver {100 * self.receiver_share:5.1f} % "
            f"({self.receiver_us_per_frame:4.0f} µs/frame)  ratio {self.ratio:4.1f}x  "
            f"latency p50 {self.latency_p50_ms:.2f} ms  p99 {self.latency_p99_ms:.2f} ms  "
            f"({self.estimates} estimates)"
        )


def _agent_frames(log: Path) -> int:
    """The frame count from the summary the agent prints when it stops."""
    text = log.read_text()
    found = re.search(r"^frames (\d+), decoded", text, re.MULTILINE)
    if found is None:
        raise RuntimeError(f"no frame count in the agent's summary:\n{text}")
    return int(found.group(1))


def _watch(
    profile: str,
    watched: Sequence[tuple[subprocess.Popen, Path]],
    window_s: float,
    collector: StreamCollector,
) -> tuple[_Mark, _Mark]:
    """Marks at both ends of the window, with the shares so far printed every PROGRESS_S."""
    start = _mark(watched)
    while (elapsed := time.monotonic() - start.clock) < window_s:
        time.sleep(min(PROGRESS_S, window_s - elapsed))
        now = _mark(watched)
        agent_share, receiver_share = _shares(start, now)
        print(
            f"[{profile}] {now.clock - start.clock:4.0f} s: agent {100 * agent_share:5.1f} %, "
            f"bare receiver {100 * receiver_share:5.1f} % of a core, "
            f"{len(collector.samples('estimate', 'grade'))} grade estimates so far",
            flush=True,
        )
    return start, _mark(watched)


def _run(profile: str, duration: float, folder: Path, realtime_priority: int | None = None) -> Result:
    bench = Bench.private("mrap")
    run_name = profile if realtime_priority is None else f"{profile}-rt"
    counts, summary = folder / f"{run_name}.counts.json", folder / f"{run_name}.summary.json"
    logs = {name: folder / f"{run_name}.{name}.log" for name in ("agent", "receiver", "emulator")}
    agent_run = bench.agent_args()
    if realtime_priority is not None:
        agent_run += ["--realtime-priority", str(realtime_priority)]
    emulator_run = bench.emulator_args(
        duration, "--quiet", "--summary-json", str(summary), bus_profile=profile
    )
    window_s = duration - WARMUP_S - TAIL_S
    print(
        f"[{profile}] bus {bench.bus}, {duration:.0f} s run, measuring {window_s:.0f} s; "
        f"host load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores before it",
        flush=True,
    )
    with (
        hub(bench) as collector,
        running("fume_agent.cli", agent_run, logs["agent"]) as agent,
        running(
            "tools.benchmarks.bus_receiver", ["--bus", bench.bus, "--out", str(counts)], logs["receiver"]
        ) as receiver,
    ):
        watched = ((agent, logs["agent"]), (receiver, logs["receiver"]))
        time.sleep(AGENT_READY_S)
        _check_running(watched)
        with running("emulator.cli", emulator_run, logs["emulator"]) as emulator:
            time.sleep(WARMUP_S)
            start, end = _watch(profile, watched, window_s, collector)
            if wait_for(emulator, duration + 60) != 0:
                raise RuntimeError(f"emulator failed:\n{logs['emulator'].read_text()}")
        time.sleep(AGENT_DRAIN_S)
        if stop(agent) != 0:
            raise RuntimeError(f"agent failed:\n{logs['agent'].read_text()}")
        wait_for(receiver, 60)
        grade = collector.samples("estimate", "grade")
    figures = json.loads(summary.read_text())
    agent_frames = _agent_frames(logs["agent"])
    latency = [1e3 * (s.t_wall - s.t_sim) for s in grade if start.wall <= s.t_wall <= end.wall]
    if not latency:
        raise RuntimeError(f"no grade estimates in the window:\n{logs['agent'].read_text()}")
    p50, p99 = np.percentile(latency, [50, 99])
    agent_share, receiver_share = _shares(start, end)
    # Frames arrive only while the emulator sends, at a steady rate: its wall time is the divisor.
    if realtime_priority is not None and "not permitted" in logs["agent"].read_text():
        realtime_priority = None  # the agent said so and ran at normal priority: label it as such
    return Result(
        profile=profile,
        realtime_priority=realtime_priority,
        bus_load=figures["bus_load"],
        sent=figures["frames"],
        agent_frames_per_s=agent_frames / figures["wall_time_s"],
        agent_lost=figures["frames"] - agent_frames,
        receiver_frames_per_s=json.loads(counts.read_text())["frames"] / figures["wall_time_s"],
        agent_share=agent_share,
        receiver_share=receiver_share,
        latency_p50_ms=float(p50),
        latency_p99_ms=float(p99),
        estimates=len(latency),
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="seconds of each run (default 60)")
    parser.add_argument("--stress-only", action="store_true", help="skip the normal-bus comparison run")
    parser.add_argument(
        "--realtime-priority",
        type=int,
        default=10,
        metavar="N",
        help="repeat the 80 %% run with the agent under SCHED_FIFO at N (default 10; 0: skip it)",
    )
    args = parser.parse_args(argv)
    if args.duration <= WARMUP_S + TAIL_S + 5:
        parser.error(f"--duration must exceed {WARMUP_S + TAIL_S + 5:.0f} s")
    profiles = ("mrap_stress",) if args.stress_only else ("mrap_stress", "mrap")
    with tempfile.TemporaryDirectory() as folder:
        results = [_run(profile, args.duration, Path(folder)) for profile in profiles]
        if args.realtime_priority:
            results.append(_run("mrap_stress", args.duration, Path(folder), args.realtime_priority))
    for result in results:
        print(result.describe())
    stress = results[0]
    normal = next((result for result in results if result.profile == "mrap"), None)
    if normal is not None:
        # What the frames the stress profile adds cost, without the per-estimate work both runs share.
        extra_frames = stress.agent_frames_per_s - normal.agent_frames_per_s
        agent_marginal = 1e6 * (stress.agent_share - normal.agent_share) / extra_frames
        receiver_marginal = 1e6 * (stress.receiver_share - normal.receiver_share) / extra_frames
        print(
            f"each frame the stress profile adds costs the agent {agent_marginal:.0f} µs "
            f"and the bare receiver {receiver_marginal:.0f} µs"
        )
    verdict = "met" if stress.latency_p99_ms <= LATENCY_FLOOR_MS else "NOT met"
    realtime = results[-1] if results[-1].realtime_priority is not None else None
    if realtime is not None:
        met = "met" if realtime.latency_p99_ms <= LATENCY_FLOOR_MS else "NOT met"
        print(
            f"80 % load, agent under SCHED_FIFO {realtime.realtime_priority}: latency p50 "
            f"{realtime.latency_p50_ms:.2f} ms, p99 {realtime.latency_p99_ms:.2f} ms "
            f"({realtime.latency_p99_ms / stress.latency_p99_ms:.3f}x the {stress.latency_p99_ms:.2f} ms at "
            f"normal priority; floor "
            f"{LATENCY_FLOOR_MS:.0f} ms: {met}), {100 * realtime.agent_share:.1f} % of one core"
        )
    print(
        f"80 % load: the agent needs {100 * stress.agent_share:.1f} % of one core "
        f"({stress.ratio:.1f}x a bare receiver's {100 * stress.receiver_share:.1f} %) "
        f"for {stress.agent_frames_per_s:.0f} frames/s, {stress.agent_us_per_frame:.0f} µs CPU per frame; "
        f"frame-to-estimate latency p50 {stress.latency_p50_ms:.2f} ms, p99 {stress.latency_p99_ms:.2f} ms "
        f"(floor {LATENCY_FLOOR_MS:.0f} ms: {verdict})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
