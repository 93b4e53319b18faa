"""Writes the bad-input table of docs/reliability.md: every case of hil_tests/test_bad_input.py run as the
test runs it, with the one line the user gets. The test checks each case's line against the table, so a
message that changes fails it until the page is written again:

    python -m hil_tests.catalogue_page
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import tempfile
from pathlib import Path

PAGE = Path(__file__).parents[1] / "docs" / "reliability.md"
BEGIN, END = "<!-- bad-input table: python -m hil_tests.catalogue_page -->", "<!-- end of bad-input table -->"
ROW = re.compile(r"^\| `(?P<id>[^`]+)` \| .* \| `(?P<line>.*)` \|$")


def as_catalogued(line: str, folder: Path) -> str:
    """A case's line as the page shows it: its temporary folder left out (``in/cycle.csv``)."""
    return line.replace(f"{folder}{os.sep}", "")


def catalogue() -> dict[str, str]:
    """The page's table: each case's id and the line it gets."""
    text = PAGE.read_text(encoding="utf-8")
    table = text[text.index(BEGIN) : text.index(END)]
    rows = (ROW.match(line) for line in table.splitlines())
    return {row["id"]: row["line"].replace("\\|", "|") for row in rows if row}


def _command(case) -> str:
    from hil_tests.test_bad_input import AGENT_OUTPUTS, EMULATOR_OUTPUTS

    args = list(case.args)
    for outputs in (EMULATOR_OUTPUTS, AGENT_OUTPUTS):
        if tuple(args[-len(outputs) :]) == outputs:
            args = args[: -len(outputs)]
    shown = " ".join(arg.replace("{in}", case.name).replace("{out}/", "") for arg in args)
    return f"{case.program} {shown}".replace("|", "\\|")


def main() -> int:
    from hil_tests.test_bad_input import CASES, _run

    rows = ["| case | command (outputs left out) | what the user gets, exit status 2 |", "|---|---|---|"]
    for case in CASES:
        with tempfile.TemporaryDirectory() as folder, contextlib.chdir(folder):
            code, lines, _, _ = _run(case, Path(folder))
            if code != 2 or len(lines) != 1:
                print(f"{case.id}: exit {code}, {len(lines)} lines: not catalogued", file=sys.stderr)
                return 1
            line = as_catalogued(lines[0], Path(folder)).replace("|", "\\|")
        rows.append(f"| `{case.id}` | `{_command(case)}` | `{line}` |")
    text = PAGE.read_text(encoding="utf-8")
    start, end = text.index(BEGIN) + len(BEGIN), text.index(END)
    from fume_hil import atomic

    atomic.write_text(PAGE, text[:start] + "\n" + "\n".join(rows) + "\n" + text[end:])
    print(f"{PAGE}: {len(CASES)} cases", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
