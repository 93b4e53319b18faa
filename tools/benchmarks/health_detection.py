"""Benchmark: the health monitor's detection delay per fault × vehicle, and its false alarms over healthy
driving across vehicles × cycles × payloads, each an --afap recording replayed with ``--health``.

Faults (steps, each on a healthy run's recording of the same seed): engine friction 1.1x on the VECTO
regional cycle (few stops: the force balance must find it) and on the HHDDT transient (stop and go:
the free-idle residual), BSFC 1.05x on VECTO regional. Delay is from the fault's onset to the first
alarm for it, in seconds of simulation and of driving. Baseline, from the same run: a fixed
threshold on each block's z-score with the CUSUM's false-alarm rate (one-sided normal tail 1/ARL0),
the plain detector the CUSUM is judged against; the table ends with the ratio of the two delays.

    python -m tools.benchmarks.health_detection [--quick] [--jobs 2] [--json results.json]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

from emulator.vehicles import load_vehicle
from fume_agent.health.detectors import shewhart_threshold
from fume_agent.health.monitor import CHANNELS, CUSUM_K, FALSE_ALARM_MARGIN, HORIZON_S
from fume_hil import atomic
from fume_hil.streams import Sample, read_jsonl
from tools.benchmarks import run_cases
from tools.health_scoring import ALARMS, alarm_time, detection, driving_seconds, false_alarms
from tools.processes import record_afap
from tools.scoring import by_name

VEHICLES = ("lmtv", "mrap", "class8")
CYCLES = ("hhddt_transient", "vecto_regional", "vecto_long_haul", "epa_65mph", "tactical:1")
PAYLOAD_SHARES = (0.2, 0.8)
FAULTS = {
    # name: (cycle, kind, severity field and value, onset, the alarms that answer it)
    "friction 1.1x regional": (
        "vecto_regional",
        "friction",
        "multiplier = 1.1",
        900.0,
        ("engine_friction", "force_balance"),
    ),
    "friction 1.1x transient": (
        "hhddt_transient",
        "friction",
        "multiplier = 1.1",
        400.0,
        ("engine_friction", "force_balance"),
    ),
    "bsfc 1.05x regional": ("vecto_regional", "bsfc", "multiplier = 1.05", 1000.0, ("fuel_efficiency",)),
}

Streams = dict[str, list[Sample]]


def _run(
    stem: Path, vehicle: str, cycle: str, payload_kg: float, scenario: str | None
) -> tuple[Streams, Streams]:
    log, truth, health = (stem.with_suffix(suffix) for suffix in (".blf", ".truth.jsonl", ".health.jsonl"))
    extra = ["--scenario", scenario] if scenario else []
    record_afap(
        log,
        *("--vehicle", vehicle, "--cycle", cycle, "--payload-kg", f"{payload_kg:.0f}", "--seed", "1"),
        *("--truth", str(truth), *extra),
    )
    subprocess.run(
        [
            *(sys.executable, "-m", "fume_agent.cli", "replay", str(log), "--vehicle", vehicle),
            *("--no-zenoh", "--quiet", "--health", str(health)),
        ],
        check=True,
        capture_output=True,
    )
    log.unlink()
    return by_name(read_jsonl(truth)), by_name(read_jsonl(health))


def _baseline_delay(truth: Streams, health: Streams, onset: float, alarms: tuple[str, ...]) -> float:
    """Driving seconds to the first block whose z-score crosses the fixed threshold of equal ARL0."""
    blocks_per_horizon = {spec.name: HORIZON_S / spec.block_s for spec in CHANNELS}
    first = math.inf
    for name in alarms:
        limit = shewhart_threshold(FALSE_ALARM_MARGIN * len(CHANNELS) * blocks_per_horizon[name])
        for sample in health.get(f"residual/{name}", []):
            if alarm_time(sample) >= onset and sample.value >= limit:
                first = min(first, alarm_time(sample))
                break
    return driving_seconds(truth, onset, first) if math.isfinite(first) else math.inf


def fault_case(name: str, vehicle: str, folder: str) -> dict[str, float | str]:
    cycle, kind, severity, onset, alarms = FAULTS[name]
    stem = Path(folder) / f"{vehicle}-{name.replace(' ', '_')}"
    scenario = stem.with_suffix(".toml")
    scenario.write_text(f'[[events]]\nkind = "{kind}"\nat_s = {onset}\n{severity}\n')
    payload = 0.5 * load_vehicle(vehicle).payload_max_kg
    truth, health = _run(stem, vehicle, cycle, payload, str(scenario))
    delay, driving, alarm = detection(truth, health, kind, alarms)
    baseline = _baseline_delay(truth, health, onset, alarms)
    return {
        "case": f"{name} {vehicle} ({alarm or 'missed'})",
        "delay s": delay,
        "driving s": driving,
        "fixed-threshold driving s": baseline,
        "ratio": driving / baseline if math.isfinite(baseline) and baseline > 0 else math.nan,
        "false before onset": float(sum(false_alarms(health, onset).values())),
    }


def healthy_case(vehicle: str, cycle: str, share: float, folder: str) -> dict[str, float | str]:
    payload = share * load_vehicle(vehicle).payload_max_kg
    stem = Path(folder) / f"{vehicle}-{cycle.replace(':', '')}-{payload:.0f}"
    truth, health = _run(stem, vehicle, cycle, payload, None)
    counts = false_alarms(health)
    end = truth["speed_mps"][-1].t_sim
    result: dict[str, float | str] = {"case": f"{vehicle} {cycle} {payload:.0f} kg", "hours": end / 3600}
    result["driving h"] = driving_seconds(truth, 0.0, end) / 3600
    result.update({name: float(count) for name, count in counts.items()})
    return result


def _print_table(results: list[dict[str, float | str]], total: bool) -> None:
    if not results:
        return
    columns = [key for key in results[0] if key != "case"]
    width = max(len(str(r["case"])) for r in results)
    print(f"{'case':<{width}} " + " ".join(f"{c[:16]:>16}" for c in columns))
    for r in results:
        print(f"{r['case']:<{width}} " + " ".join(f"{float(r[c]):16.2f}" for c in columns))
    if total:
        sums = [sum(float(r[c]) for r in results) for c in columns]
        print(f"{'total':<{width}} " + " ".join(f"{v:16.2f}" for v in sums))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one payload, no long-haul cycle")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", type=Path, help="also write every case's figures here")
    args = parser.parse_args(argv)
    cycles = tuple(c for c in CYCLES if c != "vecto_long_haul") if args.quick else CYCLES
    shares = PAYLOAD_SHARES[:1] if args.quick else PAYLOAD_SHARES
    print(
        f"CUSUM k = {CUSUM_K}, ARL0 = {FALSE_ALARM_MARGIN:g} x {HORIZON_S:g} s x {len(CHANNELS)} channels",
        file=sys.stderr,
    )
    with tempfile.TemporaryDirectory() as folder:
        faults = run_cases("fault", fault_case, list(itertools.product(FAULTS, VEHICLES)), folder, args.jobs)
        healthy = run_cases(
            "healthy", healthy_case, list(itertools.product(VEHICLES, cycles, shares)), folder, args.jobs
        )
    _print_table(faults, total=False)
    print()
    _print_table(healthy, total=True)
    false_total = sum(float(r[name]) for r in healthy for name in ALARMS)
    hours = sum(float(r["driving h"]) for r in healthy)
    print(f"\n{false_total:.0f} false alarms over {hours:.2f} h of healthy driving (floor: 0 over >= 2 h)")
    if args.json:
        atomic.write_text(args.json, json.dumps({"faults": faults, "healthy": healthy}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
