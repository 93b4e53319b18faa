"""Read a saved .rrd back with Rerun's own reader: rows per entity."""

from __future__ import annotations

import re
from pathlib import Path


def entity_rows(path: Path) -> dict[str, int]:
    from rerun.chunk import RrdReader

    summary = RrdReader(str(path)).store().summary()
    rows: dict[str, int] = {}
    for line in summary.splitlines():
        match = re.match(r"(\S+) rows=(\d+)", line.strip())
        if match:
            rows[match.group(1)] = rows.get(match.group(1), 0) + int(match.group(2))
    return rows
