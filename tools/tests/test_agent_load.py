"""The /proc CPU reader the agent-load benchmark rests on, against the interpreter's own account."""

from __future__ import annotations

import os
import time

from tools.benchmarks.agent_load import cpu_seconds


def test_cpu_seconds_follows_process_time():
    before, process_before = cpu_seconds(os.getpid()), time.process_time()
    while time.process_time() - process_before < 0.3:
        pass
    burnt = cpu_seconds(os.getpid()) - before
    # Clock ticks are 10 ms; the interpreter's other threads may add a little.
    assert abs(burnt - (time.process_time() - process_before)) < 0.05
