"""Where the agent's frames come from: a live bus (listen-only) or a recording, as ``can.Message``s."""

from __future__ import annotations

import datetime
import io
import math
import struct
import threading
import zlib
from collections.abc import Callable, Iterable, Iterator
from itertools import islice
from pathlib import Path
from typing import BinaryIO

import can

from fume_hil.bus import Receiver, kernel_drops, open_bus
from fume_hil.errors import InputError, regular_file

READABLE_SUFFIXES = (".blf", ".asc", ".log", ".csv", ".mf4", ".trc")
TEXT_SUFFIXES = (".asc", ".log", ".csv", ".trc")  # one frame per line, each line ended
# Frames a logger stamped out of order by less than this (several channels, one clock) are not a reset.
MAX_CLOCK_REVERSAL_S = 0.05
# What a damaged log makes a reader raise: the struct and zlib modules' errors are neither of the others.
_DAMAGE = (ValueError, EOFError, IndexError, struct.error, zlib.error)


class LiveFrames:
    """Frames as they arrive; ``None`` when a poll interval passes without one (so the caller can notice
    a silent bus) or when what arrived was no frame (counted in ``unreadable``). The agent only ever
    reads: it never calls ``send``."""

    def __init__(
        self,
        spec: str | None,
        stop: threading.Event,
        poll_s: float = 0.2,
        on_open: Callable[[], None] | None = None,
    ) -> None:
        """``on_open`` is called once the bus is open: from then on no frame is missed."""
        self.spec = spec
        self.stop = stop
        self.poll_s = poll_s
        self.on_open = on_open
        self._receiver: Receiver | None = None
        self._drops_at_open: int | None = None
        self._drops_at_close: int | None = None

    @property
    def unreadable(self) -> int:
        return 0 if self._receiver is None else self._receiver.unreadable

    @property
    def kernel_drops(self) -> int | None:
        """Frames the kernel dropped before the agent read them, since the bus opened (None: the
        transport keeps no count)."""
        if self._receiver is None or self._drops_at_open is None:
            return None
        now = kernel_drops(self._receiver.bus) if self._drops_at_close is None else self._drops_at_close
        return None if now is None else now - self._drops_at_open

    def __iter__(self) -> Iterator[can.Message | None]:
        self._receiver = receiver = Receiver(open_bus(self.spec))
        self._drops_at_open = kernel_drops(receiver.bus)
        if self.on_open is not None:
            self.on_open()
        try:
            while not self.stop.is_set():
                yield receiver.recv(self.poll_s)
        finally:
            self._drops_at_close = kernel_drops(receiver.bus)  # the socket's count goes with it
            receiver.bus.shutdown()


def recorded_frames(path: Path) -> Iterator[can.Message]:
    """Frames of a bus log in file order; the reader is chosen by suffix, as python-can does.

    The file is checked and opened here, before any frame is asked for, so bad input fails early.
    """
    if path.suffix.lower() not in READABLE_SUFFIXES:
        raise InputError(str(path), f"unsupported bus log suffix (readable: {', '.join(READABLE_SUFFIXES)})")
    if not path.exists():
        raise InputError(str(path), "no such recording")
    regular_file(path, "recording")
    if path.stat().st_size == 0:
        raise InputError(str(path), "cannot open recording (empty file)")
    if path.suffix.lower() in TEXT_SUFFIXES and not _ends_a_line(path):
        # Cut mid-line, the last frame may still parse, with fewer data bytes than were sent.
        raise InputError(str(path), "recording is damaged: its last line is cut short (no line end)")
    if path.suffix.lower() == ".blf":
        try:
            file = path.open("rb")
        except OSError as err:
            raise InputError(str(path), f"cannot open recording ({err})") from None
        try:
            start = _blf_header(file)
        except _DAMAGE as err:
            file.close()
            raise InputError(str(path), f"cannot open recording ({err})") from None
        return _in_time_order(path, _blf_frames(path, file, start))
    try:
        reader = can.LogReader(str(path))
    except (OSError, *_DAMAGE) as err:
        raise InputError(str(path), f"cannot open recording ({err})") from None
    return _in_time_order(path, _read_all(path, reader, reader))


def _in_time_order(path: Path, frames: Iterator[can.Message]) -> Iterator[can.Message]:
    """``frames``, refused where the recording's clock goes back (a clock reset: the agent, which judges
    a recording as it would a live bus, would take all that follows for the past and estimate nothing)."""
    latest = -math.inf
    for index, frame in enumerate(frames):
        if frame.timestamp < latest - MAX_CLOCK_REVERSAL_S:
            raise InputError(
                f"{path}: frame {index}",
                f"the clock goes back {latest - frame.timestamp:.3f} s (from {latest:.3f} to "
                f"{frame.timestamp:.3f}): split the recording where its clock was reset",
            )
        latest = max(latest, frame.timestamp)
        yield frame


def _ends_a_line(path: Path) -> bool:
    try:
        with path.open("rb") as file:
            file.seek(-1, 2)
            return file.read(1) in (b"\n", b"\r")
    except OSError as err:
        raise InputError(str(path), f"cannot open recording ({err.strerror or err})") from None


def _read_all(path: Path, frames: Iterable[can.Message], reader: can.MessageReader) -> Iterator[can.Message]:
    try:
        yield from frames
    except _DAMAGE as err:
        # A log cut short (a recorder killed mid-write) ends where its readable part ends.
        raise InputError(str(path), f"recording is damaged after the readable part ({err})") from None
    finally:
        reader.stop()


# --- BLF ------------------------------------------------------------------------------------------
# python-can's BLF reader costs more per frame than the agent's decoding, so the logs our recorder
# writes (python-can's BLFWriter: log containers of classic CAN_MESSAGE objects, nanosecond ticks)
# are read here. At the first object of any other kind the file is handed to python-can, which skips
# the frames already read, so every BLF reads exactly as python-can reads it (tested), only faster.
#
# File header: "LOGG", its size (u32), ..., the start time as a SYSTEMTIME at byte 40. Then objects,
# each followed by (size % 4) padding bytes: "LOBJ", header size (u16), header version (u16), object
# size (u32), object type (u32), and for version 1 headers: flags (u32: the tick unit), client index
# (u16), object version (u16), ticks since the start time (u64). A log container (an object with no
# further header) holds the compression method (u16) at byte 16 and the packed objects from byte 32;
# objects run on from one container into the next.
_FILE_HEADER = struct.Struct("<4sI")
_SYSTEMTIME = struct.Struct("<8H")  # year, month, weekday, day, hour, minute, second, millisecond
_START_TIME_AT = 40
_OBJECT = struct.Struct("<4sHHII")
_LOG_CONTAINER = 10
_CONTAINER_HEADER = 32
_NO_COMPRESSION, _ZLIB = 0, 2
# A CAN_MESSAGE (type 1) as python-can writes it: a 48-byte object with a version 1 header and
# nanosecond ticks (flags 2), so the first 20 bytes are always these. Its fields from byte 24: the
# ticks, channel (u16, from 1), flags (u8: 0x01 transmitted, 0x80 remote), DLC (u8), identifier (u32,
# bit 31 set for 29 bits) and 8 data bytes.
_CAN_MESSAGE_START = b"LOBJ" + struct.pack("<HHIII", 32, 1, 48, 1, 2)
_CAN_MESSAGE = struct.Struct("<24xQHBBI8s")


class _Damaged(Exception):
    """The rest of the log cannot be read."""


class _Foreign(Exception):
    """An object this reader leaves to python-can."""


def _blf_header(file: BinaryIO) -> float:
    """Reads the file header, leaving ``file`` at the first object; returns the start time the ticks
    count from (s since the epoch, UTC)."""
    head = file.read(_START_TIME_AT + _SYSTEMTIME.size)
    if not head.startswith(b"LOGG"):
        raise ValueError("not a BLF file")
    if len(head) < _START_TIME_AT + _SYSTEMTIME.size:
        raise ValueError("the file header is cut short")
    _, size = _FILE_HEADER.unpack_from(head)
    file.seek(size)
    year, month, _, day, hour, minute, second, millisecond = _SYSTEMTIME.unpack_from(head, _START_TIME_AT)
    try:
        start = datetime.datetime(
            year, month, day, hour, minute, second, millisecond * 1000, tzinfo=datetime.UTC
        ).timestamp()
    except ValueError:  # no start time (zeros): the ticks are the timestamps
        start = 0.0
    return start


def _blf_frames(path: Path, file: BinaryIO, start: float) -> Iterator[can.Message]:
    count = 0
    try:
        with file:
            data, offset = b"", 0
            for unpacked in _blf_containers(file):
                data = data[offset:] + unpacked if offset < len(data) else unpacked
                offset, end = 0, len(data)
                while data.startswith(_CAN_MESSAGE_START, offset) and offset + _CAN_MESSAGE.size <= end:
                    ticks, channel, flags, dlc, can_id, payload = _CAN_MESSAGE.unpack_from(data, offset)
                    # Positional, twice as fast as by keyword: timestamp, arbitration_id, is_extended_id,
                    # is_remote_frame, is_error_frame, channel, dlc, data, is_fd, is_rx.
                    yield can.Message(
                        ticks / 1e9 + start,
                        can_id & 0x1FFFFFFF,
                        (can_id & 0x80000000) != 0,
                        (flags & 0x80) != 0,
                        False,
                        channel - 1,
                        dlc,
                        payload[:dlc],
                        False,
                        not flags & 0x01,
                    )
                    count += 1
                    offset += _CAN_MESSAGE.size
                _check_continued(data, offset)
            if offset < len(data):
                raise _Damaged("the last object is cut short")
    except _Foreign:
        reader = can.BLFReader(str(path))
        yield from _read_all(path, islice(reader, count, None), reader)
    except (_Damaged, *_DAMAGE) as err:
        raise InputError(str(path), f"recording is damaged after the readable part ({err})") from None


def _check_continued(data: bytes, offset: int) -> None:
    """Where the CAN messages stop: the end of the data, or an object the next container completes."""
    if offset + _OBJECT.size > len(data):
        return
    signature, header_size, _, size, _ = _OBJECT.unpack_from(data, offset)
    if signature != b"LOBJ" or header_size < _OBJECT.size or size < header_size:
        raise _Damaged("no object where one should start")
    if offset + size <= len(data):
        raise _Foreign


def _blf_containers(file: BinaryIO) -> Iterator[bytes]:
    """The unpacked contents of each log container; a container cut short gives what it can."""
    while head := file.read(_OBJECT.size):
        if len(head) < _OBJECT.size:
            raise _Damaged("an object header is cut short")
        signature, _, _, size, kind = _OBJECT.unpack(head)
        if signature != b"LOBJ" or size < _OBJECT.size:
            raise _Damaged("no object where one should start")
        if kind != _LOG_CONTAINER:
            raise _Foreign
        body = file.read(size - _OBJECT.size)
        file.seek(size % 4, io.SEEK_CUR)
        method = int.from_bytes(body[:2], "little")
        packed = body[_CONTAINER_HEADER - _OBJECT.size :]
        if method not in (_NO_COMPRESSION, _ZLIB):
            raise _Foreign
        if len(body) < size - _OBJECT.size:
            yield packed if method == _NO_COMPRESSION else zlib.decompressobj().decompress(packed)
            raise _Damaged("the last log container is cut short")
        yield packed if method == _NO_COMPRESSION else zlib.decompress(packed)
