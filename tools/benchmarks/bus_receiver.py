"""A bare receiving node for benchmarks: counts every frame on a bus until it has been quiet a while.

python -m tools.benchmarks.bus_receiver --bus SPEC --out counts.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from fume_hil import atomic
from fume_hil.bus import open_bus


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bus", required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--quiet-s", type=float, default=3.0, help="stop after this long without a frame")
    parser.add_argument("--max-wait-s", type=float, default=30.0, help="give up if nothing ever arrives")
    args = parser.parse_args(argv)
    bus = open_bus(args.bus)
    frames, started, last = 0, time.monotonic(), None
    try:
        while True:
            message = bus.recv(timeout=0.2)
            now = time.monotonic()
            if message is not None:
                frames += 1
                last = now
            elif (last is not None and now - last > args.quiet_s) or (
                last is None and now - started > args.max_wait_s
            ):
                break
    finally:
        bus.shutdown()
    atomic.write_text(args.out, json.dumps({"frames": frames}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
