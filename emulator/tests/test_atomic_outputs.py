"""Every writer the emulator and the agent use: under a temporary name while it writes, renamed into
place when the run completes, removed when it failed."""

import argparse
import os

import pytest

from emulator.sinks import BackgroundLogWriter, LogWriter
from fume_agent.bus_input import recorded_frames
from fume_hil.streams import StreamPublisher, read_jsonl
from fume_hil.viz import RerunLog


def _names(folder):
    """The folder's file names, this process's temporary ones shown as ``<stem>.part.<suffix>``."""
    return sorted(path.name.replace(f".part-{os.getpid()}.", ".part.") for path in folder.iterdir())


@pytest.mark.parametrize("writer_class", [LogWriter, BackgroundLogWriter])
@pytest.mark.parametrize("complete", [True, False])
def test_bus_logs(tmp_path, writer_class, complete):
    writer = writer_class(tmp_path / "run.blf")
    for k in range(5000):  # more than one background batch
        writer.write(k * 0.01, 0x18FEF100, bytes(8))
    writer.stop(complete)
    if complete:
        assert _names(tmp_path) == ["run.blf"]
        assert sum(1 for _ in recorded_frames(tmp_path / "run.blf")) == 5000
    else:
        assert _names(tmp_path) == []


def test_a_log_being_written_is_only_under_its_temporary_name(tmp_path):
    writer = LogWriter(tmp_path / "run.asc")
    writer.write(0.0, 0x18FEF100, bytes(8))
    assert _names(tmp_path) == ["run.part.asc"]  # the suffix kept: python-can picks the format by it
    writer.stop()
    assert _names(tmp_path) == ["run.asc"]


@pytest.mark.parametrize("complete", [True, False])
def test_stream_files(tmp_path, complete):
    publisher = StreamPublisher("lmtv", "estimate", jsonl=tmp_path / "e.jsonl")
    publisher.publish("mass_kg", 9000.0, 1.0)
    assert _names(tmp_path) == ["e.part.jsonl"]
    publisher.close(complete)
    assert _names(tmp_path) == (["e.jsonl"] if complete else [])
    if complete:
        assert [sample.value for sample in read_jsonl(tmp_path / "e.jsonl")] == [9000.0]


@pytest.mark.parametrize("complete", [True, False])
def test_rerun_recordings(tmp_path, complete):
    args = argparse.Namespace(rerun_save=tmp_path / "run.rrd", rerun_connect=None, rerun_serve=False)
    log = RerunLog.from_args(args, "fume_test")
    log.scalar("truth/speed_mps", 0.0, 1.0)
    assert _names(tmp_path) == ["run.part.rrd"]
    log.close(complete)
    assert _names(tmp_path) == (["run.rrd"] if complete else [])
    if complete:
        assert (tmp_path / "run.rrd").stat().st_size > 0
