import random

import can
import pytest

from fume_agent.bus_input import recorded_frames
from fume_hil.errors import InputError

FIELDS = (
    "timestamp",
    "arbitration_id",
    "is_extended_id",
    "is_remote_frame",
    "is_error_frame",
    "channel",
    "dlc",
    "data",
    "is_fd",
    "is_rx",
    "bitrate_switch",
    "error_state_indicator",
)


def _frames(count, seed=1, error_every=0):
    rng = random.Random(seed)
    for k in range(count):
        extended = rng.random() < 0.8
        dlc = rng.randint(0, 8)
        yield can.Message(
            timestamp=1.7e9 + k * 0.0012345 if seed % 2 else k * 0.01,  # epoch-like and from zero
            arbitration_id=rng.getrandbits(29 if extended else 11),
            is_extended_id=extended,
            is_remote_frame=rng.random() < 0.05,
            is_error_frame=bool(error_every) and k % error_every == error_every - 1,
            is_rx=rng.random() < 0.9,
            channel=rng.choice((None, 0, 1)),
            dlc=dlc,
            data=bytes(rng.getrandbits(8) for _ in range(dlc)),
        )


def _write(path, frames):
    writer = can.BLFWriter(str(path))
    for frame in frames:
        writer.on_message_received(frame)
    writer.stop()
    return path


def _as_read(frames):
    return [tuple(getattr(frame, name) for name in FIELDS) for frame in frames]


@pytest.mark.parametrize("seed", [1, 2])
def test_blf_reads_exactly_as_python_can(tmp_path, seed, monkeypatch):
    log = _write(tmp_path / "bus.blf", _frames(20_000, seed))  # many containers, messages across them
    expected = _as_read(can.BLFReader(str(log)))
    monkeypatch.setattr(can, "BLFReader", None)  # our recorder's logs never need python-can's reader
    assert _as_read(recorded_frames(log)) == expected
    assert len(expected) == 20_000


def test_blf_with_other_objects_is_read_on_by_python_can(tmp_path):
    log = _write(tmp_path / "bus.blf", _frames(20_000, error_every=7_000))
    frames = _as_read(recorded_frames(log))
    assert frames == _as_read(can.BLFReader(str(log)))
    assert sum(frame[FIELDS.index("is_error_frame")] for frame in frames) == 2


@pytest.mark.parametrize("damage", ["cut", "corrupt"])
def test_a_damaged_blf_yields_its_readable_part_then_one_line_error(tmp_path, damage):
    whole = _write(tmp_path / "whole.blf", _frames(20_000)).read_bytes()
    damaged = bytearray(whole[: len(whole) // 2])
    if damage == "corrupt":
        damaged[len(damaged) // 2 :] = bytes(len(damaged) - len(damaged) // 2)
        damaged += whole[len(whole) // 2 :]
    log = tmp_path / "damaged.blf"
    log.write_bytes(damaged)
    read = []
    with pytest.raises(InputError, match="damaged after the readable part") as raised:
        read.extend(recorded_frames(log))
    assert str(log) in str(raised.value) and "\n" not in str(raised.value)
    assert 0 < len(read) < 20_000
    assert _as_read(read) == _as_read(can.BLFReader(str(tmp_path / "whole.blf")))[: len(read)]


@pytest.mark.parametrize("content", [b"", b"LOGG", b"not a log at all" * 20])
def test_a_file_that_is_no_blf_fails_when_opened(tmp_path, content):
    log = tmp_path / "bad.blf"
    log.write_bytes(content)
    with pytest.raises(InputError, match="cannot open recording"):
        recorded_frames(log)
