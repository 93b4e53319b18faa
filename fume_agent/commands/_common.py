"""Options and plumbing shared by ``fume-agent run`` and ``fume-agent replay``."""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Iterable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import can

from fume_agent import calibration as calibration_file
from fume_agent import checkpoint
from fume_agent.chain import AgentChain
from fume_agent.checkpoint import CheckpointWriter
from fume_agent.identify import STATUS_VALUE, WINDOW_S, Check, IdentityListener, check, choose
from fume_agent.installations import Installation, load_installation, shipped
from fume_agent.outputs import AdviceSink, EstimateSink, HealthSink, SecuritySink
from fume_agent.sources import SourceWatch
from fume_hil.errors import InputError
from fume_hil.options import number, output_file
from fume_hil.streams import StreamPublisher, add_zenoh_arguments, open_session_from_args
from fume_hil.viz import RerunLog, add_rerun_arguments

# What a truck can weigh, for the mass options (a calibration file's plausible mass, fume_agent.calibration).
TRUCK_MASS_KG = calibration_file.PLAUSIBLE["mass_kg"]


def add_common_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--vehicle",
        help="installation: lmtv, mrap or class8 (default: the --installation file's vehicle, else the "
        "shipped one the bus identifies)",
    )
    parser.add_argument(
        "--identity-mismatch",
        choices=("refuse", "warn"),
        default="refuse",
        help="when the bus's engine or VIN does not fit the installation: stop (exit 2, default), or run "
        "on with a health/vehicle_identity sample and a line in the summary",
    )
    parser.add_argument(
        "--installation",
        type=Path,
        metavar="FILE",
        help="read the installation (spec-sheet figures) from this TOML file instead of the shipped one",
    )
    parser.add_argument("--vehicle-id", help="zenoh vehicle id (default: the installation's name)")
    parser.add_argument("--estimates", type=output_file, help="write estimates to a JSON Lines file")
    parser.add_argument("--advice", type=output_file, help="write fuel-economy advice to a JSON Lines file")
    parser.add_argument(
        "--health",
        type=output_file,
        help="write health samples (alarms, residuals, DTCs) to a JSON Lines file",
    )
    parser.add_argument(
        "--driveline-efficiency", type=number(0.5, 1.0), help="override the installation's value"
    )
    parser.add_argument(
        "--prior-mass-kg", type=number(*TRUCK_MASS_KG), help="override the installation's value"
    )
    parser.add_argument(
        "--mass-filter", choices=("kalman", "rls"), help="publish this filter's estimates (default kalman)"
    )
    parser.add_argument(
        "--no-accelerometer",
        action="store_true",
        help="ignore VDC2 and estimate grade jointly with mass (automatic when no VDC2 is heard)",
    )
    parser.add_argument(
        "--checkpoint",
        type=output_file,
        metavar="FILE",
        help="resume from what FILE says was learned (if it exists) and keep it up to date, once a second",
    )
    calibrate = parser.add_mutually_exclusive_group()
    calibrate.add_argument(
        "--calibration-mass-kg",
        type=number(*TRUCK_MASS_KG),
        metavar="KG",
        help="this drive is at a known total mass (a weigh ticket): learn the tractive gain and the rolling "
        "resistance instead of the mass",
    )
    calibrate.add_argument(
        "--calibrate-empty",
        action="store_true",
        help="the same, with the truck empty at the installation's curb mass",
    )
    calibrate.add_argument(
        "--calibration",
        type=Path,
        metavar="FILE",
        help="use the tractive gain and rolling resistance an earlier calibration drive wrote to FILE",
    )
    parser.add_argument(
        "--calibration-out",
        type=output_file,
        metavar="FILE",
        help="write what this calibration drive learned to FILE at the end",
    )
    parser.add_argument(
        "--security",
        type=output_file,
        metavar="FILE",
        help="write security reports (contested addresses, takeovers, interleaved streams, foreign TSC1, "
        "Request bursts) to a JSON Lines file",
    )
    parser.add_argument("--quiet", action="store_true")
    add_zenoh_arguments(parser)
    add_rerun_arguments(parser)


def start_agent(
    args: argparse.Namespace, run_name: str, frames: Iterable[can.Message | None], live: bool = False
) -> tuple[AgentRun, Iterable[can.Message | None]]:
    """The agent and the frames it consumes. The zenoh session opens first, so a bad zenoh option fails
    before the bus is heard. Live with the installation given, the truck is checked beside the run (a
    refused mismatch stops it, and its outputs are removed); otherwise it is identified before any output
    opens."""
    session = open_session_from_args(args)
    try:
        if live and (args.installation or args.vehicle):
            agent = AgentRun(args, run_name, session, live=True)
            return agent, identify_alongside(args, frames, agent)
        heard, identity = identify_vehicle(args, frames, live=live)
        return AgentRun(args, run_name, session, live=live, identity=identity), heard
    except BaseException:
        if session is not None:
            session.close()
        raise


def identify_vehicle(
    args: argparse.Namespace, frames: Iterable[can.Message | None], live: bool = False
) -> tuple[Iterable[can.Message | None], Check]:
    """Listen to the start of ``frames`` (time-bounded, see fume_agent.identify) for what identifies the
    truck; with neither --vehicle nor --installation pick the shipped installation it matches (setting
    ``args.vehicle``). A mismatch with the installation given is an InputError unless
    ``--identity-mismatch warn``. Returns every frame (those read first included) and the check."""
    given = args.installation or args.vehicle
    candidates = [load_installation(given)] if given else [load_installation(v) for v in shipped()]
    listener = IdentityListener()
    frames = listener.listen(frames, candidates, live=live)
    fitted = candidates[0] if given else choose(listener.identity, candidates)
    if not given:
        args.vehicle = fitted.vehicle
    result = check(listener.identity, fitted)
    _refuse_a_mismatch(args, fitted, result)
    return frames, result


def identify_alongside(
    args: argparse.Namespace, frames: Iterable[can.Message | None], agent: AgentRun
) -> Iterator[can.Message | None]:
    """Live with the installation given: ``frames`` go to the agent from the first one while the bus is
    heard beside them (waiting would delay every estimate of the first seconds); once the check is
    settled, or its window over, it goes to the outputs, and a refused mismatch stops the run there."""
    fitted = load_installation(args.installation or args.vehicle)
    listener: IdentityListener | None = IdentityListener()
    started, read = time.monotonic(), 0
    for frame in frames:
        yield frame
        if listener is None:
            continue
        if frame is not None:
            listener.feed(frame)
        read += 1
        heard = listener.identity
        over = heard.heard_s >= WINDOW_S or time.monotonic() - started >= WINDOW_S
        if over or ((frame is None or read % 64 == 0) and listener.settled([fitted])):
            result = check(heard, fitted)
            _refuse_a_mismatch(args, fitted, result)
            agent.identified(result)
            listener = None


def _refuse_a_mismatch(args: argparse.Namespace, fitted: Installation, result: Check) -> None:
    if result.status == "mismatch" and args.identity_mismatch == "refuse":
        where = str(args.installation) if args.installation else f"--vehicle {fitted.vehicle}"
        reasons = "; ".join(result.reasons)
        raise InputError(where, f"not this truck: {reasons} (--identity-mismatch warn runs on)")


class AgentRun:
    """Decoder → pipeline and health monitor → sinks, with the zenoh session and files opened and closed
    in one place. The monitor sees every decoded group, every DM1 and every estimate."""

    def __init__(
        self,
        args: argparse.Namespace,
        run_name: str,
        session: Any | None,
        live: bool = False,
        rerun: RerunLog | None = None,
        identity: Check | None = None,
    ) -> None:
        """``session``: the zenoh session (open_session_from_args, opened before the bus is heard so a bad
        zenoh option fails first; closed here).
        ``rerun``: log into this recording (its owner closes it) instead of one from the Rerun options.
        ``identity``: how the bus fitted the installation (identify_vehicle), for the outputs and summary;
        without it the installation must be named (--vehicle or --installation)."""
        if not (args.installation or args.vehicle):
            raise InputError("--vehicle", "no installation: give --vehicle or --installation")
        fitted = load_installation(args.installation or args.vehicle)
        if args.vehicle is None:
            args.vehicle = fitted.vehicle
        config = fitted.agent_config()
        overrides = {
            "driveline_efficiency": args.driveline_efficiency,
            "prior_mass_kg": args.prior_mass_kg,
            "mass_filter": args.mass_filter,
            "use_accelerometer": False if args.no_accelerometer else None,
        }
        config = replace(config, **{key: value for key, value in overrides.items() if value is not None})
        config = replace(config, **self._calibration_settings(args, fitted))
        if live:  # latency over throughput (see AgentConfig)
            config = replace(config, speed_batch=1, tvr_method="newton")
        if args.vehicle_id is None:
            args.vehicle_id = args.vehicle
        # Read before any output is opened, so a bad checkpoint leaves nothing behind.
        resumed = None if args.checkpoint is None else checkpoint.load(args.checkpoint, args.vehicle)
        self.session = session
        self._own_rerun = rerun is None
        if rerun is None:
            rerun = RerunLog.from_args(args, "fume_agent", recording_id=f"{args.vehicle_id}-{run_name}")
        # Outputs that stopped (a full disk): live, the agent goes on without them and exits 1 at the end;
        # a replay stops at the first (the OutputError).
        self.stopped: list[str] = []
        stopped = self._output_stopped if live else None

        def publisher(kind: str, path: Path | None) -> StreamPublisher:
            return StreamPublisher(args.vehicle_id, kind, self.session, path, on_output_error=stopped)

        self.sink = EstimateSink(publisher("estimate", args.estimates), rerun)
        self.advice = AdviceSink(publisher("advice", args.advice), self.sink.rerun, quiet=args.quiet)
        self.health_sink = HealthSink(publisher("health", args.health), self.sink.rerun)
        self.security_sink = SecuritySink(
            publisher("security", args.security), self.sink.rerun, quiet=args.quiet
        )
        self.chain = AgentChain(config, self.sink, self.advice, self.health_sink, self.security_sink)
        self.decoder, self.pipeline = self.chain.decoder, self.chain.pipeline
        self.economy, self.health = self.chain.economy, self.chain.health
        self.sources = SourceWatch(self._source_changed)
        self.sink.watch = self.sources
        self.kernel_drops: int | None = None  # what the kernel dropped before the agent read it (live)
        self.quiet = args.quiet
        self.vehicle = args.vehicle
        self.calibration_out: Path | None = args.calibration_out
        self.checkpoints: CheckpointWriter | None = None
        self._checkpoint_t = self._checkpoint_wall = -math.inf
        if resumed is not None:
            self.pipeline.resume(resumed.pipeline)
            if resumed.health is not None:
                self.health.resume(resumed.health)
            if not self.quiet:
                print(f"resumed from {args.checkpoint}", file=sys.stderr)
        if args.checkpoint is not None:
            self.checkpoints = CheckpointWriter(args.checkpoint, on_failure=self._checkpoint_failed)
        self.identity = identity
        self._identity_pending = identity is not None

    def _output_stopped(self, err: OSError) -> None:
        """Said once per output, the moment it stops; estimates go on on zenoh."""
        self.stopped.append(str(err))
        on = " on zenoh" if self.session is not None else ""
        print(f"fume-agent: error: {err}; the agent goes on{on} without it", file=sys.stderr, flush=True)

    @staticmethod
    def _checkpoint_failed(problem: str) -> None:
        message = f"fume-agent: error: {problem}; the last one written stays, the next is tried in a second"
        print(message, file=sys.stderr, flush=True)

    def identified(self, identity: Check) -> None:
        """The check, heard beside the run (identify_alongside): published with the next frame."""
        self.identity = identity
        self._identity_pending = True

    @staticmethod
    def _calibration_settings(args: argparse.Namespace, fitted: Installation) -> dict[str, object]:
        """A drive at known mass, or the calibration of an earlier one (read before any output opens)."""
        known = fitted.curb_mass_kg.value if args.calibrate_empty else args.calibration_mass_kg
        if args.calibration_out is not None and known is None:
            raise InputError(
                "--calibration-out",
                "needs a drive at known mass (--calibration-mass-kg or --calibrate-empty)",
            )
        settings: dict[str, object] = {
            "calibration_mass_kg": known,
            "calibration_mass_sigma_kg": fitted.curb_mass_kg.one_sigma() if args.calibrate_empty else 0.0,
        }
        if args.calibration is not None:
            settings["calibration"] = calibration_file.load(args.calibration, args.vehicle)
        return settings

    def _source_changed(self, name: str, value: float, t: float, extra: dict[str, object]) -> None:
        self.health_sink(name, value, t, extra)
        if self.quiet:
            return
        if name == "bus/degraded":
            share = 100 * float(extra["missing_share"])  # type: ignore[arg-type]
            state = f"degraded: {share:.1f} % of scheduled frames missing (estimates flagged)"
            print(f"bus {state if value else 'whole again'}", file=sys.stderr)
            return
        state = "lost" if value else "heard again"
        print(f"{name} {state} after {extra['silent_s']} s of silence", file=sys.stderr)

    def consume(self, frames: Iterable[can.Message | None]) -> None:
        """``None`` in ``frames``: the bus had nothing to read (live), a moment to look for silent sources."""
        feed, sources = self.chain.feed, self.sources
        for frame in frames:
            if frame is None:
                sources.on_idle()
                continue
            if self._identity_pending:
                self._publish_identity(frame.timestamp)
            sources.on_frame(frame)
            feed(frame)
            if self.checkpoints is not None and self._checkpoint_due(frame.timestamp):
                self._save_checkpoint()

    def _publish_identity(self, t: float) -> None:
        """health/vehicle_identity: 1 the bus matches the installation, 0 unconfirmed, -1 a mismatch."""
        self._identity_pending = False
        identity = self.identity
        assert identity is not None
        extra = {
            "status": identity.status,
            "installation": identity.installation.source,
            "reasons": list(identity.reasons),
            "t_ref": t,
        }
        self.health_sink("vehicle_identity", STATUS_VALUE[identity.status], t, extra)
        if identity.status == "mismatch" and not self.quiet:
            print(f"warning: vehicle identity: {identity.describe()}", file=sys.stderr)

    def _checkpoint_due(self, t: float) -> bool:
        """A second of frame time and of wall time since the last: a replay runs many frame seconds to
        the wall second, and one checkpoint a second is all a crash can lose."""
        now = time.monotonic()
        if (
            t - self._checkpoint_t < checkpoint.INTERVAL_S
            or now - self._checkpoint_wall < checkpoint.INTERVAL_S
        ):
            return False
        self._checkpoint_t, self._checkpoint_wall = t, now
        return True

    def _save_checkpoint(self) -> None:
        if self.checkpoints is not None and self.pipeline.joint_grade is not None:
            self.checkpoints.submit(
                checkpoint.to_json(self.pipeline.learned(), self.vehicle, self.health.learned())
            )

    def _save_calibration(self) -> None:
        learned = self.pipeline.calibration()
        if self.calibration_out is None:
            return
        if learned is None:
            # Not an input error: the drive went by without a sample that could teach k.
            print(f"{self.calibration_out}: not written, this drive had no valid excitation", file=sys.stderr)
            return
        calibration_file.save(self.calibration_out, learned, self.vehicle)

    def _publish_loss(self) -> None:
        """health/bus/frames_missing, once at the end: the frames missing by schedule over the run, and
        what the kernel says it dropped (``kernel_drops``, set by a live run; null where none is kept)."""
        watch = self.sources
        expected = watch.received + watch.missing
        extra = {"expected": expected, "share": round(watch.missing / expected, 6) if expected else 0.0}
        extra["kernel_drops"] = self.kernel_drops
        self.health_sink("bus/frames_missing", float(watch.missing), watch.newest_t, extra)

    def exit_status(self) -> int:
        """1 when an output stopped during the run (each said when it happened), else 0."""
        if not self.stopped:
            return 0
        stopped = "; ".join(self.stopped)
        print(f"fume-agent: error: {len(self.stopped)} output(s) stopped: {stopped}", file=sys.stderr)
        return 1

    def close(self, complete: bool = True) -> None:
        """``complete=False`` (the input turned out bad half-way): the output files are removed, not
        put in place, and there is no summary (the last checkpoint written stays as it was)."""
        if complete:
            self._publish_loss()
            self.trip = self.chain.finish()
            self._save_checkpoint()
            self._save_calibration()
            self.advice.summary(self.trip, self.economy.last_t)
        if self.checkpoints is not None:
            self.checkpoints.close()
            if self.checkpoints.failure is not None:
                self.stopped.append(self.checkpoints.failure)
        self.advice.close(complete)
        self.health_sink.close(complete)
        self.security_sink.close(complete)
        self.sink.close(complete)
        if self._own_rerun:
            self.sink.rerun.close(complete)
        if self.session is not None:
            self.session.close()
        if complete and not self.quiet:
            print(self.describe(), file=sys.stderr)

    def _describe_gain(self) -> str:
        config = self.pipeline.config
        learned = self.pipeline.calibration()
        if learned is not None:
            return (
                f"calibration drive at {learned.mass_kg:.0f} kg: tractive gain k "
                f"{learned.tractive_gain:.3f} ± {100 * learned.tractive_gain_sigma:.1f} %, "
                f"C_rr {learned.crr:.4f} ± {learned.crr_sigma:.4f}, "
                f"from {learned.valid_excitation_s:.0f} s of valid excitation"
            )
        if config.calibration is not None:
            k = config.calibration
            return f"tractive gain k {k.tractive_gain:.3f} ± {100 * k.tractive_gain_sigma:.1f} % (calibrated)"
        return (
            f"tractive gain k uncalibrated: 1 ± {100 * config.tractive_gain_sigma:.1f} % from the "
            "installation, in the mass interval"
        )

    def describe(self) -> str:
        counts = self.decoder.report()
        latest = self.sink.latest
        lines = [
            f"frames {counts.get('frames', 0)}, decoded {counts.get('decoded', 0)}, "
            f"malformed {self.decoder.malformed()}, suspicious {len(self.chain.security.reports)} "
            f"(security reports), samples {self.pipeline.samples} "
            f"(accepted for mass {self.pipeline.accepted}), wheel-speed outages {self.pipeline.outages}",
            "counters: " + ", ".join(f"{k}={v}" for k, v in counts.items()),
        ]
        if "mass_kg" in latest:
            mass = latest["mass_kg"]
            low, high = mass.ci95 or (float("nan"), float("nan"))
            pipeline = self.pipeline
            grade_source = (
                "estimated with mass (no accelerometer)" if pipeline.joint_grade else "accelerometer"
            )
            line = f"mass {mass.value:.0f} kg (95 % {low:.0f}..{high:.0f}) by {pipeline.primary_filter}"
            if "g_mps2" in latest and not pipeline.joint_grade:
                line += f", g {latest['g_mps2'].value:.2f} m/s²"
            if "accelerometer_misoriented" in latest and latest["accelerometer_misoriented"].value:
                line += " (accelerometer mis-oriented: not used)"
            lines.append(f"{line}; grade from {grade_source}")
            lines.append(self._describe_gain())
        if self.identity is not None:
            lines.append(f"vehicle identity: {self.identity.describe()}")
        lines.append(f"advice given {self.advice.count}; {self.trip.describe()}")
        lines.append(self.health.describe())
        lines.append(self.sources.describe())
        lines.append(self.chain.security.describe())
        return "\n".join(lines)
