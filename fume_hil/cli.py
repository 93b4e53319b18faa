"""The one CLI contract every program shares: one module per subcommand, bad input as one line and exit 2."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from types import ModuleType


class _UsageError(Exception):
    """An option or argument argparse refused (its message names it)."""


class _OneLineParser(argparse.ArgumentParser):
    """argparse's parser, raising its complaint instead of printing the whole usage before it (the
    subcommands' parsers are of the same class, so they do too)."""

    def error(self, message: str):  # type: ignore[override]
        raise _UsageError(message)


def run_commands(prog: str, description: str, commands: Sequence[ModuleType], argv: list[str] | None) -> int:
    """Each module in ``commands`` adds its subparser (``add_parser(subparsers)``, setting ``func``); the
    chosen one runs. An option the parser refuses, or an ``InputError`` the command raises, becomes one
    line, ``<prog>: error: <where>: <problem>``, and exit status 2; an ``OutputError`` (a write that
    failed during the run) the same line and exit status 1."""
    from fume_hil.errors import InputError, OutputError

    parser = _OneLineParser(prog=prog, description=description)
    subparsers = parser.add_subparsers(dest="command", required=True)
    for command in commands:
        command.add_parser(subparsers)
    try:
        args = parser.parse_args(argv)
    except _UsageError as err:
        print(f"{prog}: error: {err} (--help lists the options)", file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except InputError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    except OutputError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 1
