"""``fume-engine``: an engine ECU on an emulated dynamometer; one module per subcommand under
:mod:`emulator.engine.commands`."""

from __future__ import annotations

import sys

from emulator.engine.commands import run
from fume_hil.cli import run_commands

COMMANDS = (run,)


def main(argv: list[str] | None = None) -> int:
    return run_commands("fume-engine", __doc__.split(";")[0], COMMANDS, argv)


if __name__ == "__main__":
    sys.exit(main())
