"""The one CLI contract every program shares: one module per subcommand, bad input as one line and exit 2."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from types import ModuleType


def run_commands(prog: str, description: str, commands: Sequence[ModuleType], argv: list[str] | None) -> int:
    """Each module in ``commands`` adds its subparser (``add_parser(subparsers)``, setting ``func``); the
    chosen one runs, and an ``InputError`` it raises becomes ``<prog>: error: <where>: <problem>``."""
    from fume_hil.errors import InputError

    parser = argparse.ArgumentParser(prog=prog, description=description)
    subparsers = parser.add_subparsers(dest="command", required=True)
    for command in commands:
        command.add_parser(subparsers)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except InputError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
