"""``fume accept SUITE``: run an acceptance suite and report it.

Each case (vehicle, cycle, payload, fault scenario) is recorded as fast as possible and replayed through
the agent (``--afap``, the default, in parallel) or run live in real time (``--live``, one at a time), and
judged against the suite's pass criteria. Writes junit.xml, report.md and report.html into ``--out``,
and per case a PNG of estimate against truth, a Rerun recording and the streams (in ``cases/``). Exit
status 0 when every criterion of every case passes, 1 otherwise, 2 for a bad suite.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from fume_hil.options import integer
from tools.accept.html import write_html
from tools.accept.junit import write_junit
from tools.accept.markdown import write_markdown
from tools.accept.runner import run_suite
from tools.accept.suite import load_suite

CASES_FOLDER = "cases"


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "accept", help="run an acceptance suite, write JUnit, Markdown and HTML reports", description=__doc__
    )
    parser.add_argument("suite", help="a suite .toml path, or a shipped suite's name (example)")
    parser.add_argument("--out", type=Path, help="folder for the reports (default runs/accept/<suite>)")
    parser.add_argument(
        "--jobs", type=integer(1), help="cases at a time with --afap (default and cap: the cores available)"
    )
    parser.add_argument(
        "--realism",
        choices=("ideal", "typical", "harsh"),
        help="run every case on this emulator realism level (default: each case's, typical unless it says)",
    )
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument(
        "--afap", action="store_true", help="record each case as fast as possible and replay it (default)"
    )
    mode.add_argument("--live", action="store_true", help="real-time emulator and agent on a live bus")
    parser.set_defaults(func=run)


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def run(args: argparse.Namespace) -> int:
    suite = load_suite(args.suite, args.realism)
    jobs = min(args.jobs or _cores(), _cores())
    out = args.out or Path("runs/accept") / suite.name
    mode = "live" if args.live else "afap"
    at_a_time = "one at a time" if args.live else f"up to {min(jobs, len(suite.cases))} at a time"
    print(
        f"suite {suite.name}: {len(suite.cases)} case{'s' if len(suite.cases) != 1 else ''}, {mode}, "
        f"{at_a_time}, into {out}/",
        file=sys.stderr,
        flush=True,
    )
    results = run_suite(suite, out / CASES_FOLDER, jobs, args.live, sys.stderr)
    write_junit(out / "junit.xml", suite, results, CASES_FOLDER)
    write_markdown(out / "report.md", suite, results, mode, CASES_FOLDER)
    write_html(out / "report.html", suite, results, mode, CASES_FOLDER)
    passed = sum(result.passed for result in results)
    print(
        f"{passed} of {len(results)} cases passed; reports in {out}/: junit.xml, report.md, report.html",
        file=sys.stderr,
    )
    for result in results:
        if not result.passed:
            print(f"failed: {result.case.label}: {result.describe()}", file=sys.stderr)
    return 0 if passed == len(results) else 1
