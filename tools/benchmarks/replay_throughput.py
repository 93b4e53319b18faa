"""Benchmark: the agent's replay throughput (decode + estimation), against baselines measured in the
same run on the same recording: reading the log alone, and reading plus J1939 decoding; then the
estimation pipeline alone, and the whole chain as ``fume-agent replay`` runs it (``AgentChain``: sender
choice, security, estimation, health and economy monitors), on each vehicle's shipped installation.

Rates are frames per second of this process's CPU time, so that other work on a shared machine
(which only takes the CPU away) does not count against the code. Each figure is the median of
``--repeat`` runs (the spread is printed beside it).

    python -m tools.benchmarks.replay_throughput [--vehicle class8 [--vehicle lmtv ...]]
        [--bus-profile NAME] [--cycle hhddt_transient] [--duration S] [--repeat N] [--realism typical]

The default is the Class 8 on its own bus profile, the tractor's (``bus_profiles/class8_tractor.toml``):
the busiest bus, with several senders per group. ``--bus-profile`` puts every vehicle on that profile.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from emulator.realism import LEVELS
from emulator.vehicles import load_vehicle
from fume_agent.bus_input import recorded_frames
from fume_agent.chain import AgentChain
from fume_agent.decoder import J1939Decoder
from fume_agent.installations import installation
from fume_agent.pipeline import WANTED_GROUPS, Pipeline
from tools.processes import record_afap

FLOOR_FPS = 50_000.0  # issue 20: decode + estimation with the health and economy monitors on


def _timed(label: str, work: Callable[[], int], repeat: int) -> float:
    """The median rate over ``repeat`` runs of ``work`` (which returns the frames it handled)."""
    rates = []
    for _ in range(repeat):
        started = time.process_time()
        count = work()
        rates.append(count / (time.process_time() - started))
    rate = statistics.median(rates)
    print(
        f"  {label:<40} {count:>9} frames: median {rate:>9,.0f} frames/s "
        f"(range {min(rates):,.0f}-{max(rates):,.0f})",
        flush=True,
    )
    return rate


def measure(vehicle: str, bus_profile: str, cycle: str, duration_s: float, repeat: int, realism: str) -> bool:
    """Print one vehicle's figures; True when the full chain meets the floor."""
    with tempfile.TemporaryDirectory() as folder:
        log = Path(folder) / "bench.blf"
        print(
            f"{vehicle} on bus profile {bus_profile}: recording {duration_s:.0f} s of {cycle} "
            f"(--realism {realism}) at --afap ...",
            flush=True,
        )
        record_afap(
            log,
            *("--vehicle", vehicle, "--bus-profile", bus_profile),
            *("--cycle", cycle, "--duration", str(duration_s)),
            realism=realism,
        )
        config = installation(vehicle)

        def read_only() -> int:
            return sum(1 for _ in recorded_frames(log))

        def read_and_decode() -> int:
            decoder = J1939Decoder()
            for frame in recorded_frames(log):
                decoder.feed(frame)
            return decoder.counters["frames"]

        def pipeline_only() -> int:
            decoder = J1939Decoder(wanted=WANTED_GROUPS)
            pipeline = Pipeline(lambda estimate: None, config)
            for frame in recorded_frames(log):
                group = decoder.feed(frame)
                if group is not None:
                    pipeline.on_group(group)
            pipeline.finish()
            return decoder.counters["frames"]

        def full_chain() -> int:
            chain = AgentChain(config)
            for frame in recorded_frames(log):
                chain.feed(frame)
            chain.finish()
            return chain.decoder.counters["frames"]

        read = _timed("read the log (baseline)", read_only, repeat)
        decode = _timed("read + J1939 decode", read_and_decode, repeat)
        agent = _timed("read + decode + estimation", pipeline_only, repeat)
        whole = _timed("AgentChain (+ sources, health, economy)", full_chain, repeat)
        bus_rate = read_only() / duration_s
    met = whole >= FLOOR_FPS
    print(
        f"{vehicle}/{bus_profile}: full chain {whole:,.0f} frames/s = {whole / decode:.2f} x decoding alone "
        f"({decode:,.0f}), {whole / read:.2f} x log reading; estimation alone {agent:,.0f} frames/s; "
        f"{whole / bus_rate:.0f}x real time for this bus ({bus_rate:.0f} frames/s); "
        f"floor {FLOOR_FPS:,.0f} frames/s {'met' if met else 'NOT met'}",
        flush=True,
    )
    return met


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--vehicle", action="append", help="vehicle profile, repeatable (default: class8, the tractor bus)"
    )
    parser.add_argument("--bus-profile", help="bus profile for every vehicle (default: each vehicle's own)")
    parser.add_argument("--cycle", default="hhddt_transient")
    parser.add_argument("--duration", type=float, default=300.0)
    parser.add_argument("--repeat", type=int, default=5, help="runs per figure, the median reported")
    parser.add_argument("--realism", default="typical", choices=LEVELS)
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error("--repeat must be at least 1")
    results = [
        measure(
            vehicle,
            args.bus_profile or load_vehicle(vehicle).bus_profile,
            args.cycle,
            args.duration,
            args.repeat,
            args.realism,
        )
        for vehicle in args.vehicle or ["class8"]
    ]
    return 0 if all(results) else 1


if __name__ == "__main__":
    sys.exit(main())
