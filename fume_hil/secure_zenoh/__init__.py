"""The project's secure zenoh configuration: a router that authenticates every node by user and
password and lets each role reach only its own key expressions (see README.md)."""

from importlib.resources import files
from pathlib import Path

ROLES = ("emulator", "agent", "viewer")
PASSWORD_PLACEHOLDER = "change-me"


def config_path(name: str) -> Path:
    """``router`` or one of :data:`ROLES`: the shipped JSON5 file."""
    return Path(str(files(__package__) / f"{name}.json5"))
