"""Files written under a temporary name and renamed into place when complete, so that no reader, and
no run that failed half-way, ever leaves a half-written file under the final name.

The temporary name keeps the suffix (``run.blf`` is written as ``run.part.blf``), because python-can
and Rerun choose their format by it.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import TextIO


def partial_path(path: Path) -> Path:
    return path.with_name(f"{path.stem}.part{path.suffix}")


def commit(partial: Path, path: Path) -> None:
    """Rename a completed temporary file into place (atomic on one file system)."""
    partial.replace(path)


def discard(partial: Path) -> None:
    with contextlib.suppress(FileNotFoundError):
        partial.unlink()


def write_text(path: Path, text: str) -> None:
    partial = partial_path(path)
    partial.write_text(text, encoding="utf-8")
    commit(partial, path)


class AtomicTextFile:
    """A text file written line by line under its temporary name, renamed into place on ``close``
    (or removed by ``discard``)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._partial = partial_path(path)
        self._file: TextIO = self._partial.open("w", encoding="utf-8")

    def write_line(self, line: str) -> None:
        self._file.write(line + "\n")

    def flush(self) -> None:
        """Hands what is buffered to the OS: a process killed later loses none of it (under the
        temporary name)."""
        if not self._file.closed:
            self._file.flush()

    def close(self) -> None:
        if self._file.closed:
            return
        self._file.close()
        commit(self._partial, self.path)

    def discard(self) -> None:
        if self._file.closed:
            return
        self._file.close()
        discard(self._partial)
