"""The benchmarks' case runner: a case whose subprocess fails is reported with its error, the rest kept."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from tools.benchmarks import run_cases
from tools.processes import record_afap


def _case(kind: str, folder: str) -> dict[str, str]:
    if kind == "emulator":  # record_afap captures text
        record_afap(Path(folder) / "x.blf", "--vehicle", "no_such_truck")
    elif kind == "bytes":  # a bare subprocess.run captures bytes
        subprocess.run(
            [sys.executable, "-c", "raise SystemExit('broken replay')"], check=True, capture_output=True
        )
    return {"case": kind}


def test_a_failing_case_is_reported_with_its_stderr_and_the_others_kept(tmp_path, capsys):
    results = run_cases("case", _case, [("emulator",), ("bytes",), ("fine",)], str(tmp_path), 2)
    assert results == [{"case": "fine"}]
    progress = capsys.readouterr().err
    assert "('emulator',) FAILED:" in progress and "no_such_truck" in progress
    assert "('bytes',) FAILED: broken replay" in progress
