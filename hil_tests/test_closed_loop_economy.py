"""Closed loop: the agent's fuel-economy advice, followed by the emulator's driver, lowers the fuel the
emulator measures for the same distance.

Two benches run side by side, each a real-time emulator and an agent on a private udp_multicast bus
with its own zenoh hub: the LMTV on the EPA 55 mph highway cycle (89 km/h, with grade), once as the
trace drives it and once with ``--follow-advice``. The agent learns mass, road load and fuel map from
the bus and advises a lower cruise speed; the advised run must use at least MIN_SAVING_PCT less fuel
(emulator truth, fuel_used_l) over the distance both runs covered.
"""

from __future__ import annotations

import json
import time
from contextlib import ExitStack
from pathlib import Path

import numpy as np

from fume_hil.streams import StreamCollector, read_jsonl
from tools import processes
from tools.processes import AGENT_DRAIN_S, AGENT_READY_S, Bench, running, wait_for

CYCLE = "epa_55mph"
CYCLE_S = 90.0
MIN_SAVING_PCT = 4.0


def _fuel_at(hub: StreamCollector, distance_m: float) -> float:
    """Fuel used (truth) when the truck had covered `distance_m`."""
    distance = [s.value for s in hub.samples("truth", "distance_m")]
    fuel = [s.value for s in hub.samples("truth", "fuel_used_l")]
    n = min(len(distance), len(fuel))
    return float(np.interp(distance_m, distance[:n], fuel[:n]))


def test_following_advice_saves_fuel(tmp_path: Path) -> None:
    runs = {"baseline": (), "advised": ("--follow-advice",)}
    benches = {name: Bench.private() for name in runs}
    with ExitStack() as stack:
        hubs = {name: stack.enter_context(processes.hub(bench)) for name, bench in benches.items()}
        agents, emulators = {}, {}
        for name, bench in benches.items():
            folder = tmp_path / name
            folder.mkdir()
            args = bench.agent_args("--advice", str(folder / "advice.jsonl"), save_to=folder)
            agents[name] = stack.enter_context(running("fume_agent.cli", args, log=folder / "agent.log"))
        time.sleep(AGENT_READY_S)
        for name, bench in benches.items():
            folder = tmp_path / name
            # zenoh peers do not forward between each other: the emulator listens, and the hub's
            # gossip brings the agent to it.
            listen = ("--zenoh-listen", f"tcp/127.0.0.1:{processes.free_tcp_port()}")
            summary = ("--summary-json", str(folder / "summary.json"))
            args = bench.emulator_args(CYCLE_S, *runs[name], *listen, *summary, cycle=CYCLE)
            emulators[name] = stack.enter_context(running("emulator.cli", args, log=folder / "emulator.log"))
        for name, emulator in emulators.items():
            log = (tmp_path / name / "emulator.log").read_text
            assert wait_for(emulator, CYCLE_S + 60) == 0, log()
        time.sleep(AGENT_DRAIN_S)
        for name, agent in agents.items():
            assert processes.stop(agent) == 0, (tmp_path / name / "agent.log").read_text()
        for name in runs:
            print(f"--- {name}", (tmp_path / name / "emulator.log").read_text(), sep="\n")
            print((tmp_path / name / "agent.log").read_text())

        summaries = {name: json.loads((tmp_path / name / "summary.json").read_text()) for name in runs}
        assert summaries["baseline"]["advice_followed"] == 0
        assert summaries["advised"]["advice_followed"] >= 1, "the driver never took the advice"
        advice = read_jsonl(tmp_path / "advised" / "advice.jsonl")
        cruise = [sample for sample in advice if sample.name == "cruise_speed"]
        assert cruise, "no cruise-speed advice"
        assert 0 < cruise[0].extra["speed_mps"] < 89 / 3.6
        assert any(sample.name == "trip_summary" for sample in advice)
        # The advice stream reached the hub too, on fume/<vehicle>/advice.
        assert hubs["advised"].samples("advice", "cruise_speed")

        distance = min(summary["distance_m"] for summary in summaries.values())
        fuel = {name: _fuel_at(hubs[name], distance) for name in runs}
        saving_pct = 100 * (1 - fuel["advised"] / fuel["baseline"])
        print(
            f"fuel over the first {distance:.0f} m: baseline {fuel['baseline']:.3f} L, "
            f"advised {fuel['advised']:.3f} L ({saving_pct:.1f} % less)"
        )
        assert saving_pct >= MIN_SAVING_PCT
