"""``fume-emulator build-fmu``: build (or find in the cache) the built-in vehicle FMU and print its path."""

from __future__ import annotations

import argparse


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("build-fmu", help="build the built-in vehicle FMU from its C sources")
    parser.add_argument("--force", action="store_true", help="rebuild even when a cached build exists")
    parser.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from emulator.plant.builtin.build import build_fmu

    print(build_fmu(force=args.force))
    return 0
