"""``fume``: the project's user-facing tools, one module per subcommand."""

from __future__ import annotations

import sys

from fume_hil.cli import run_commands
from tools import dashboard, demo, lose_frames, record, replay, tvr
from tools.accept import command as accept


def main(argv: list[str] | None = None) -> int:
    return run_commands("fume", __doc__, (demo, tvr, record, replay, dashboard, lose_frames, accept), argv)


if __name__ == "__main__":
    sys.exit(main())
