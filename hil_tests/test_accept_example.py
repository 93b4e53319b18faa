"""Issue 7: ``fume accept`` on the shipped example suite passes and writes every report file (three whole
cycles recorded --afap and replayed: a few minutes on two cores)."""

import subprocess
import sys
import xml.etree.ElementTree as ET

from tools.accept.suite import load_suite


def test_the_example_suite_passes_with_every_report(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "tools.cli", "accept", "example", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    print(result.stderr)
    assert result.returncode == 0, result.stderr
    assert "3 of 3 cases passed" in result.stderr
    testsuite = ET.parse(tmp_path / "junit.xml").getroot().find("testsuite")
    assert (
        testsuite.get("tests") == "3" and testsuite.get("failures") == "0" and testsuite.get("errors") == "0"
    )
    assert (tmp_path / "report.md").read_text().count("| pass |") == 3
    html = (tmp_path / "report.html").read_text()
    for case in load_suite("example").cases:
        for suffix in (".png", ".rrd", ".blf", ".truth.jsonl", ".estimates.jsonl"):
            assert (tmp_path / "cases" / f"{case.id}{suffix}").stat().st_size > 0
        assert f'<img src="cases/{case.id}.png"' in html
