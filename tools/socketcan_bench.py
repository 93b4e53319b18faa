"""One live run on a real SocketCAN ``vcan0``: the kernel's J1939 stack and candump listening, the agent as
its own process, then the emulator in real time; every output lands in one folder.

On a kernel with vcan (a laptop, a bench) it runs here; elsewhere inside the VM of :mod:`tools.vcan_vm`.
The run is one shell script, so that under CPU emulation nothing but the programs themselves costs time:
the J1939 peer and candump start first (they must see the address claims), the agent next, and the
emulator only once the kernel lists the agent's CAN socket among vcan0's receivers (importing the agent
takes tens of seconds under emulation). The agent runs niced below the emulator and is stopped only once
it has read everything queued for it. Files: ``j1939.jsonl`` (what the kernel's stack delivered),
``candump.log`` (every frame, candump's log format), ``truth.jsonl``, ``estimates.jsonl``,
``emulator.json`` (the emulator's summary), each program's log and exit status (``*.status``), and the
seconds each wait took (``*_ready_s``, ``agent_drained_s``).
"""

from __future__ import annotations

import compileall
import os
import shlex
import shutil
import subprocess
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from tools import vcan_vm
from tools.ideal_world import IDEAL, agent_installation_args
from tools.processes import prior_mass_args

PEER_SCRIPT = Path(__file__).with_name("j1939_peer.py")
WAIT_TIMEOUT_S = 300  # for each program to get ready: the agent's imports take about a minute under emulation
AGENT_DRAIN_S = 3  # the agent releases estimates a couple of seconds after the frames
# Under CPU emulation the agent may still be reading its receive queue when the emulator ends: it is
# stopped only once it has been idle (less than this much CPU in a second, in clock ticks) for a while.
AGENT_IDLE_TICKS_PER_S = 10
AGENT_IDLE_S = 2
# The emulator's pace is what real time means here; the agent reads kernel-stamped frames from a deep
# queue (tools.vcan_vm), so it may lag and catch up. It yields the CPU to the emulator.
AGENT_NICENESS = 10
PACKAGES = ("fume_hil", "emulator", "fume_agent", "bus_profiles", "drive_cycles", "tools")


# Under CPU emulation the emulator keeps real time beside the agent only with fewer frames: the groups
# sent every 10-20 ms go at 50-100 ms (about 120 frames/s instead of 330), every other group as profiled.
REDUCED_PERIODS_MS = {"EEC1": 100, "EEC2": 100, "ETC1": 50, "VDC2": 50}
# Oil pump worn to 15 % from OIL_PUMP_WEAR_AT_S: the engine ECU raises both oil-pressure DTCs (low and
# very low), so DM1 carries two and goes out by BAM.
OIL_PUMP_WEAR_AT_S = 30.0
OIL_PUMP_HEALTH = 0.15


@dataclass(frozen=True)
class Workload:
    """What the emulator plays: the defaults are the udp_multicast live test's, on a shorter cycle and a
    reduced bus profile (:data:`REDUCED_PERIODS_MS`), with the oil pump wearing out (two DTCs)."""

    duration_s: float
    vehicle: str = "lmtv"
    cycle: str = "vecto_regional"
    payload_kg: float = 1500.0
    seed: int = 7
    reduced_periods_ms: Mapping[str, int] = field(default_factory=lambda: dict(REDUCED_PERIODS_MS))
    oil_pump_wear_at_s: float | None = OIL_PUMP_WEAR_AT_S


def reduced_profile(profile_text: str, periods_ms: Mapping[str, int]) -> str:
    """A bus profile's TOML with ``period_ms`` of the named ``[messages.X]`` tables replaced."""
    lines, table, replaced = [], None, set()
    for line in profile_text.splitlines():
        if line.startswith("["):
            table = line.strip("[] ").removeprefix("messages.") if line.startswith("[messages.") else None
        if table in periods_ms and line.split("=")[0].strip() == "period_ms":
            line = f"period_ms = {periods_ms[table]}  # reduced for a CPU-emulated VM"
            replaced.add(table)
        lines.append(line)
    missing = sorted(set(periods_ms) - replaced)
    if missing:
        raise ValueError(f"bus profile has no period_ms in [messages.{missing[0]}]")
    return "\n".join(lines) + "\n"


def oil_pump_scenario(at_s: float) -> str:
    return f"""[scenario]
name = "oil_pump_worn"
description = "oil pump at {100 * OIL_PUMP_HEALTH:.0f} % from {at_s:g} s: low and very low oil pressure"

[[events]]
kind = "oil_pump_wear"
at_s = {at_s}
health = {OIL_PUMP_HEALTH}
"""


def _write_inputs(out: Path, workload: Workload) -> list[str]:
    """The bus profile and scenario files of the run, as emulator options."""
    options = []
    if workload.reduced_periods_ms:
        profile = out / f"{workload.vehicle}_reduced.toml"
        shipped = resources.files("bus_profiles").joinpath(f"{workload.vehicle}.toml").read_text()
        profile.write_text(reduced_profile(shipped, workload.reduced_periods_ms))
        options += ["--bus-profile", str(profile)]
    if workload.oil_pump_wear_at_s is not None:
        scenario = out / "oil_pump_worn.toml"
        scenario.write_text(oil_pump_scenario(workload.oil_pump_wear_at_s))
        options += ["--scenario", str(scenario)]
    return options


def _raw_receivers() -> str:
    """A shell expression: how many raw CAN sockets the kernel has registered on vcan0."""
    return "$(grep -c ' raw$' /proc/net/can/rcvlist_all)"


def _wait_for_receivers(count: str, what: str, out: str) -> str:
    """Shell lines: wait until vcan0 has more than ``count`` raw receivers; the seconds waited to a file."""
    return f"""waited=0
while [ {_raw_receivers()} -le {count} ] && [ $waited -lt {WAIT_TIMEOUT_S} ]; do
  sleep 1; waited=$((waited + 1))
done
echo "$waited" > {out}/{what}_ready_s
"""


def _wait_until_idle(pid: str, out: str) -> str:
    """Shell lines: wait until process ``pid`` has used little CPU for AGENT_IDLE_S seconds (it has read
    everything queued for it); the seconds waited to a file."""
    ticks = f"$(awk '{{print $14 + $15}}' /proc/{pid}/stat)"
    return f"""waited=0; idle=0; last={ticks}
while [ $idle -lt {AGENT_IDLE_S} ] && [ $waited -lt {WAIT_TIMEOUT_S} ]; do
  sleep 1; waited=$((waited + 1)); now={ticks}
  if [ $((now - last)) -lt {AGENT_IDLE_TICKS_PER_S} ]; then idle=$((idle + 1)); else idle=0; fi
  last=$now
done
echo "$waited" > {out}/agent_drained_s
"""


def script(out: Path, workload: Workload) -> str:
    """The shell script of the run, writing into ``out``."""
    python = shlex.quote(sys.executable)
    o = shlex.quote(str(out))
    interface = vcan_vm.INTERFACE
    emulator = [
        "run",
        "--vehicle",
        workload.vehicle,
        "--cycle",
        workload.cycle,
        "--payload-kg",
        str(workload.payload_kg),
        "--seed",
        str(workload.seed),
        "--duration",
        str(workload.duration_s),
        "--bus",
        f"socketcan:{interface}",
        "--no-zenoh",
        "--quiet",
        "--truth",
        f"{out}/truth.jsonl",
        "--summary-json",
        f"{out}/emulator.json",
        # The world the accuracy floors were set in (tools/ideal_world.py), the oracle beside the outputs
        # so that a VM sharing only that folder reads it too.
        "--realism",
        IDEAL,
    ]
    emulator += _write_inputs(out, workload)
    agent = ["run", "--vehicle", workload.vehicle, "--bus", f"socketcan:{interface}", "--no-zenoh"]
    agent += agent_installation_args(workload.vehicle, IDEAL, out)
    agent += prior_mass_args(workload.vehicle, workload.payload_kg)  # 20 % off: the floors prove learning
    agent += ["--estimates", f"{out}/estimates.jsonl"]
    path = os.environ.get("PYTHONPATH")
    python_path = f"export PYTHONPATH={shlex.quote(path)}" if path else ""
    return f"""#!/bin/sh
export PYTHONUNBUFFERED=1
{python_path}
before={_raw_receivers()}
{python} -S {shlex.quote(str(PEER_SCRIPT))} {interface} {o}/j1939.jsonl 2> {o}/peer.log &
peer=$!
candump -L {interface} > {o}/candump.log 2> {o}/candump.err &
dump=$!
{_wait_for_receivers("$before", "candump", o)}
nice -n {AGENT_NICENESS} {python} -m fume_agent.cli {shlex.join(agent)} > {o}/agent.log 2>&1 &
agent=$!
{_wait_for_receivers("$((before + 1))", "agent", o)}
waited=0
until grep -q listening {o}/peer.log || [ $waited -ge {WAIT_TIMEOUT_S} ]; do
  sleep 1; waited=$((waited + 1))
done
{python} -m emulator.cli {shlex.join(emulator)} > {o}/emulator.log 2>&1
echo $? > {o}/emulator.status
sleep {AGENT_DRAIN_S}
{_wait_until_idle("$agent", o)}
kill -TERM $agent; wait $agent; echo $? > {o}/agent.status
kill -INT $dump $peer; wait $dump; echo $? > {o}/candump.status; wait $peer; echo $? > {o}/peer.status
"""


def run(out: Path, workload: Workload, timeout_s: float = 900.0) -> str:
    """Run the workload into ``out``: ``"native"`` on this kernel's vcan0, else ``"vm"``. Raises
    RuntimeError when the run itself did not happen (the reason and the VM's console in the message)."""
    out.mkdir(parents=True, exist_ok=True)
    run_script = out / "run.sh"
    run_script.write_text(script(out, workload))
    run_script.chmod(0o755)
    _precompile()
    if vcan_vm.host_has_vcan():
        path = os.environ.get("PATH", "")
        if shutil.which("candump") is None:
            path = os.pathsep.join([str(vcan_vm.can_utils_bin()), path])
        env = dict(os.environ, PATH=path)
        subprocess.run(["sh", str(run_script)], check=True, timeout=timeout_s, env=env)
        return "native"
    console = out / "vm.log"
    status = vcan_vm.run_in_vm(f"sh {shlex.quote(str(run_script))}", [out], timeout_s=timeout_s, log=console)
    if status != 0:
        raise RuntimeError(f"the VM run ended with status {status}:\n{console.read_text()[-4000:]}")
    return "vm"


def _precompile() -> None:
    """Byte-compile the project here: the VM sees this tree read-only and could not cache what it compiles."""
    root = Path(__file__).resolve().parent.parent
    for package in PACKAGES:
        compileall.compile_dir(root / package, quiet=1)
