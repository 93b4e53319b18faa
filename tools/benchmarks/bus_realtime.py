"""Benchmark: the emulator in real time at 80 % of a 250 kbit/s bus over udp_multicast, received by another
process: schedule lateness (p50/p99/max) and frames lost, against the same vehicle's normal bus (~20 %)
measured in the same run as the baseline.

    python -m tools.benchmarks.bus_realtime [--duration 30]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from tools.processes import Bench, private_multicast_bus, running, wait_for


def _run(profile: str, duration: float, folder: Path) -> dict[str, float]:
    bench = Bench(private_multicast_bus(), None, "mrap")
    counts, summary = folder / f"{profile}.counts.json", folder / f"{profile}.summary.json"
    emulator_run = bench.emulator_args(
        duration, "--quiet", "--summary-json", str(summary), bus_profile=profile
    )
    with running("tools.benchmarks.bus_receiver", ["--bus", bench.bus, "--out", str(counts)]) as receiver:
        time.sleep(1.5)
        with running("emulator.cli", emulator_run) as emulator:
            wait_for(emulator, duration + 60)
        wait_for(receiver, 60)
    figures = json.loads(summary.read_text())
    figures["received"] = json.loads(counts.read_text())["frames"]
    figures["lost"] = figures["frames"] - figures["received"]
    return figures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=30.0)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        results = {profile: _run(profile, args.duration, Path(folder)) for profile in ("mrap", "mrap_stress")}
    for profile, f in results.items():
        print(
            f"  {profile:<12} load {100 * f['bus_load']:5.1f} %  "
            f"{f['frames'] / f['sim_time_s']:6.0f} frames/s  "
            f"lateness p50 {f['lateness_p50_ms']:.3f} ms  p99 {f['lateness_p99_ms']:.3f} ms  "
            f"max {f['lateness_max_ms']:.2f} ms  sent {f['frames']}  lost {f['lost']}"
        )
    base, stress = results["mrap"], results["mrap_stress"]
    print(
        f"80 % load: p99 lateness {stress['lateness_p99_ms']:.3f} ms = "
        f"{stress['lateness_p99_ms'] / base['lateness_p99_ms']:.2f} x the normal bus; "
        f"lost {stress['lost']} of {stress['frames']} frames"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
