"""Benchmark: the agent's replay throughput (decode + estimation), against baselines measured in the
same run on the same recording: reading the log alone, and reading plus J1939 decoding; and the whole
agent as ``fume-agent replay`` runs it (with the health and economy monitors).

Rates are frames per second of this process's CPU time, so that other work on a shared machine
(which only takes the CPU away) does not count against the code.

    python -m tools.benchmarks.replay_throughput [--cycle hhddt_transient] [--duration S] [--repeat N]

With ``--repeat`` each figure is the best of N runs: on a shared machine other work only ever slows a
run down, so the fastest is the closest to what the code costs.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from fume_agent.bus_input import recorded_frames
from fume_agent.chain import AgentChain
from fume_agent.decoder import J1939Decoder
from fume_agent.installations import installation
from fume_agent.pipeline import WANTED_GROUPS, Pipeline
from tools.processes import record_afap


def _timed(label: str, work: Callable[[], int], repeat: int) -> float:
    elapsed = math.inf
    for _ in range(repeat):
        started = time.process_time()
        count = work()
        elapsed = min(elapsed, time.process_time() - started)
    rate = count / elapsed
    print(f"  {label:<34} {count:>8} frames in {elapsed:6.2f} s = {rate:>10,.0f} frames/s", flush=True)
    return rate


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycle", default="hhddt_transient")
    parser.add_argument("--duration", type=float, default=300.0)
    parser.add_argument("--repeat", type=int, default=1, help="report the best of N runs (default 1)")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error("--repeat must be at least 1")
    with tempfile.TemporaryDirectory() as folder:
        log = Path(folder) / "bench.blf"
        print(f"recording {args.duration:.0f} s of {args.cycle} at --afap ...", flush=True)
        record_afap(log, "--cycle", args.cycle, "--duration", str(args.duration))

        def read_only() -> int:
            return sum(1 for _ in recorded_frames(log))

        def read_and_decode() -> int:
            decoder = J1939Decoder()
            for frame in recorded_frames(log):
                decoder.feed(frame)
            return decoder.counters["frames"]

        def full_agent() -> int:
            decoder = J1939Decoder(wanted=WANTED_GROUPS)
            pipeline = Pipeline(lambda estimate: None)
            for frame in recorded_frames(log):
                group = decoder.feed(frame)
                if group is not None:
                    pipeline.on_group(group)
            pipeline.finish()
            return decoder.counters["frames"]

        def with_monitors() -> int:
            chain = AgentChain(installation("lmtv"))
            for frame in recorded_frames(log):
                chain.feed(frame)
            chain.finish()
            return chain.decoder.counters["frames"]

        read = _timed("read the log (baseline)", read_only, args.repeat)
        decode = _timed("read + J1939 decode", read_and_decode, args.repeat)
        agent = _timed("read + decode + estimation (agent)", full_agent, args.repeat)
        whole = _timed("... + health and economy monitors", with_monitors, args.repeat)
        bus_rate = read_only() / args.duration
    print(
        f"agent replay: {agent:,.0f} frames/s = {agent / read:.2f} x log reading, "
        f"{agent / decode:.2f} x decoding alone; {agent / bus_rate:.0f}x real time for this bus "
        f"({bus_rate:.0f} frames/s); with the monitors {whole:,.0f} frames/s ({whole / agent:.2f} x)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
