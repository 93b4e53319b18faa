"""``fume-emulator run``: play a drive cycle through the vehicle plant onto a J1939 bus."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from typing import TYPE_CHECKING, Any

from fume_hil import atomic
from fume_hil.errors import InputError
from fume_hil.j1939.override import DEFAULT_LOAD_PGN, check_load_pgn
from fume_hil.options import integer, number, output_file
from fume_hil.realtime import add_realtime_argument, apply_realtime
from fume_hil.streams import StreamPublisher, add_zenoh_arguments, open_session_from_args
from fume_hil.viz import RerunLog, add_rerun_arguments

if TYPE_CHECKING:
    from bus_profiles import BusProfile
    from emulator.engine.link import EngineLink
    from emulator.runner import RunSettings


# The default zenoh session is open: on a bench that is the point, but then advice is whatever anyone sends.
OPEN_ADVICE_WARNING = (
    "fume-emulator: warning: --follow-advice on an open zenoh session: any process that reaches it can "
    "steer the driver (the secure configuration: --zenoh-config, fume_hil/secure_zenoh/README.md)"
)


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("run", help="run the emulator", description=__doc__)
    parser.add_argument("--vehicle", default="lmtv", help="vehicle profile name or .toml path (default lmtv)")
    parser.add_argument("--cycle", default="hhddt_transient", help="drive cycle name or .csv path")
    parser.add_argument("--route", help="take the road grade (by distance) from this cycle instead")
    parser.add_argument(
        "--route-start-m", type=number(0.0), default=0.0, help="start this far into the route"
    )
    parser.add_argument("--payload-kg", type=number(0.0), default=1500.0)
    parser.add_argument("--bus", help="bus spec (default: socketcan:vcan0 if present, else udp_multicast)")
    parser.add_argument("--bus-profile", help="bus profile name or .toml path (default: the vehicle's)")
    parser.add_argument("--plant", default="builtin", help="plant: builtin, or fmu:PATH (default builtin)")
    parser.add_argument("--seed", type=integer(0), default=7)
    parser.add_argument(
        "--unit",
        type=integer(0),
        help="which truck of the vehicle profile realism draws (default: --seed); the run's weather and "
        "noise still come from --seed, so one unit can be driven on several runs",
    )
    parser.add_argument("--duration", type=number(above=0.0), help="stop after this many simulated seconds")
    parser.add_argument("--scenario", help="fault scenario: a shipped scenario's name or a .toml path")
    parser.add_argument(
        "--realism",
        default="typical",
        help="unit-to-unit variation and real-world losses, drawn from --seed: ideal (none: the vehicle "
        "profile exactly), typical or harsh (default typical)",
    )
    parser.add_argument(
        "--afap", action="store_true", help="as fast as possible, into --record (no live bus)"
    )
    parser.add_argument(
        "--record", type=output_file, help="write the bus to a log (.blf, .asc, .log, .csv, .mf4)"
    )
    parser.add_argument("--truth", type=output_file, help="write the truth stream to a JSON Lines file")
    parser.add_argument("--vehicle-id", help="zenoh vehicle id (default: the profile's id)")
    parser.add_argument("--quiet", action="store_true", help="no progress output")
    parser.add_argument(
        "--summary-json", type=output_file, help="write the run's figures (frames, load, lateness) as JSON"
    )
    parser.add_argument(
        "--follow-advice",
        action="store_true",
        help="the driver follows the agent's fuel-economy advice from fume/<vehicle>/advice "
        "(advised cruise speed as a cap, advised acceleration as a limit); needs zenoh and a live run, "
        "and since zenoh peers do not forward between each other, a --zenoh-listen endpoint (or a router)",
    )
    add_realtime_argument(parser)
    engine = parser.add_argument_group("engine in the loop")
    engine.add_argument(
        "--engine",
        choices=("builtin", "external"),
        default="builtin",
        help="external: the engine is a real ECU on the bus (or fume-engine); the emulator runs the vehicle "
        "from its EEC1/EC1/LFE1 and commands its dynamometer (default builtin)",
    )
    engine.add_argument(
        "--absorber",
        choices=("speed", "torque"),
        default="speed",
        help="the dyno takes TSC1 speed control, or a load-torque command on --load-pgn (default speed)",
    )
    engine.add_argument(
        "--absorber-address", type=_address, help="the dyno's address (default: the engine's)"
    )
    engine.add_argument(
        "--load-pgn",
        type=lambda x: int(x, 0),
        default=DEFAULT_LOAD_PGN,
        help="PGN of the load-torque command",
    )
    engine.add_argument(
        "--engine-silence-periods",
        type=number(),
        default=2.0,
        help="release when EEC1 has been silent this many of its periods (default 2: the release is on the "
        "bus within 3 periods of the last EEC1)",
    )
    engine.add_argument(
        "--too-slow-ms",
        type=number(above=0.0),
        default=200.0,
        help="warn when engine data age p99 plus command-to-response delay exceed this (default 200)",
    )
    add_zenoh_arguments(parser)
    add_rerun_arguments(parser)
    parser.set_defaults(func=run)


def _address(text: str) -> int:
    value = int(text, 0)
    if not 0 <= value <= 0xFD:
        raise argparse.ArgumentTypeError(f"{text} is not a J1939 address 0..0xFD")
    return value


def _check(args: argparse.Namespace) -> None:
    from emulator.realism import check_level

    check_level(args.realism)
    if args.afap and args.record is None:
        raise InputError(
            "--afap", "needs --record FILE: an as-fast-as-possible run only makes sense into a log"
        )
    if args.follow_advice and (args.afap or args.no_zenoh):
        raise InputError("--follow-advice", "needs a live run with zenoh (not --afap or --no-zenoh)")
    if args.realtime_priority is not None and args.afap:
        raise InputError("--realtime-priority", "is for a live run, not --afap")
    if args.engine == "external":
        if not 1.0 < args.engine_silence_periods <= 50.0:
            raise InputError(
                "--engine-silence-periods", f"{args.engine_silence_periods:g} is outside (1, 50]"
            )
        if args.afap:
            raise InputError(
                "--engine external", "needs a live bus (not --afap): the engine runs in real time"
            )
        try:
            check_load_pgn(args.load_pgn)
        except ValueError as err:
            raise InputError("--load-pgn", str(err)) from None


def run(args: argparse.Namespace) -> int:
    from bus_profiles import load_bus_profile
    from emulator.advice import AdviceListener
    from emulator.cycles import load_cycle
    from emulator.engine.split import vehicle_side
    from emulator.plant import open_plant
    from emulator.runner import Emulation, EngineNotFound, RunSettings
    from emulator.scenarios import load_scenario
    from emulator.sinks import FrameSink, TruthSink, open_log_writer
    from emulator.vehicles import ProfileError, load_vehicle
    from fume_hil.bus import default_spec, open_bus

    _check(args)
    apply_realtime(args.realtime_priority, "fume-emulator")
    try:
        vehicle = load_vehicle(args.vehicle)
    except ProfileError as err:
        raise InputError("--vehicle", str(err)) from None
    if args.payload_kg > vehicle.payload_max_kg:
        raise InputError(
            "--payload-kg", f"{args.payload_kg:g} exceeds {vehicle.id}'s {vehicle.payload_max_kg:g} kg"
        )
    cycle = load_cycle(args.cycle)
    if args.route:
        cycle = cycle.with_route(load_cycle(args.route), args.route_start_m)
    bus_profile = load_bus_profile(args.bus_profile or vehicle.bus_profile)
    engine = None
    if args.engine == "external":
        engine = _engine_link(args, bus_profile, vehicle.plant_parameters["engine_inertia_kgm2"])
        bus_profile = vehicle_side(bus_profile)
    scenario = None
    if args.scenario:
        scenario = load_scenario(args.scenario)
        scenario.check(vehicle.payload_max_kg, bus_profile)
        scenario = scenario.placed_on(cycle, min(args.duration or cycle.duration_s, cycle.duration_s))
    settings = RunSettings(
        vehicle,
        bus_profile,
        cycle,
        args.payload_kg,
        args.seed,
        duration_s=args.duration,
        scenario=scenario,
        unit=args.unit,
    )
    vehicle_id = args.vehicle_id or vehicle.id

    # Open everything that can fail on bad input before anything is written.
    try:
        plant = open_plant(args.plant)
    except ValueError as err:
        raise InputError("--plant", str(err)) from None
    bus = None
    try:
        if scenario is not None:
            scenario.check_plant(plant.parameter_names)
        # A bus that cannot open and bad endpoints fail here, before the log is started.
        bus = None if args.afap else open_bus(args.bus)
        session = open_session_from_args(args)
    except InputError:
        plant.close()
        if bus is not None:
            bus.shutdown()
        raise
    try:
        log = open_log_writer(args.record, background=args.afap) if args.record else None
    except ValueError as err:
        raise InputError("--record", str(err)) from None
    frames = FrameSink(bus, log)
    truth = TruthSink(
        StreamPublisher(vehicle_id, "truth", session, args.truth),
        RerunLog.from_args(args, "fume_emulator", recording_id=f"{vehicle_id}-{args.seed}"),
        wall_clock=not args.afap,
    )
    advice = AdviceListener(session, vehicle_id) if args.follow_advice and session is not None else None
    if advice is not None and args.zenoh_config is None:
        print(OPEN_ADVICE_WARNING, file=sys.stderr)
    run_info = _serve_run_info(session, vehicle_id, args, settings) if session is not None else None
    signal.signal(signal.SIGTERM, _raise_interrupt)
    if not args.quiet:
        where = f"log {args.record}" if args.afap else f"bus {args.bus or default_spec()}"
        print(
            f"emulating {vehicle.name} ({settings.mass_kg:.0f} kg) on {cycle.name} "
            f"({settings.end_s:.0f} s) → {where}" + (f", scenario {scenario.name}" if scenario else ""),
            file=sys.stderr,
        )
    complete = False  # a run that fails half-way leaves no log, truth or recording under the final names
    try:
        with plant:
            try:
                emulation = Emulation(settings, plant, engine, args.realism)
            except ValueError as err:
                raise InputError("--plant", str(err)) from None
            progress = None if args.quiet or not args.afap else _progress
            try:
                summary = emulation.run(
                    frames, truth, realtime=not args.afap, progress=progress, advice=advice
                )
            except EngineNotFound as err:
                print(f"fume-emulator: {err}", file=sys.stderr)
                return 1
        complete = True
    finally:
        frames.close(complete)
        truth.close(complete)
        if advice is not None:
            advice.close()
        if run_info is not None:
            run_info.undeclare()
        if session is not None:
            session.close()
    if not args.quiet:
        print(summary.describe(bus_profile.bitrate), file=sys.stderr)
    if args.summary_json:
        figures = summary.figures(bus_profile.bitrate) | {"safe_release": summary.safe_release}
        atomic.write_text(args.summary_json, json.dumps(figures, indent=1))
    return 0 if summary.safe_release is None else 1


def _engine_link(args: argparse.Namespace, profile: BusProfile, inertia_kgm2: float) -> EngineLink:
    from emulator.engine.link import EngineLink, LinkSettings
    from emulator.engine.split import ENGINE_ECU

    engine_ecu = profile.ecus.get(ENGINE_ECU)
    eec1 = profile.messages.get("EEC1")
    if engine_ecu is None or eec1 is None or eec1.period_s <= 0:
        raise InputError(
            f"{profile.source}", "an external engine needs an engine ECU sending EEC1 periodically"
        )
    address = engine_ecu.address
    return EngineLink(
        LinkSettings(
            absorber=args.absorber,
            engine_address=address,
            absorber_address=address if args.absorber_address is None else args.absorber_address,
            load_pgn=args.load_pgn,
            eec1_period_s=eec1.period_s,
            too_slow_ms=args.too_slow_ms,
            silence_periods=args.engine_silence_periods,
            inertia_kgm2=inertia_kgm2,
        )
    )


def _serve_run_info(session: Any, vehicle_id: str, args: argparse.Namespace, settings: RunSettings) -> Any:
    """Answers ``fume/<vehicle>/run_info`` with what this run is (for ``fume record``'s metadata)."""
    info = json.dumps(
        {
            "vehicle": settings.vehicle.id,
            "vehicle_id": vehicle_id,
            "cycle": settings.cycle.name,
            "route": args.route,
            "seed": args.seed,
            "realism": args.realism,
            "unit": args.seed if args.unit is None else args.unit,
            "payload_kg": args.payload_kg,
            "bus_profile": args.bus_profile or settings.vehicle.bus_profile,
            "bitrate": settings.bus_profile.bitrate,
            "plant": args.plant,
            "scenario": args.scenario,
            "duration_s": args.duration,
            "started_unix": time.time(),
        }
    )
    key = f"fume/{vehicle_id}/run_info"
    return session.declare_queryable(key, lambda query: query.reply(key, info))


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _progress(t: float, end: float) -> None:
    print(f"  {100 * t / end:5.1f} %  t = {t:7.1f} s", file=sys.stderr, flush=True)
