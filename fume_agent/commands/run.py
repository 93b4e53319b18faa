"""``fume-agent run``: listen to a live bus (listen-only) and publish estimates."""

from __future__ import annotations

import argparse
import gc
import signal
import sys
import threading
import time

from fume_agent.bus_input import LiveFrames
from fume_agent.commands._common import add_common_arguments, start_agent
from fume_agent.sources import CHECK_INTERVAL_S
from fume_hil.bus import default_spec, parse_spec
from fume_hil.options import number
from fume_hil.realtime import add_realtime_argument, apply_realtime


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("run", help="run on a live bus", description=__doc__)
    parser.add_argument("--bus", help="bus spec (default: socketcan:vcan0 if present, else udp_multicast)")
    parser.add_argument(
        "--duration", type=number(above=0.0), help="stop after this many seconds of wall time"
    )
    add_realtime_argument(parser)
    add_common_arguments(parser)
    parser.set_defaults(func=run)


def _listening(spec: str) -> None:
    print(f"listening on {spec} (listen-only)", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    spec = args.bus or default_spec()
    parse_spec(spec)  # a bad spec fails before any output is opened
    stop = threading.Event()

    def request_stop(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, request_stop)
    signal.signal(signal.SIGINT, request_stop)
    if args.duration is not None:
        timer = threading.Timer(args.duration, stop.set)
        timer.daemon = True
        timer.start()
    apply_realtime(args.realtime_priority, "fume-agent")  # before AgentRun starts zenoh's and Rerun's threads
    frames = LiveFrames(
        spec, stop, poll_s=CHECK_INTERVAL_S, on_open=None if args.quiet else lambda: _listening(spec)
    )
    agent, heard = start_agent(args, f"live-{int(time.time())}", frames, live=True)
    # Frames make short-lived objects and no cycles worth chasing, while the histories hold many
    # long-lived ones: a full collector pass over those is a latency spike of several milliseconds.
    gc.collect()
    gc.freeze()
    gc.set_threshold(200_000, 50, 100)
    complete = False
    try:
        agent.consume(heard)
        agent.kernel_drops = frames.kernel_drops
        complete = True
    finally:
        agent.close(complete)
    if frames.unreadable and not args.quiet:
        print(f"bus: {frames.unreadable} messages were no CAN frame (skipped)", file=sys.stderr)
    if not args.quiet:
        drops = frames.kernel_drops
        dropped = "keeps no count" if drops is None else f"dropped {drops} frames before the agent read them"
        print(f"bus: the kernel {dropped}", file=sys.stderr)
    return agent.exit_status()
