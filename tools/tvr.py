"""``fume tvr``: total-variation regularized differentiation of a signal, in batch.

From a CSV column (``fume tvr speed.csv --column speed_mps``) or a decoded bus-log signal
(``fume tvr run.blf --signal CCVS1.WheelBasedVehicleSpeed``), write time, value, the TVR-smoothed
value and its derivative as CSV. Units: as the input (km/h from CCVS1 gives km/h/s).
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
from pathlib import Path

import numpy as np

from fume_agent.tvr import DEFAULT_ALPHA, DEFAULT_EPS, tvr_diff
from fume_hil.errors import InputError, read_text
from fume_hil.options import integer, number, output_file
from fume_hil.streams import AtomicTextFile

LOG_SUFFIXES = (".blf", ".asc", ".log", ".mf4", ".trc")
UNIFORM_TOLERANCE = 0.01  # sample intervals may differ from the median by 1 % (CSV input)


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("tvr", help="TV-regularized derivative of a signal", description=__doc__)
    parser.add_argument("input", type=Path, help="a CSV file or a bus log")
    parser.add_argument("--column", help="CSV: the column to differentiate (default: the second)")
    parser.add_argument("--time-column", help="CSV: the time column in seconds (default: the first)")
    parser.add_argument("--signal", default="CCVS1.WheelBasedVehicleSpeed", help="bus log: GROUP.SIGNAL")
    parser.add_argument("--out", type=output_file, help="output CSV (default: INPUT stem + .tvr.csv)")
    parser.add_argument(
        "--alpha",
        type=number(above=0.0),
        default=DEFAULT_ALPHA,
        help=f"regularization (default {DEFAULT_ALPHA})",
    )
    parser.add_argument(
        "--eps", type=number(above=0.0), default=DEFAULT_EPS, help=f"smoothing of |.| (default {DEFAULT_EPS})"
    )
    parser.add_argument("--max-iter", type=integer(1), default=200)
    parser.add_argument("--quiet", action="store_true")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.input.suffix.lower() in LOG_SUFFIXES:
        t, y = _from_log(args.input, args.signal)
        t, y = _resample(t, y)
    else:
        t, y = _from_csv(args.input, args.column, args.time_column)
    dt = float(np.median(np.diff(t)))
    if not args.quiet:
        print(f"{args.input}: {t.size} samples at {dt:g} s", file=sys.stderr)
    report = None if args.quiet or t.size < 20_000 else _report_progress
    try:
        result = tvr_diff(y, dt, args.alpha, args.eps, max_iter=args.max_iter, progress=report)
    except ValueError as err:
        raise InputError(str(args.input), str(err)) from None
    out = args.out or args.input.with_name(args.input.stem + ".tvr.csv")
    sink = AtomicTextFile(out)
    sink.write_line("time_s,value,smoothed,derivative")
    for row in zip(t, y, result.smoothed, result.derivative, strict=True):
        sink.write_line(",".join(f"{x:.9g}" for x in row))
    sink.close()
    if not args.quiet:
        state = "converged" if result.converged else "did NOT converge (raise --max-iter)"
        print(f"{state} in {result.iterations} iterations; wrote {out}", file=sys.stderr)
    return 0 if result.converged else 1


def _report_progress(iteration: int, change: float) -> None:
    print(f"  iteration {iteration:3d}: relative change {change:.2e}", file=sys.stderr, flush=True)


def _from_csv(path: Path, column: str | None, time_column: str | None) -> tuple[np.ndarray, np.ndarray]:
    text = read_text(path, "CSV file", encoding="utf-8-sig")
    rows = list(csv.reader(io.StringIO(text)))
    if len(rows) < 2:
        raise InputError(str(path), "no data rows")
    header = [name.strip() for name in rows[0]]
    if len(header) < 2:
        raise InputError(f"{path}:1", "needs a time column and a value column")
    time_index = _column(path, header, time_column, 0)
    value_index = _column(path, header, column, 1)
    t, y = [], []
    for line, row in enumerate(rows[1:], 2):
        if not row:
            continue
        try:
            t.append(float(row[time_index]))
            y.append(float(row[value_index]))
        except (ValueError, IndexError):
            raise InputError(f"{path}:{line}", "not a number in the time or value column") from None
        if not (math.isfinite(t[-1]) and math.isfinite(y[-1])):
            raise InputError(f"{path}:{line}", "the time or the value is not finite")
    t_arr = np.asarray(t)
    steps = np.diff(t_arr)
    if np.any(steps <= 0):
        line = int(np.flatnonzero(steps <= 0)[0]) + 3
        raise InputError(f"{path}:{line}", "time does not increase")
    median = float(np.median(steps))
    if np.any(np.abs(steps - median) > UNIFORM_TOLERANCE * median):
        raise InputError(
            str(path), f"not uniformly sampled (median interval {median:g} s); resample it first"
        )
    return t_arr, np.asarray(y)


def _column(path: Path, header: list[str], name: str | None, default: int) -> int:
    if name is None:
        return default
    if name not in header:
        raise InputError(f"{path}:1", f"no column {name!r} (columns: {', '.join(header)})")
    return header.index(name)


def _from_log(path: Path, signal: str) -> tuple[np.ndarray, np.ndarray]:
    from fume_agent.bus_input import recorded_frames
    from fume_agent.decoder import J1939Decoder

    group, _, name = signal.partition(".")
    decoder = J1939Decoder(wanted={group})
    t, y = [], []
    for frame in recorded_frames(path):
        decoded = decoder.feed(frame)
        if decoded is not None and decoded.name == group:
            if name not in decoded.values:
                raise InputError("--signal", f"{group} has no signal {name!r}")
            value = decoded.values[name]
            if value is not None and (not t or decoded.timestamp > t[-1]):
                t.append(decoded.timestamp)
                y.append(value)
    if len(t) < 5:
        raise InputError(str(path), f"fewer than 5 valid {signal} samples")
    return np.asarray(t), np.asarray(y)


def _resample(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bus frames arrive with jitter and the odd gap: put them on the group's nominal grid."""
    period = float(np.median(np.diff(t)))
    grid = t[0] + period * np.arange(round((t[-1] - t[0]) / period) + 1)
    return grid, np.interp(grid, t, y)
