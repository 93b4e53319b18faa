"""``fume dashboard``: a recording drawn in Rerun: every signal the project's DBC decodes (one entity per
signal, ``bus/<group>/<signal>``), the bus's load and frame rates, the engine's operating points coloured
by brake-specific fuel consumption, the truth recorded beside the log, and the agent's estimates and
advice recomputed offline from the frames.

The recording is a bus log (``.blf``, ``.asc``, candump ``.log``, ...) or a ``fume record`` folder; a log
from another tool or a real truck works too: what the DBC does not know is counted, not drawn. Save an
``.rrd`` (``--rerun-save``), or stream to a viewer (``--rerun-connect``, ``--rerun-serve``), at the
recording's own pace with ``--speed``; a served viewer stays up until SIGINT or SIGTERM.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

import can
import numpy as np

from bus_profiles import load_database
from fume_agent.bus_input import recorded_frames
from fume_agent.commands._common import AgentRun, add_common_arguments
from fume_agent.decoder import Decoded, J1939Decoder
from fume_agent.installations import installation
from fume_hil.can_bits import extended_frame_bits
from fume_hil.dashboard import BUS_STATS, ECONOMY, OPERATING_POINT
from fume_hil.dashboard import blueprint as dashboard_blueprint
from fume_hil.errors import InputError
from fume_hil.options import integer, number
from fume_hil.streams import Sample, read_jsonl
from fume_hil.viz import EPOCH_THRESHOLD_S, RerunLog, add_rerun_arguments
from tools.record import METADATA, STREAM_FILES, bus_log_of

DEFAULT_BITRATE = 250_000  # J1939-11/-15
DIESEL_KG_PER_L = 0.835
MIN_POWER_KW = 5.0  # below it BSFC runs off to infinity: such points are drawn grey
BSFC_RANGE = (190.0, 350.0)  # g/kWh: green to red
MIN_ECONOMY_SPEED_MPS = 1.0
STATS_PERIOD_S = 1.0


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("dashboard", help="draw a recording in Rerun", description=__doc__)
    parser.add_argument("recording", type=Path, help="bus log or `fume record` folder")
    parser.add_argument(
        "--vehicle", help="installation for the offline agent (default: the recording's, else lmtv)"
    )
    parser.add_argument("--truth", type=Path, help="truth JSON Lines (default: the one beside the log)")
    parser.add_argument(
        "--bitrate", type=integer(1), help="for the bus load (default: the recording's, else 250000)"
    )
    parser.add_argument(
        "--speed", type=number(above=0.0), help="stream at this multiple of the recording's pace"
    )
    parser.add_argument("--no-agent", action="store_true", help="draw the bus and truth only")
    parser.add_argument("--quiet", action="store_true")
    add_rerun_arguments(parser)
    parser.set_defaults(func=run)


def _run_info(recording: Path) -> dict:
    """What ``fume record`` learned about the run (empty for a bare log)."""
    metadata = recording / METADATA if recording.is_dir() else recording.with_name(METADATA)
    if not metadata.is_file():
        return {}
    try:
        return json.loads(metadata.read_text()).get("run") or {}
    except (ValueError, AttributeError) as err:
        raise InputError(str(metadata), f"not a recording's metadata ({err})") from None


def _truth_beside(recording: Path, log: Path) -> Path | None:
    """``DIR/truth.jsonl`` of a recording folder, or ``<stem>.truth.jsonl`` beside a log."""
    for candidate in (recording / STREAM_FILES["truth"], log.with_name(f"{log.stem}.truth.jsonl")):
        if candidate.is_file():
            return candidate
    return None


class _BusFigures:
    """Per second of recording: frames decoded and not, bus load, fuel economy, one operating point."""

    def __init__(self, rerun: RerunLog, bitrate: int) -> None:
        self.rerun = rerun
        self.bitrate = bitrate
        self.period_start: float | None = None
        self.bits = self.decoded = self.undecoded = 0
        self.latest: dict[str, float | None] = {}
        self.reference_torque: float | None = None
        self.points: list[tuple[float, float, float, tuple[int, int, int]]] = []

    def on_frame(self, frame: can.Message, decoded: Decoded | None) -> None:
        t = frame.timestamp
        if self.period_start is None:
            self.period_start = t
        elif t - self.period_start >= STATS_PERIOD_S:
            self._close_period(self.period_start + STATS_PERIOD_S)
            self.period_start += STATS_PERIOD_S * math.floor((t - self.period_start) / STATS_PERIOD_S)
        self.bits += extended_frame_bits(frame.arbitration_id, bytes(frame.data))
        if decoded is None:
            self.undecoded += 1
            return
        self.decoded += 1
        values = decoded.values
        if decoded.name == "EC1" and values.get("EngineReferenceTorque") is not None:
            self.reference_torque = values["EngineReferenceTorque"]
        for key in ("EngineSpeed", "ActualEnginePctTorque", "EngineFuelRate", "WheelBasedVehicleSpeed"):
            if key in values:
                self.latest[key] = values[key]

    def _close_period(self, t: float) -> None:
        rate = self.rerun.scalar
        rate(f"{BUS_STATS}/frames_per_s/decoded", t, self.decoded / STATS_PERIOD_S)
        rate(f"{BUS_STATS}/frames_per_s/undecoded", t, self.undecoded / STATS_PERIOD_S)
        rate(f"{BUS_STATS}/load_pct", t, 100.0 * self.bits / (self.bitrate * STATS_PERIOD_S))
        self.bits = self.decoded = self.undecoded = 0
        latest = self.latest
        fuel, speed_kmh = latest.get("EngineFuelRate"), latest.get("WheelBasedVehicleSpeed")
        if fuel is not None and speed_kmh is not None and speed_kmh / 3.6 > MIN_ECONOMY_SPEED_MPS:
            rate(f"{ECONOMY}/bus_l_per_100km", t, 100.0 * fuel / speed_kmh)
        rpm, percent = latest.get("EngineSpeed"), latest.get("ActualEnginePctTorque")
        if rpm is not None and percent is not None and self.reference_torque is not None:
            torque = percent / 100.0 * self.reference_torque
            power_kw = torque * rpm * math.pi / 30.0 / 1000.0
            self.points.append((t, rpm, torque, _bsfc_colour(fuel, power_kw)))

    def close(self) -> None:
        if self.points:
            times, rpm, torque, colours = zip(*self.points, strict=True)
            # Rerun's 2D y axis points down: torque is drawn upward as a negative y.
            positions = np.column_stack([np.asarray(rpm), -np.asarray(torque)])
            self.rerun.points(OPERATING_POINT, np.asarray(times), positions, np.asarray(colours, np.uint8))


def _bsfc_colour(fuel_lph: float | None, power_kw: float) -> tuple[int, int, int]:
    if fuel_lph is None or power_kw < MIN_POWER_KW:
        return (128, 128, 128)
    bsfc = fuel_lph * DIESEL_KG_PER_L * 1000.0 / power_kw
    share = min(max((bsfc - BSFC_RANGE[0]) / (BSFC_RANGE[1] - BSFC_RANGE[0]), 0.0), 1.0)
    return (round(255 * share), round(255 * (1.0 - share)), 40)


def _log_truth(rerun: RerunLog, samples: list[Sample], wall_clock: bool) -> int:
    """Truth on the frames' time base (wall time for a live recording); returns the samples drawn."""
    fuel_at: dict[float, float] = {}
    speed_at: dict[float, tuple[float, float]] = {}  # t_sim: (drawn time, speed)
    for sample in samples:
        t = sample.t_wall if wall_clock else sample.t_sim
        rerun.scalar(f"truth/{sample.name}", t, sample.value)
        if sample.name == "fuel_rate_lph":
            fuel_at[sample.t_sim] = sample.value
        elif sample.name == "speed_mps":
            speed_at[sample.t_sim] = (t, sample.value)
    for t_sim, (t, speed) in speed_at.items():
        if speed > MIN_ECONOMY_SPEED_MPS and t_sim in fuel_at:
            rerun.scalar(f"{ECONOMY}/truth_l_per_100km", t, 100.0 * fuel_at[t_sim] / (3.6 * speed))
    return len(samples)


def _paced(
    frames: Iterable[can.Message], speed: float | None, stop: threading.Event
) -> Iterator[can.Message]:
    """Frames at ``speed`` times their recorded spacing (all at once without it), until ``stop``."""
    started, first = time.perf_counter(), None
    for frame in frames:
        if stop.is_set():
            return
        if speed is not None:
            first = frame.timestamp if first is None else first
            wait = started + (frame.timestamp - first) / speed - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
        yield frame


def _agent_args(vehicle: str) -> argparse.Namespace:
    """The offline agent's options: ``fume-agent``'s own defaults (so new options need nothing here),
    nothing published (no zenoh session)."""
    parser = argparse.ArgumentParser()
    add_common_arguments(parser)
    return parser.parse_args(["--vehicle", vehicle, "--no-zenoh", "--quiet"])


def run(args: argparse.Namespace) -> int:
    if not (args.rerun_save or args.rerun_connect is not None or args.rerun_serve):
        raise InputError("fume dashboard", "needs --rerun-save FILE, --rerun-connect [ADDR] or --rerun-serve")
    log = bus_log_of(args.recording) if args.recording.is_dir() else args.recording
    frames = recorded_frames(log)  # checks the log before anything is opened
    info = _run_info(args.recording)
    truth = args.truth or _truth_beside(args.recording, log)
    if args.truth is not None and not args.truth.is_file():
        raise InputError(str(args.truth), "no such truth file")
    vehicle = args.vehicle or info.get("vehicle") or "lmtv"
    installation(vehicle)  # checked, like the truth and the log, before the recording is opened
    # On a live recording's wall-clock time base (told by its first frame), else on simulation time.
    first = next(iter(recorded_frames(log)), None)
    wall_clock = first is not None and first.timestamp > EPOCH_THRESHOLD_S
    truth_samples = read_jsonl(truth) if truth is not None else []
    database = load_database()
    decoder = J1939Decoder(database)  # every group, every signal, every sender
    groups = sorted(message.name for message in database.messages)
    rerun = RerunLog.from_args(
        args, "fume_dashboard", recording_id=f"dashboard-{log.stem}", blueprint=dashboard_blueprint(groups)
    )
    if rerun.viewer_url and not args.quiet:
        print(f"web viewer: {rerun.viewer_url}", file=sys.stderr, flush=True)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda signum, frame: stop.set())
    signal.signal(signal.SIGINT, lambda signum, frame: stop.set())
    figures = _BusFigures(rerun, args.bitrate or info.get("bitrate") or DEFAULT_BITRATE)
    agent = None if args.no_agent else AgentRun(_agent_args(vehicle), "dashboard", None, rerun=rerun)
    # Truth first: a viewer then has it at hand when the frames start to arrive.
    drawn_truth = _log_truth(rerun, truth_samples, wall_clock)

    def draw(source: Iterable[can.Message]) -> Iterator[can.Message]:
        for frame in source:
            decoded = decoder.feed(frame)
            figures.on_frame(frame, decoded)
            if decoded is not None:
                for name, value in decoded.values.items():
                    if value is not None:
                        rerun.scalar(f"bus/{decoded.name}/{name}", decoded.timestamp, value)
            yield frame

    complete = False  # a log found damaged half-way leaves no .rrd behind
    try:
        drawing = draw(_paced(frames, args.speed, stop))
        if agent is not None:
            agent.consume(drawing)
        else:
            for _ in drawing:
                pass
        figures.close()
        if agent is not None:
            agent.close()
            agent = None
        rerun.flush()
        complete = True
        if not args.quiet:
            print(_describe(log, decoder, truth, drawn_truth), file=sys.stderr, flush=True)
        if args.rerun_serve and not stop.is_set():
            if not args.quiet:
                print("serving until SIGINT or SIGTERM", file=sys.stderr, flush=True)
            stop.wait()
    finally:
        if agent is not None:
            agent.close(complete=False)
        rerun.close(complete)
    return 0


def _describe(log: Path, decoder: J1939Decoder, truth: Path | None, truth_samples: int) -> str:
    counts = decoder.report()
    other = {reason: count for reason, count in counts.items() if reason not in ("frames", "decoded")}
    line = f"{log}: {counts.get('frames', 0)} frames, {counts.get('decoded', 0)} decoded and drawn"
    line += "; not drawn: " + (", ".join(f"{reason} {count}" for reason, count in other.items()) or "none")
    if truth is not None:
        line += f"; truth {truth} ({truth_samples} samples)"
    return line
