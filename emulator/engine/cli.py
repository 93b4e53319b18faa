"""``fume-engine``: an engine ECU on an emulated dynamometer; one module per subcommand under
:mod:`emulator.engine.commands`."""

from __future__ import annotations

import argparse
import sys

from emulator.engine.commands import run
from fume_hil.errors import InputError

COMMANDS = (run,)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fume-engine", description=__doc__.split(";")[0])
    subparsers = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add_parser(subparsers)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except InputError as err:
        print(f"fume-engine: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
