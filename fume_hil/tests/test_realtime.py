"""SCHED_FIFO for the live loops: granted where the OS allows it, a warning where not, bad input refused."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest

PROBE = (
    "import os; from fume_hil.realtime import apply_realtime; "
    "print(apply_realtime(7, 'probe'), os.sched_getscheduler(0) == os.SCHED_FIFO, "
    "os.sched_getparam(0).sched_priority)"
)


def _probe(*prefix: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*prefix, sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=60)


@pytest.mark.skipif(os.geteuid() != 0, reason="SCHED_FIFO needs root or CAP_SYS_NICE")
def test_granted_switches_the_process_to_fifo_at_the_priority() -> None:
    probe = _probe()
    assert probe.stdout.split() == ["True", "True", "7"], probe.stderr
    assert probe.stderr == ""


@pytest.mark.skipif(
    os.geteuid() != 0 or shutil.which("setpriv") is None, reason="needs root and util-linux's setpriv"
)
def test_without_the_capability_it_warns_and_runs_at_normal_priority() -> None:
    probe = _probe("setpriv", "--bounding-set", "-sys_nice")  # root, less the one capability
    assert probe.returncode == 0
    assert probe.stdout.split() == ["False", "False", "0"]
    assert probe.stderr.strip() == (
        "probe: warning: --realtime-priority 7 not permitted (needs root, CAP_SYS_NICE or an rtprio "
        "limit); running at normal priority"
    )


@pytest.mark.parametrize(
    ("module", "args", "message"),
    [
        (
            "fume_agent.cli",
            ["run", "--realtime-priority", "0", "--no-zenoh", "--duration", "1"],
            "fume-agent: error: --realtime-priority: priority must be 1-99, got 0",
        ),
        (
            "emulator.cli",
            ["run", "--realtime-priority", "5", "--afap", "--record", "x.blf", "--no-zenoh"],
            "fume-emulator: error: --realtime-priority: is for a live run, not --afap",
        ),
    ],
)
def test_bad_priority_is_one_line_and_exit_2(module: str, args: list[str], message: str, tmp_path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", module, *args], capture_output=True, text=True, cwd=tmp_path, timeout=120
    )
    assert result.returncode == 2
    assert result.stderr.strip() == message
    assert list(tmp_path.iterdir()) == []  # nothing written
