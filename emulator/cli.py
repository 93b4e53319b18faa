"""``fume-emulator``: one module per subcommand under :mod:`emulator.commands`."""

from __future__ import annotations

import sys

from emulator.commands import build_fmu, run
from fume_hil.cli import run_commands

COMMANDS = (run, build_fmu)


def main(argv: list[str] | None = None) -> int:
    return run_commands("fume-emulator", __doc__.split(":")[0], COMMANDS, argv)


if __name__ == "__main__":
    sys.exit(main())
