"""``fume``: the project's user-facing tools, one module per subcommand."""

from __future__ import annotations

import sys

from fume_hil.cli import run_commands
from tools import dashboard, demo, lose_frames, record, replay, secure_zenoh, tvr
from tools.accept import command as accept
from tools.bus_profile import command as bus_profile


def main(argv: list[str] | None = None) -> int:
    commands = (demo, tvr, record, replay, dashboard, lose_frames, accept, bus_profile, secure_zenoh)
    return run_commands("fume", __doc__, commands, argv)


if __name__ == "__main__":
    sys.exit(main())
