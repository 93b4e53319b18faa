"""``fume``: the project's user-facing tools, one module per subcommand."""

from __future__ import annotations

import argparse
import sys

from fume_hil.errors import InputError
from tools import dashboard, demo, lose_frames, record, replay, tvr
from tools.accept import command as accept


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fume", description=__doc__)
    subparsers = parser.add_subparsers(dest="command", required=True)
    for command in (demo, tvr, record, replay, dashboard, lose_frames, accept):
        command.add_parser(subparsers)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except InputError as err:
        print(f"fume: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
