"""The agent is listen-only: over a whole live run, a third node on the bus hears exactly the frames the
emulator says it sent, so the agent sent none."""

from __future__ import annotations

import json
import threading
import time
from collections import Counter

from fume_hil.bus import open_bus
from tools.processes import AGENT_DRAIN_S, AGENT_READY_S, running, stop, wait_for

RUN_S = 10.0


def test_agent_sends_no_frame_during_a_run(bench, tmp_path):
    sniffer = open_bus(bench.bus)
    heard: Counter[int] = Counter()  # frames by source address
    done = threading.Event()

    def listen() -> None:
        while not done.is_set():
            frame = sniffer.recv(timeout=0.1)
            if frame is not None:
                heard[frame.arbitration_id & 0xFF if frame.is_extended_id else -1] += 1

    listener = threading.Thread(target=listen, daemon=True)
    listener.start()
    summary_path = tmp_path / "emulator.json"
    try:
        # The agent is up before the emulator's first frame and down after its last: its whole life is
        # within the sniffer's.
        with running("fume_agent.cli", bench.agent_args("--no-zenoh", "--quiet")) as agent:
            time.sleep(AGENT_READY_S)
            emulator_run = bench.emulator_args(
                RUN_S, "--no-zenoh", "--quiet", "--summary-json", str(summary_path)
            )
            with running("emulator.cli", emulator_run, log=tmp_path / "emulator.log") as emulator:
                assert wait_for(emulator, RUN_S + 60) == 0, (tmp_path / "emulator.log").read_text()
            time.sleep(AGENT_DRAIN_S)
            assert stop(agent) == 0
        time.sleep(0.5)  # the last datagrams are in the sniffer's socket
    finally:
        done.set()
        listener.join()
        sniffer.shutdown()
    summary = json.loads(summary_path.read_text())
    sent = summary["frames"] - summary["send_errors"]
    print(f"emulator sent {sent} frames; the bus carried {sum(heard.values())}: {dict(heard)}")
    assert sent > 100 * RUN_S
    assert sum(heard.values()) == sent
