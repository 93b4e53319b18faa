"""Benchmark: what Rerun logging costs the emulator and the agent at full bus load (mrap_stress, ~80 %).

Each program runs as its own process over the same work with and without ``--rerun-save``, over a short
and a long stretch of the same cycle, and CPU time (user + system, children included) is compared. The
difference between the two stretches is the steady state a live run lives in; what is left over is the
fixed cost of importing Rerun and opening a recording, paid once at start-up. The agent replays an
as-fast-as-possible mrap_stress recording (its whole per-frame work, so its CPU per second of bus is what
a live run at that load pays); the emulator plays the same cycle as fast as possible with its truth going
to a file in both runs, so only Rerun differs. The best of ``--repeats`` runs counts (the machine is
shared). The verdict is on the steady-state ratio.

    python -m tools.benchmarks.rerun_overhead [--short 10] [--long 60] [--repeats 2]
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

from fume_agent.bus_input import recorded_frames

OVERHEAD_LIMIT = 1.10  # issue 7: logging may slow either process by at most 10 % in steady state


def _cpu_seconds(*command: str) -> float:
    """CPU time of a child process run to completion (sequential runs: the delta is this child's)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run([sys.executable, "-m", *command], check=True, capture_output=True, timeout=1800)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def _best(repeats: int, *command: str) -> float:
    return min(_cpu_seconds(*command) for _ in range(repeats))


def _commands(out: Path, duration: float) -> dict[str, tuple[str, ...]]:
    log = out / f"stress-{duration:g}.blf"
    emulator = ("emulator.cli", "run", "--vehicle", "mrap", "--bus-profile", "mrap_stress")
    emulator += ("--cycle", "hhddt_transient", "--duration", str(duration), "--afap", "--record", str(log))
    emulator += ("--truth", str(out / "truth.jsonl"), "--no-zenoh", "--quiet")
    agent = ("fume_agent.cli", "replay", str(log), "--vehicle", "mrap", "--no-zenoh", "--quiet")
    agent += ("--estimates", str(out / "estimates.jsonl"))
    return {"emulator": emulator, "agent": agent}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument("--short", type=float, default=10.0, help="simulated seconds, short run (default 10)")
    parser.add_argument("--long", type=float, default=60.0, help="simulated seconds, long run (default 60)")
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args(argv)
    cpu: dict[tuple[str, float, bool], float] = {}
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder)
        for duration in (args.short, args.long):
            for name, command in _commands(out, duration).items():  # the emulator first: it writes the log
                cpu[name, duration, False] = _best(args.repeats, *command)
                rerun = (*command, "--rerun-save", str(out / f"{name}.rrd"))
                cpu[name, duration, True] = _best(args.repeats, *rerun)
        frames = sum(1 for _ in recorded_frames(out / f"stress-{args.long:g}.blf"))
    span = args.long - args.short
    print(
        f"mrap_stress, {args.short:g} s and {args.long:g} s simulated ({frames} frames in the long run); "
        f"CPU s, best of {args.repeats}"
    )
    worst = 0.0
    for name in ("emulator", "agent"):
        bare = cpu[name, args.long, False] - cpu[name, args.short, False]
        rerun = cpu[name, args.long, True] - cpu[name, args.short, True]
        fixed = (cpu[name, args.short, True] - cpu[name, args.short, False]) - (rerun - bare) * (
            args.short / span
        )
        ratio = rerun / bare
        worst = max(worst, ratio)
        print(
            f"{name:9s} per {span:g} s of bus: without Rerun {bare:5.2f}, with --rerun-save {rerun:5.2f}: "
            f"ratio {ratio:.3f} ({1e3 * (rerun - bare) / span:+.1f} ms CPU per second of bus); "
            f"start-up {fixed:+.2f} s once"
        )
    verdict = "within" if worst <= OVERHEAD_LIMIT else "OVER"
    print(f"worst steady-state ratio {worst:.3f}: {verdict} the {OVERHEAD_LIMIT:.2f} limit")
    return 0 if worst <= OVERHEAD_LIMIT else 1


if __name__ == "__main__":
    sys.exit(main())
