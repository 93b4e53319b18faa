"""The one exception type that user-facing commands turn into a one-line message and exit status 2."""

import json
from pathlib import Path
from typing import Any


class InputError(ValueError):
    """Bad user input: a file, field, frame or option. ``str(err)`` is the whole one-line message."""

    def __init__(self, where: str, problem: str) -> None:
        super().__init__(f"{where}: {problem}")
        self.where = where
        self.problem = problem


def read_json(path: Path, what: str) -> Any:
    """A user's JSON file, parsed, or an InputError naming it when it cannot be read or is not JSON."""
    text = read_text(path, what)  # its InputError is a ValueError too: not to be caught below
    try:
        return json.loads(text)
    except ValueError as err:
        raise InputError(str(path), f"not JSON ({err})") from None


def read_text(path: Path, what: str, encoding: str = "utf-8") -> str:
    """A user's text file, or an InputError naming it when it is missing, unreadable or not text."""
    try:
        return path.read_text(encoding=encoding)
    except OSError as err:
        raise InputError(str(path), f"cannot read {what} ({err.strerror or err})") from None
    except UnicodeDecodeError as err:
        raise InputError(str(path), f"cannot read {what} (not UTF-8 text: byte {err.start})") from None
