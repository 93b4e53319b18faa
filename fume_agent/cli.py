"""``fume-agent``: one module per subcommand under :mod:`fume_agent.commands`."""

from __future__ import annotations

import sys

from fume_agent.commands import replay, run
from fume_hil.cli import run_commands


def main(argv: list[str] | None = None) -> int:
    return run_commands("fume-agent", "The FUME agent (listen-only by default)", (run, replay), argv)


if __name__ == "__main__":
    sys.exit(main())
