"""Files written under a temporary name and renamed into place when complete, so that no reader, and
no run that failed half-way, ever leaves a half-written file under the final name.

The temporary name is the process's own (``run.blf`` is written as ``run.part-4242.blf``): two runs
given the same output never write into one file, and a restarted run never overwrites what a killed
one left, which stays and is said so when the next run opens that output (``begin``). The suffix is
kept, because python-can and Rerun choose their format by it.

A write that fails during the run (a full disk) raises ``OutputError``: one line naming the file.
"""

from __future__ import annotations

import contextlib
import glob
import os
import re
import sys
from pathlib import Path

from fume_hil.errors import OutputError

# The text buffered before it is handed to the OS (as much as Python's own buffer; flush hands it over).
BUFFER_BYTES = 8 * 1024
_PID = re.compile(r"\.part-(\d+)$")


def partial_path(path: Path) -> Path:
    return path.with_name(f"{path.stem}.part-{os.getpid()}{path.suffix}")


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    return True


def leftovers(path: Path) -> list[Path]:
    """What runs that did not finish left for ``path``: temporary files of processes no longer running."""
    pattern = f"{glob.escape(path.stem)}.part-*{glob.escape(path.suffix)}"
    found = []
    for candidate in sorted(path.parent.glob(pattern)):
        match = _PID.search(candidate.name.removesuffix(path.suffix))
        if match and int(match[1]) != os.getpid() and not _running(int(match[1])):
            found.append(candidate)
    return found


def begin(path: Path) -> Path:
    """The temporary name to write ``path`` under; a line on stderr for each file an unfinished run
    left for it (kept as it is: it may be all there is of that run)."""
    for leftover in leftovers(path):
        print(f"note: kept {leftover}, left by a run that did not finish", file=sys.stderr)
    return partial_path(path)


def commit(partial: Path, path: Path) -> None:
    """Rename a completed temporary file into place (atomic on one file system)."""
    partial.replace(path)


def discard(partial: Path) -> None:
    with contextlib.suppress(FileNotFoundError):
        partial.unlink()


def write_text(path: Path, text: str) -> None:
    partial = begin(path)
    try:
        partial.write_text(text, encoding="utf-8")
    except OSError as err:
        discard(partial)
        raise OutputError.writing(path, err) from None
    commit(partial, path)


class AtomicTextFile:
    """A text file written line by line under its temporary name, renamed into place on ``close``
    (or removed by ``discard``).

    Lines are buffered here and handed to the OS whole, so when the disk fills the file is cut back to
    its last whole line, closed, and kept under its temporary name; ``OutputError`` says so (and the
    object writes nothing more)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.lines = 0  # handed to the OS
        self.failed: OutputError | None = None
        self._partial = begin(path)
        self._file = self._partial.open("wb", buffering=0)
        self._buffer: list[bytes] = []
        self._buffered = 0
        self._buffered_lines = 0
        self._written = 0  # bytes on disk, all whole lines

    def write_line(self, line: str) -> None:
        if self.failed is not None:
            return
        data = (line + "\n").encode()
        self._buffer.append(data)
        self._buffered += len(data)
        self._buffered_lines += 1
        if self._buffered >= BUFFER_BYTES:
            self.flush()

    def flush(self) -> None:
        """Hands what is buffered to the OS: a process killed later loses none of it (under the
        temporary name)."""
        if self._file.closed or not self._buffer:
            return
        data = b"".join(self._buffer)
        self._buffer, self._buffered = [], 0
        try:
            view = memoryview(data)
            while view:
                view = view[self._file.write(view) or 0 :]
        except OSError as err:
            self._fail(err)
        self._written += len(data)
        self.lines += self._buffered_lines
        self._buffered_lines = 0

    def _fail(self, err: OSError) -> None:
        with contextlib.suppress(OSError):
            os.ftruncate(self._file.fileno(), self._written)  # back to the last whole line
        with contextlib.suppress(OSError):
            self._file.close()
        kept = f"the {self.lines} lines written before are kept in {self._partial}"
        self.failed = OutputError.writing(self.path, err, kept)
        raise self.failed

    def close(self) -> None:
        if self._file.closed:
            return
        self.flush()
        self._file.close()
        commit(self._partial, self.path)

    def keep(self) -> None:
        """Closes the file under its temporary name (the run that wrote it stopped short)."""
        if self._file.closed:
            return
        with contextlib.suppress(OutputError):
            self.flush()
        if not self._file.closed:
            self._file.close()

    def discard(self) -> None:
        if self._file.closed:
            return
        self._file.close()
        discard(self._partial)
