"""``fume-engine run``: the engine of a vehicle profile on an emulated dynamometer, on a live bus.

It claims the engine's address, sends the engine ECU's groups (EEC1/2/3, EC1 by BAM, LFE1, ET1, ...),
takes the pedal from the cab controller's EEC2 and obeys TSC1 and the absorber's load-torque command,
until SIGINT/SIGTERM or --duration.
"""

from __future__ import annotations

import argparse
import signal
import sys

from fume_hil.errors import InputError
from fume_hil.j1939.override import DEFAULT_LOAD_PGN, check_load_pgn
from fume_hil.options import integer, number
from fume_hil.realtime import add_realtime_argument, apply_realtime


def _address(text: str) -> int:
    value = int(text, 0)
    if not 0 <= value <= 0xFD:
        raise argparse.ArgumentTypeError(f"{text} is not a J1939 address 0..0xFD")
    return value


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("run", help="run the engine on the bench", description=__doc__)
    parser.add_argument("--vehicle", default="lmtv", help="vehicle profile whose engine runs (default lmtv)")
    parser.add_argument("--bus", help="bus spec (default: socketcan:vcan0 if present, else udp_multicast)")
    parser.add_argument("--bus-profile", help="bus profile name or .toml path (default: the vehicle's)")
    parser.add_argument(
        "--plant",
        default="builtin",
        help="engine model: builtin, fmu:PATH or mapping:PATH.toml; it needs a load_torque_nm input",
    )
    parser.add_argument("--seed", type=integer(0), default=11)
    parser.add_argument("--duration", type=number(above=0.0), help="stop after this many seconds")
    parser.add_argument(
        "--realism",
        default="typical",
        help="the engine ECU's torque report and friction map as a real unit's, drawn from --seed: ideal "
        "(exact), typical or harsh (default typical)",
    )
    parser.add_argument(
        "--absorber-address",
        type=_address,
        help="where the dyno's commands are addressed (default: the engine's)",
    )
    parser.add_argument(
        "--load-pgn",
        type=lambda x: int(x, 0),
        default=DEFAULT_LOAD_PGN,
        help="PGN of the load-torque command",
    )
    parser.add_argument(
        "--command-latency-ms", type=float, default=0.0, help="injected: commands act this late"
    )
    parser.add_argument(
        "--report-latency-ms", type=float, default=0.0, help="injected: frames leave this late"
    )
    parser.add_argument("--quiet", action="store_true", help="no summary")
    add_realtime_argument(parser)
    parser.set_defaults(func=run)


def _check(args: argparse.Namespace) -> None:
    from emulator.realism import check_level

    check_level(args.realism)
    try:
        check_load_pgn(args.load_pgn)
    except ValueError as err:
        raise InputError("--load-pgn", str(err)) from None
    for name in ("command_latency_ms", "report_latency_ms"):
        if not 0 <= getattr(args, name) <= 1000:
            raise InputError(f"--{name.replace('_', '-')}", f"{getattr(args, name):g} is outside 0..1000 ms")


def run(args: argparse.Namespace) -> int:
    from bus_profiles import load_bus_profile
    from emulator.engine.ecu import EngineBench, EngineBenchSettings
    from emulator.engine.split import ENGINE_ECU, engine_side
    from emulator.plant import open_plant
    from emulator.realism import Realism
    from emulator.sinks import FrameSink
    from emulator.vehicles import ProfileError, load_vehicle
    from fume_hil.bus import default_spec, open_bus

    _check(args)
    apply_realtime(args.realtime_priority, "fume-engine")
    try:
        vehicle = load_vehicle(args.vehicle)
    except ProfileError as err:
        raise InputError("--vehicle", str(err)) from None
    profile = engine_side(load_bus_profile(args.bus_profile or vehicle.bus_profile))
    address = profile.ecus[ENGINE_ECU].address
    settings = EngineBenchSettings(
        address=address,
        absorber_address=address if args.absorber_address is None else args.absorber_address,
        load_pgn=args.load_pgn,
        duration_s=args.duration,
        command_latency_s=args.command_latency_ms / 1000.0,
        report_latency_s=args.report_latency_ms / 1000.0,
    )
    try:
        plant = open_plant(args.plant)
    except ValueError as err:
        raise InputError("--plant", str(err)) from None
    with plant:
        try:
            # The ECU's torque report and friction map: state keys its groups read, beside the parameters.
            ecu = Realism.draw(args.realism, vehicle, 0.0, args.seed).ecu_state()
            bench = EngineBench(settings, profile, plant, vehicle.parameters_for(0.0) | ecu, args.seed)
        except ValueError as err:
            raise InputError("--plant", str(err)) from None
        bus = open_bus(args.bus)
        frames = FrameSink(bus, None)
        signal.signal(signal.SIGTERM, _raise_interrupt)
        if not args.quiet:
            print(
                f"engine of {vehicle.name} at {address:#04x} on a dynamometer (commands to "
                f"{settings.absorber_address:#04x}) → bus {args.bus or default_spec()}",
                file=sys.stderr,
            )
        try:
            summary = bench.run(frames)
        finally:
            frames.close()
    if not args.quiet:
        print(summary.describe(), file=sys.stderr)
    return 0


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt
