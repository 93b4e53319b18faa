"""``fume demo``: the main job. A full HIL run on the default bus: the emulator plays a drive cycle for an
LMTV-class truck, the FUME agent runs as its own process, and this process watches truth and estimates
on zenoh, prints them side by side, scores the run and saves a Rerun recording of both.
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import threading
import time
from collections import deque
from pathlib import Path

from fume_hil.options import integer, number
from fume_hil.streams import Sample
from tools.processes import AGENT_DRAIN_S, AGENT_READY_S, Bench, hub, running, stop, wait_for
from tools.scoring import score


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo", help="full emulator + agent run, estimates against truth", description=__doc__
    )
    parser.add_argument("--bus", help="bus spec (default: socketcan:vcan0 if present, else udp_multicast)")
    parser.add_argument(
        "--cycle", default="vecto_regional", help="drive cycle (default: VECTO regional, graded)"
    )
    parser.add_argument("--payload-kg", type=number(0.0), default=1500.0)
    parser.add_argument(
        "--duration", type=number(above=0.0), default=180.0, help="seconds of real time (default 180)"
    )
    parser.add_argument("--seed", type=integer(0), default=7)
    parser.add_argument(
        "--realism",
        default="typical",
        help="the emulated truck's realism: ideal, typical or harsh (default typical)",
    )
    parser.add_argument("--out", type=Path, default=Path("runs/demo"), help="folder for logs and recordings")
    parser.set_defaults(func=run)


class _Board:
    """Latest estimates, and the recent truth to set beside them at the instant each describes."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.estimates: dict[str, Sample] = {}
        self.truth: dict[str, deque[Sample]] = {}

    def __call__(self, kind: str, sample: Sample) -> None:
        with self.lock:
            if kind == "estimate":
                self.estimates[sample.name] = sample
            elif kind == "truth":
                self.truth.setdefault(sample.name, deque(maxlen=200)).append(sample)

    def row(self, names: tuple[str, ...]) -> list[tuple[float, float]]:
        """(truth, estimate) per name; truth taken at the estimate's ``t_ref`` (a live receive time)."""
        with self.lock:
            pairs = []
            for name in names:
                estimate = self.estimates.get(name)
                history = list(self.truth.get(name, ()))
                if estimate is None or not history:
                    pairs.append((history[-1].value if history else math.nan, math.nan))
                    continue
                at = float(estimate.extra.get("t_ref", estimate.t_sim))
                truth = min(history, key=lambda sample: abs(sample.t_wall - at))
                pairs.append((truth.value, estimate.value))
            return pairs


def _print_rows(emulator: subprocess.Popen, board: _Board) -> None:
    """Truth beside estimates every few seconds while the emulator runs."""
    header = ("time", "speed km/h", "mass true", "mass est", "grade true", "grade est")
    print(" ".join(f"{h:>10}" for h in header))
    started = time.monotonic()
    while emulator.poll() is None:
        time.sleep(5.0)
        (speed, _), (mass, mass_est), (grade, grade_est) = board.row(("speed_mps", "mass_kg", "grade"))
        print(
            f"{time.monotonic() - started:10.0f} {3.6 * speed:10.1f} {mass:10.0f} {mass_est:10.0f} "
            f"{100 * grade:9.2f}% {100 * grade_est:9.2f}%",
            flush=True,
        )


def run(args: argparse.Namespace) -> int:
    args.out.mkdir(parents=True, exist_ok=True)
    bench = Bench.on_free_ports(args.bus)
    board = _Board()
    print(f"bus {bench.bus}, zenoh hub {bench.zenoh_endpoint}, output in {args.out}/", flush=True)
    agent_run = bench.agent_args(save_to=args.out, realism=args.realism)  # the spec sheets unless ideal
    emulator_run = bench.emulator_args(
        args.duration,
        "--payload-kg",
        str(args.payload_kg),
        "--seed",
        str(args.seed),
        cycle=args.cycle,
        realism=args.realism,
        save_to=args.out,
    )
    with (
        hub(bench, on_sample=board) as collector,
        running("fume_agent.cli", agent_run, log=args.out / "agent.log") as agent,
    ):
        time.sleep(AGENT_READY_S)
        with running("emulator.cli", emulator_run, log=args.out / "emulator.log") as emulator:
            _print_rows(emulator, board)
            wait_for(emulator, 30.0)
        time.sleep(AGENT_DRAIN_S)
        stop(agent)
        truth = {name: collector.samples("truth", name) for name in ("mass_kg", "grade")}
        estimates = {name: collector.samples("estimate", name) for name in ("mass_kg", "grade")}
    if emulator.returncode != 0 or agent.returncode != 0:
        print(
            f"emulator exit {emulator.returncode}, agent exit {agent.returncode}: see {args.out}/*.log",
            file=sys.stderr,
        )
        return 1
    if not all(truth.values()) or not all(estimates.values()):
        print("no truth or no estimates arrived over zenoh: see the logs", file=sys.stderr)
        return 1
    result = score(truth, estimates, live=True)
    print()
    print((args.out / "emulator.log").read_text().strip())
    print((args.out / "agent.log").read_text().strip())
    print()
    print("summary:", result.describe())
    print(
        f"Rerun recordings: {args.out / 'emulator.rrd'} (truth) and {args.out / 'agent.rrd'} (estimates); "
        f"open both together with `rerun {args.out}/emulator.rrd {args.out}/agent.rrd`"
    )
    return 0
