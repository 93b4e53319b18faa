"""``fume-agent replay``: run the agent over a bus recording at full speed, on the frames' own timestamps."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from fume_agent.bus_input import recorded_frames
from fume_agent.commands._common import add_common_arguments, start_agent


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("replay", help="run over a recording", description=__doc__)
    parser.add_argument("recording", type=Path, help="bus log (.blf, .asc, .log, .csv, .mf4, .trc)")
    add_common_arguments(parser)
    parser.set_defaults(func=replay)


def replay(args: argparse.Namespace) -> int:
    agent, frames = start_agent(args, f"replay-{args.recording.stem}", recorded_frames(args.recording))
    started = time.perf_counter()
    complete = False
    try:
        agent.consume(frames)
        complete = True
    finally:
        agent.close(complete)
    elapsed = time.perf_counter() - started
    count = agent.decoder.counters["frames"]
    if not args.quiet:
        print(
            f"replayed {count} frames in {elapsed:.2f} s ({count / max(elapsed, 1e-9):,.0f} frames/s)",
            file=sys.stderr,
        )
    return agent.exit_status()
