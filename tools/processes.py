"""Start the emulator and the agent as separate OS processes on one bus, with a zenoh hub beside them.

Used by the demo and by the HIL tests, so both exercise exactly what a bench engineer runs.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path


def free_tcp_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@dataclass(frozen=True)
class Bench:
    """One run's wiring: the bus everyone shares and the zenoh endpoint the hub listens on."""

    bus: str
    zenoh_endpoint: str
    vehicle_id: str = "lmtv"

    @classmethod
    def on_free_ports(cls, bus: str | None = None, vehicle_id: str = "lmtv") -> Bench:
        if bus is None:
            from fume_hil.bus import default_spec

            bus = default_spec()
        return cls(bus, f"tcp/127.0.0.1:{free_tcp_port()}", vehicle_id)

    def zenoh_args(self) -> list[str]:
        return ["--zenoh-connect", self.zenoh_endpoint]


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


def record_afap(log: Path, *args: str, timeout_s: float = 900.0) -> subprocess.CompletedProcess:
    """``fume-emulator run ... --afap --record LOG``, zenoh off; raises if the emulator fails."""
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "emulator.cli",
            "run",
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
