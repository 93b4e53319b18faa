"""``fume secure-zenoh``: install a secure zenoh bench into a folder: the shipped router and role files
(fume_hil/secure_zenoh/) with a fresh password per role, and with ``--tls`` a private certificate
authority and certificates, every link on TLS and each client's certificate required (mutual TLS).

    fume secure-zenoh --out /etc/fume --tls
    # then, from that folder's files:
    fume-emulator run --zenoh-config /etc/fume/emulator.json5 ...
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fume_hil.errors import InputError
from fume_hil.secure_zenoh import ROLES
from fume_hil.secure_zenoh.install import install


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "secure-zenoh",
        help="install a secure zenoh bench (passwords, access control, TLS)",
        description=__doc__,
    )
    parser.add_argument("--out", type=Path, required=True, help="folder to write the bench's files into")
    parser.add_argument("--tls", action="store_true", help="certificates and TLS links (needs openssl)")
    parser.add_argument("--quiet", action="store_true")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.out.exists() and (not args.out.is_dir() or any(args.out.iterdir())):
        raise InputError(
            str(args.out), "exists and is not an empty folder (a bench's keys are not overwritten)"
        )
    install(args.out, tls=args.tls)
    if not args.quiet:
        link = (
            "TLS, each client's certificate required" if args.tls else "TCP (passwords cross it in the clear)"
        )
        print(
            f"secure bench in {args.out}: router.json5 and {', '.join(ROLES)}.json5; links: {link}",
            file=sys.stderr,
        )
        print(f"start the router with: zenohd -c {args.out / 'router.json5'}", file=sys.stderr)
    return 0
