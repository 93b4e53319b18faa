"""``fume-emulator``: one module per subcommand under :mod:`emulator.commands`."""

from __future__ import annotations

import argparse
import sys

from emulator.commands import build_fmu, run
from fume_hil.errors import InputError

COMMANDS = (run, build_fmu)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fume-emulator", description=__doc__.split(":")[0])
    subparsers = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add_parser(subparsers)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except InputError as err:
        print(f"fume-emulator: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
