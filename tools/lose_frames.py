"""``fume lose-frames``: a copy of a bus log with a share of its frames dropped at random (seeded), to
judge the agent on a lossy bus: ``fume lose-frames run.blf lossy.blf --share 0.05`` and replay that.

Each frame is dropped on its own with probability ``--share``, or with ``--burst N`` in runs of N
consecutive frames (the same share overall), as a bus that loses a whole stretch of traffic at once.
The copy is written under a temporary name and renamed into place.
"""

from __future__ import annotations

import argparse
import contextlib
import random
import sys
from pathlib import Path

import can

from fume_agent.bus_input import READABLE_SUFFIXES, recorded_frames
from fume_hil.atomic import begin
from fume_hil.errors import InputError, OutputError
from fume_hil.options import integer


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("lose-frames", help="copy a bus log, dropping frames", description=__doc__)
    parser.add_argument("log", type=Path, help="bus log to read (.blf, .asc, .log, ...)")
    parser.add_argument("out", type=Path, help="bus log to write (the writer is chosen by suffix)")
    # lose_frames() checks the share and the burst itself (it is called from code too).
    parser.add_argument("--share", type=float, default=0.05, help="share of frames to drop (default 0.05)")
    parser.add_argument("--burst", type=int, default=1, help="frames dropped together (default 1)")
    parser.add_argument("--seed", type=integer(0), default=0, help="random seed (default 0)")
    parser.add_argument("--quiet", action="store_true")
    parser.set_defaults(func=run)


def lose_frames(log: Path, out: Path, share: float, burst: int = 1, seed: int = 0) -> tuple[int, int]:
    """Writes the copy; returns (frames read, frames kept)."""
    if not 0.0 <= share < 1.0:
        raise InputError("--share", f"{share} is not in [0, 1)")
    if burst < 1:
        raise InputError("--burst", f"{burst} is not a positive number of frames")
    if out.suffix.lower() not in READABLE_SUFFIXES:
        raise InputError(str(out), f"unsupported bus log suffix (writable: {', '.join(READABLE_SUFFIXES)})")
    frames = recorded_frames(log)
    rng = random.Random(seed)
    partial = begin(out)
    read = kept = dropping = 0
    writer = can.Logger(str(partial))
    try:
        for frame in frames:
            read += 1
            if dropping == 0 and rng.random() < share / burst:
                dropping = burst
            if dropping:
                dropping -= 1
                continue
            writer.on_message_received(frame)
            kept += 1
        writer.stop()
    except BaseException as err:
        with contextlib.suppress(OSError):
            writer.stop()
        partial.unlink(missing_ok=True)
        if isinstance(err, OSError):  # a full disk
            raise OutputError.writing(out, err) from None
        raise
    partial.replace(out)
    return read, kept


def run(args: argparse.Namespace) -> int:
    read, kept = lose_frames(args.log, args.out, args.share, args.burst, args.seed)
    if not args.quiet:
        dropped = read - kept
        share = 100 * dropped / max(read, 1)
        message = f"kept {kept} of {read} frames in {args.out} (dropped {dropped}, {share:.2f} %)"
        print(message, file=sys.stderr)
    return 0
