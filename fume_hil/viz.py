"""The Rerun contract every program shares, and batched (columnar) logging of time series.

``--rerun-save FILE`` records offscreen, ``--rerun-connect [ADDR]`` streams to a running viewer,
``--rerun-serve`` hosts a web viewer on loopback; none of them means no Rerun at all. Every recording
gets the dashboard's blueprint (``fume_hil.dashboard``). Scalars are buffered per entity and sent as
columns, so logging stays cheap at bus rates; a viewer watching live gets them at least every
``FLUSH_AFTER_S``. Everything goes on one
``time`` timeline: wall-clock timestamps in a live run (so the emulator's and the agent's recordings
line up), simulation seconds in a run from a log.
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from fume_hil.atomic import begin, commit, discard, partial_path
from fume_hil.errors import OutputError
from fume_hil.options import integer, output_file

TIMELINE = "time"
FLUSH_EVERY = 512
FLUSH_AFTER_S = 0.5  # of wall time: a live viewer lags no more than this
EPOCH_THRESHOLD_S = 1e9  # times beyond this are wall-clock epochs (a live run), else simulation seconds


def add_rerun_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("rerun")
    mode = group.add_mutually_exclusive_group()
    mode.add_argument(
        "--rerun-save", type=output_file, metavar="FILE", help="save the run to a .rrd file (offscreen)"
    )
    mode.add_argument(
        "--rerun-connect", nargs="?", const="", metavar="ADDR", help="stream to a running Rerun viewer"
    )
    mode.add_argument("--rerun-serve", action="store_true", help="serve a web viewer on loopback")
    group.add_argument(
        "--rerun-web-port",
        type=integer(1, 65535),
        default=9090,
        help="the served web viewer's port (default 9090)",
    )
    group.add_argument(
        "--rerun-grpc-port",
        type=integer(1, 65535),
        default=9876,
        help="the served recording's gRPC port (default 9876)",
    )


class RerunLog:
    """A Rerun recording fed with scalar time series; a no-op when no Rerun option was given."""

    def __init__(self, recording: object | None) -> None:
        self._recording = recording
        self._times: defaultdict[str, list[float]] = defaultdict(list)
        self._values: defaultdict[str, list[float]] = defaultdict(list)
        self._since: dict[str, float] = {}  # when each entity's buffer got its first sample
        self._save_to: Path | None = None
        self.viewer_url: str | None = None

    @classmethod
    def from_args(
        cls,
        args: argparse.Namespace,
        application_id: str,
        recording_id: str | None = None,
        blueprint: object | None = None,
    ) -> RerunLog:
        """``blueprint`` replaces the default dashboard (``fume_hil.dashboard.blueprint()``)."""
        if not (args.rerun_save or args.rerun_connect is not None or args.rerun_serve):
            return cls(None)
        import rerun as rr

        from fume_hil.dashboard import blueprint as dashboard

        recording = rr.RecordingStream(application_id, recording_id=recording_id)
        log = cls(recording)
        if args.rerun_save:
            log._save_to = args.rerun_save
            recording.save(str(begin(args.rerun_save)))  # renamed into place by close()
        elif args.rerun_connect is not None:
            recording.connect_grpc(args.rerun_connect or None)
        else:
            url = recording.serve_grpc(grpc_port=args.rerun_grpc_port)
            rr.serve_web_viewer(web_port=args.rerun_web_port, open_browser=False, connect_to=url)
            log.viewer_url = f"http://127.0.0.1:{args.rerun_web_port}/?url={url}"
        recording.send_blueprint(blueprint if blueprint is not None else dashboard())
        return log

    @property
    def enabled(self) -> bool:
        return self._recording is not None

    def scalar(self, entity: str, t: float, value: float) -> None:
        if self._recording is None:
            return
        now = time.monotonic()
        times = self._times[entity]
        if not times:
            self._since[entity] = now
        times.append(t)
        self._values[entity].append(value)
        if len(times) >= FLUSH_EVERY:
            self._flush_entity(entity)
            return
        # The buffer waiting longest (the first in insertion order) goes out once it is FLUSH_AFTER_S
        # old, one per call: a live viewer lags about that much, and no single call pays for flushing
        # every entity at once (sixty take ~17 ms, a latency spike in the agent's frame loop).
        oldest = next(iter(self._times))
        if now - self._since[oldest] > FLUSH_AFTER_S:
            self._flush_entity(oldest)

    def points(self, entity: str, times: np.ndarray, positions: np.ndarray, colors: np.ndarray) -> None:
        """One 2D point per time (``positions`` n×2, ``colors`` n×3 or n×4 uint8), sent as columns."""
        if self._recording is None or len(times) == 0:
            return
        import rerun as rr

        rr.send_columns(
            entity,
            indexes=[_time_column(np.asarray(times))],
            columns=rr.Points2D.columns(positions=positions, colors=colors),
            recording=self._recording,
        )

    def _flush_entity(self, entity: str) -> None:
        import rerun as rr

        times, values = self._times.pop(entity, []), self._values.pop(entity, [])
        self._since.pop(entity, None)
        if times:
            rr.send_columns(
                entity,
                indexes=[_time_column(np.asarray(times))],
                columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)),
                recording=self._recording,
            )

    def flush(self) -> None:
        for entity in list(self._times):
            self._flush_entity(entity)

    def close(self, complete: bool = True) -> None:
        """``complete=False``: the run failed, so a saved file is removed rather than put in place. A
        saved file that could not be written (a full disk) is removed and raises ``OutputError``."""
        if self._recording is None:
            return
        failed = None
        try:
            self.flush()
            self._recording.flush()
        except RuntimeError as err:  # Rerun's file writer gave up (it logs why itself)
            failed = err
        self._recording.disconnect()
        self._recording = None
        if self._save_to is not None:
            partial = partial_path(self._save_to)
            if complete and failed is None:
                commit(partial, self._save_to)
            else:
                discard(partial)
            if complete and failed is not None:
                raise OutputError(str(self._save_to), f"cannot write ({failed}); the recording is removed")


def _time_column(stamps: np.ndarray) -> object:
    import rerun as rr

    if stamps[0] > EPOCH_THRESHOLD_S:
        return rr.TimeColumn(TIMELINE, timestamp=stamps)
    return rr.TimeColumn(TIMELINE, duration=stamps)
