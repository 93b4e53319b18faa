"""The Rerun contract every program shares, and batched (columnar) logging of time series.

``--rerun-save FILE`` records offscreen, ``--rerun-connect [ADDR]`` streams to a running viewer,
``--rerun-serve`` hosts a web viewer on loopback; none of them means no Rerun at all. Scalars are
buffered per entity and sent as columns, so logging stays cheap at bus rates. Everything goes on one
``time`` timeline: wall-clock timestamps in a live run (so the emulator's and the agent's recordings
line up), simulation seconds in a run from a log.
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np

TIMELINE = "time"
FLUSH_EVERY = 512
EPOCH_THRESHOLD_S = 1e9  # times beyond this are wall-clock epochs (a live run), else simulation seconds


def add_rerun_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("rerun")
    mode = group.add_mutually_exclusive_group()
    mode.add_argument(
        "--rerun-save", type=Path, metavar="FILE", help="save the run to a .rrd file (offscreen)"
    )
    mode.add_argument(
        "--rerun-connect", nargs="?", const="", metavar="ADDR", help="stream to a running Rerun viewer"
    )
    mode.add_argument("--rerun-serve", action="store_true", help="serve a web viewer on loopback")


class RerunLog:
    """A Rerun recording fed with scalar time series; a no-op when no Rerun option was given."""

    def __init__(self, recording: object | None) -> None:
        self._recording = recording
        self._times: defaultdict[str, list[float]] = defaultdict(list)
        self._values: defaultdict[str, list[float]] = defaultdict(list)

    @classmethod
    def from_args(
        cls, args: argparse.Namespace, application_id: str, recording_id: str | None = None
    ) -> RerunLog:
        if not (args.rerun_save or args.rerun_connect is not None or args.rerun_serve):
            return cls(None)
        import rerun as rr

        recording = rr.RecordingStream(application_id, recording_id=recording_id)
        if args.rerun_save:
            recording.save(str(args.rerun_save))
        elif args.rerun_connect is not None:
            recording.connect_grpc(args.rerun_connect or None)
        else:
            url = recording.serve_grpc()
            rr.serve_web_viewer(open_browser=False, connect_to=url)
        return cls(recording)

    @property
    def enabled(self) -> bool:
        return self._recording is not None

    def scalar(self, entity: str, t: float, value: float) -> None:
        if self._recording is None:
            return
        times = self._times[entity]
        times.append(t)
        self._values[entity].append(value)
        if len(times) >= FLUSH_EVERY:
            self._flush_entity(entity)

    def _flush_entity(self, entity: str) -> None:
        import rerun as rr

        times, values = self._times.pop(entity, []), self._values.pop(entity, [])
        if times:
            stamps = np.asarray(times)
            column = (
                rr.TimeColumn(TIMELINE, timestamp=stamps)
                if stamps[0] > EPOCH_THRESHOLD_S
                else rr.TimeColumn(TIMELINE, duration=stamps)
            )
            rr.send_columns(
                entity,
                indexes=[column],
                columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)),
                recording=self._recording,
            )

    def flush(self) -> None:
        for entity in list(self._times):
            self._flush_entity(entity)

    def close(self) -> None:
        if self._recording is None:
            return
        self.flush()
        self._recording.flush()
        self._recording.disconnect()
        self._recording = None
