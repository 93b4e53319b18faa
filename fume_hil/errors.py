"""The exception types that user-facing commands turn into one line: bad input (exit status 2) and an
output that could not be written during the run (exit status 1)."""

from __future__ import annotations

import json
import stat
from pathlib import Path
from typing import Any


class InputError(ValueError):
    """Bad user input: a file, field, frame or option. ``str(err)`` is the whole one-line message."""

    def __init__(self, where: str, problem: str) -> None:
        super().__init__(f"{where}: {problem}")
        self.where = where
        self.problem = problem


class OutputError(OSError):
    """An output that failed during the run (a full disk): ``str(err)`` is the whole one-line message,
    naming the file and what was kept of it."""

    def __init__(self, where: str, problem: str) -> None:
        super().__init__(f"{where}: {problem}")
        self.where = where
        self.problem = problem

    @classmethod
    def writing(cls, path: object, err: OSError, then: str = "") -> OutputError:
        """``err``, met writing ``path``, as one line ("cannot write (No space left on device)"), with
        what ``then`` became of the output; an OutputError already is one."""
        if isinstance(err, OutputError):
            return err
        return cls(str(path), f"cannot write ({err.strerror or err})" + (f"; {then}" if then else ""))


def read_json(path: Path, what: str) -> Any:
    """A user's JSON file, parsed, or an InputError naming it when it cannot be read or is not JSON."""
    text = read_text(path, what)  # its InputError is a ValueError too: not to be caught below
    try:
        return json.loads(text)
    except ValueError as err:
        raise InputError(str(path), f"not JSON ({err})") from None


# The largest text file a program reads whole (a 10-million-row cycle, 174 MB, took 3 GB to read).
MAX_TEXT_BYTES = 64 * 1024 * 1024


def regular_file(path: Path, what: str) -> None:
    """An InputError naming ``path`` unless it is a regular file (a FIFO would hang the reader, a device
    such as /dev/zero read without end)."""
    try:
        mode = path.stat().st_mode
    except OSError as err:
        raise InputError(str(path), f"cannot read {what} ({err.strerror or err})") from None
    if not stat.S_ISREG(mode):
        kind = (
            "a directory" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode) else "a device or socket"
        )
        raise InputError(str(path), f"cannot read {what} (not a regular file: {kind})")


def read_text(path: Path, what: str, encoding: str = "utf-8") -> str:
    """A user's text file, or an InputError naming it when it is missing, not a regular file, larger
    than MAX_TEXT_BYTES, unreadable or not text."""
    regular_file(path, what)
    try:
        with path.open("rb") as file:
            data = file.read(MAX_TEXT_BYTES + 1)
    except OSError as err:
        raise InputError(str(path), f"cannot read {what} ({err.strerror or err})") from None
    if len(data) > MAX_TEXT_BYTES:
        raise InputError(str(path), f"cannot read {what} (larger than {MAX_TEXT_BYTES // 2**20} MiB)")
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as err:
        raise InputError(str(path), f"cannot read {what} (not UTF-8 text: byte {err.start})") from None
