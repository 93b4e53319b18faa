"""Start the emulator and the agent as separate OS processes on one bus, with a zenoh hub beside them.

Used by the demo, the HIL tests and the live benchmarks, so all exercise exactly what a bench engineer runs.
"""

from __future__ import annotations

import os
import random
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from fume_hil.streams import Sample, StreamCollector, zenoh_config
from tools.ideal_world import IDEAL, agent_installation_args

AGENT_READY_S = 2.0  # the agent must be listening before the engine's first EC1 broadcast
AGENT_DRAIN_S = 3.0  # the agent releases estimates a couple of seconds after the frames


def free_tcp_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def private_multicast_bus() -> str:
    """A udp_multicast group and port no other run on this host is using, so runs never hear each other."""
    group = f"239.74.{random.randint(1, 254)}.{random.randint(1, 254)}"
    return f"udp_multicast:{group}:{_free_udp_port()}"


@dataclass(frozen=True)
class Bench:
    """One run's wiring: the bus everyone shares and the zenoh endpoint the hub listens on (None: zenoh off).

    ``vehicle_id`` names the emulator's vehicle profile and the agent's installation as well (the built-in
    ones share their names).
    """

    bus: str
    zenoh_endpoint: str | None
    vehicle_id: str = "lmtv"

    @classmethod
    def on_free_ports(cls, bus: str | None = None, vehicle_id: str = "lmtv") -> Bench:
        if bus is None:
            from fume_hil.bus import default_spec

            bus = default_spec()
        return cls(bus, f"tcp/127.0.0.1:{free_tcp_port()}", vehicle_id)

    @classmethod
    def private(cls, vehicle_id: str = "lmtv") -> Bench:
        """On a private udp_multicast bus (see :func:`private_multicast_bus`) and a free zenoh port."""
        return cls.on_free_ports(private_multicast_bus(), vehicle_id)

    def _zenoh_args(self) -> list[str]:
        return ["--no-zenoh"] if self.zenoh_endpoint is None else ["--zenoh-connect", self.zenoh_endpoint]

    def emulator_args(
        self,
        duration_s: float,
        *extra: str,
        cycle: str | None = None,
        bus_profile: str | None = None,
        save_to: Path | None = None,
        realism: str = IDEAL,
    ) -> list[str]:
        """``emulator.cli`` arguments for a real-time run, truth to the hub; ``save_to`` is a folder for its
        truth.jsonl and emulator.rrd. Unset options keep the CLI's defaults (the vehicle's cycle and bus),
        except ``realism``: ideal unless asked, the world the tests' accuracy floors were measured in."""
        args = ["run", "--vehicle", self.vehicle_id, "--bus", self.bus, "--duration", str(duration_s)]
        args += ["--realism", realism]
        if cycle is not None:
            args += ["--cycle", cycle]
        if bus_profile is not None:
            args += ["--bus-profile", bus_profile]
        if save_to is not None:
            args += ["--truth", str(save_to / "truth.jsonl"), "--rerun-save", str(save_to / "emulator.rrd")]
        return [*args, *self._zenoh_args(), *extra]

    def agent_args(self, *extra: str, save_to: Path | None = None, realism: str = IDEAL) -> list[str]:
        """``fume_agent.cli`` arguments for a live run, estimates to the hub; ``save_to`` is a folder for its
        estimates.jsonl and agent.rrd; ``realism``: the world the emulator runs, whose installation the agent
        gets (the oracle in the ideal one, see tools/ideal_world.py)."""
        args = ["run", "--vehicle", self.vehicle_id, "--bus", self.bus]
        args += agent_installation_args(self.vehicle_id, realism)
        if save_to is not None:
            args += ["--estimates", str(save_to / "estimates.jsonl")]
            args += ["--rerun-save", str(save_to / "agent.rrd")]
        return [*args, *self._zenoh_args(), *extra]


@contextmanager
def hub(bench: Bench, on_sample: Callable[[str, Sample], None] | None = None) -> Iterator[StreamCollector]:
    """A zenoh peer listening on the bench endpoint (scouting off), collecting every sample of its vehicle;
    the subscriber is undeclared before the session closes."""
    import zenoh

    if bench.zenoh_endpoint is None:
        raise ValueError("this bench has zenoh off")
    session = zenoh.open(zenoh_config(listen=[bench.zenoh_endpoint]))
    try:
        collector = StreamCollector(session, bench.vehicle_id, on_sample)
        try:
            yield collector
        finally:
            collector.close()
    finally:
        session.close()


def spawn(module: str, args: Sequence[str], log: Path | None = None) -> subprocess.Popen:
    """``python -m module args`` with stdout/stderr to ``log`` (or inherited)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    stream = log.open("w") if log is not None else None
    try:
        return subprocess.Popen(
            [sys.executable, "-m", module, *args],
            stdout=stream,
            stderr=subprocess.STDOUT if stream else None,
            env=env,
        )
    finally:
        if stream is not None:
            stream.close()


@contextmanager
def running(module: str, args: Sequence[str], log: Path | None = None) -> Iterator[subprocess.Popen]:
    """:func:`spawn`, and :func:`stop` on the way out whatever happened, so that no process strays."""
    process = spawn(module, args, log)
    try:
        yield process
    finally:
        stop(process)


# Each shipped bus profile (bus_profiles/*.toml) with the vehicle it is the network of.
BUS_PROFILE_VEHICLES = {
    "lmtv": "lmtv",
    "lmtv_legacy": "lmtv",
    "mrap": "mrap",
    "mrap_stress": "mrap",
    "class8": "class8",
    "class8_tractor": "class8",
}


def record_afap(
    log: Path, *args: str, timeout_s: float = 900.0, realism: str = IDEAL
) -> subprocess.CompletedProcess:
    """``fume-emulator run ... --afap --record LOG --realism REALISM``, zenoh off; raises if the emulator
    fails. ``realism`` is ideal unless asked: the world the tests' and benchmarks' floors were measured in."""
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "emulator.cli",
            "run",
            *("--realism", realism),  # before args: a --realism among them wins
            *args,
            "--afap",
            "--record",
            str(log),
            "--no-zenoh",
            "--quiet",
        ],
        check=True,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


def stop(process: subprocess.Popen, timeout_s: float = 15.0) -> int:
    """SIGTERM, then SIGKILL if it does not finish writing in time."""
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
    return process.returncode


def wait_for(process: subprocess.Popen, timeout_s: float) -> int:
    deadline = time.monotonic() + timeout_s
    while process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    if process.poll() is None:
        stop(process)
        raise TimeoutError(f"{process.args[2]} did not finish within {timeout_s:.0f} s")
    return process.returncode


def wait_for_output(log: Path, text: str, timeout_s: float = 120.0) -> None:
    """Until a process started with ``log`` has written ``text`` there: readiness it announces itself
    (its bus open), where a fixed sleep is too short on a loaded machine (the imports alone take seconds)."""
    deadline = time.monotonic() + timeout_s
    while text not in log.read_text(errors="replace"):
        if time.monotonic() > deadline:
            raise TimeoutError(f"{log}: no {text!r} within {timeout_s:.0f} s")
        time.sleep(0.1)


PRIOR_OFF = 0.20  # issue 20: every floor starts the agent's prior mass at least 15 % off the truth


def prior_mass_args(vehicle: str, payload_kg: float, off: float = PRIOR_OFF) -> list[str]:
    """``--prior-mass-kg`` ``off`` (a share, either sign) from the true mass of ``vehicle`` carrying
    ``payload_kg``, so that a floor the estimate meets proves it learned (its vehicle profile's curb mass:
    realism varies the truck's losses and sensors, not its weight)."""
    from emulator.vehicles import load_vehicle

    true_kg = load_vehicle(vehicle).curb_mass_kg + payload_kg
    return ["--prior-mass-kg", f"{true_kg * (1 + off):.0f}"]


def replay_offline(
    log: Path, vehicle: str, *args: str, realism: str = IDEAL, timeout_s: float | None = None
) -> subprocess.CompletedProcess:
    """``fume-agent replay LOG --vehicle VEHICLE ...``, zenoh off and quiet, on the installation of the world
    the recording was made in (``realism``: the oracle in the ideal one); raises if the agent fails."""
    replay = ["replay", str(log), "--vehicle", vehicle, *agent_installation_args(vehicle, realism)]
    return subprocess.run(
        [sys.executable, "-m", "fume_agent.cli", *replay, *args, "--no-zenoh", "--quiet"],
        check=True,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )
