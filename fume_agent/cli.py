"""``fume-agent``: one module per subcommand under :mod:`fume_agent.commands`."""

from __future__ import annotations

import argparse
import sys

from fume_agent.commands import replay, run
from fume_hil.errors import InputError


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fume-agent", description="The FUME agent (listen-only by default)")
    subparsers = parser.add_subparsers(dest="command", required=True)
    for command in (run, replay):
        command.add_parser(subparsers)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except InputError as err:
        print(f"fume-agent: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
