"""Real-time scheduling for the live loops (the emulator's frame schedule, the agent's receive loop).

On a busy machine the tail of the agent's frame-to-estimate latency is time spent waiting for a
CPU, not computing: under ``SCHED_FIFO`` a process runs as soon as its frame arrives, ahead of every
ordinary one. On the shared 2-core development machine at 80 % bus load (``python -m
tools.benchmarks.agent_load``) the agent's p99 was 6-9 ms at normal priority, 800 ms with the cores
oversubscribed (load 3.5), and 3.9 ms under SCHED_FIFO in that same oversubscribed run. Linux's RT
throttling (``/proc/sys/kernel/sched_rt_runtime_us``) still leaves ordinary processes 5 % of
each CPU, and these loops block on the bus between frames.
"""

from __future__ import annotations

import argparse
import os
import sys

from fume_hil.errors import InputError

OPTION = "--realtime-priority"


def add_realtime_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        OPTION,
        type=int,
        metavar="N",
        help="run under SCHED_FIFO at priority N (1-99; needs root, CAP_SYS_NICE or an rtprio limit, "
        "else a warning and normal priority): a shorter latency tail on a busy machine",
    )


def apply_realtime(priority: int | None, program: str) -> bool:
    """Switch this thread, and every thread it starts from now on, to SCHED_FIFO at ``priority``.

    Call it before opening sessions or recordings, so that their worker threads inherit the policy.
    Returns whether it took effect; a priority out of range is bad input (``InputError``), a
    missing permission only a warning, since the run is still valid, merely less punctual.
    """
    if priority is None:
        return False
    highest = os.sched_get_priority_max(os.SCHED_FIFO)
    if not 1 <= priority <= highest:
        raise InputError(OPTION, f"priority must be 1-{highest}, got {priority}")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        print(
            f"{program}: warning: {OPTION} {priority} not permitted (needs root, CAP_SYS_NICE or an "
            "rtprio limit); running at normal priority",
            file=sys.stderr,
        )
        return False
    return True
