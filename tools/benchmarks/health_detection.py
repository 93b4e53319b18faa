"""Benchmark: the health monitor's detection delay per fault × vehicle, and its false alarms over healthy
driving across vehicles × cycles × payloads, each an --afap recording replayed with ``--health``.

Faults (steps, each on a healthy run's recording of the same seed): engine friction 1.1x on the VECTO
regional cycle (few stops: the force balance must find it) and on the HHDDT transient (stop and go:
the free-idle residual), BSFC 1.05x, rolling resistance 1.2x (under-inflated tyres), the thermostat
stuck open and stuck closed, and the oil pump at 70 % of its delivery, each on VECTO regional. Delay
is from the fault's onset to the first alarm for it, in seconds of simulation and of driving. Each
fault recording is replayed twice: by an agent started from nothing ("cold", which learns and
calibrates on the same drive before it can judge), and by one resumed from the checkpoint of an
earlier healthy drive of the same truck (VECTO regional, another seed, the same payload), as an agent
in service is. Baseline, from the same run: a fixed threshold on each block's z-score with the
CUSUM's false-alarm rate (one-sided normal tail 1/ARL0), the plain detector the CUSUM is judged
against; the table gives the ratio of the two cold delays.

The world is ``--realism typical`` unless asked (``--realism ideal``: the vehicle profile's truck and the
oracle installation of tools/ideal_world.py, where the floors before issue 19 were measured). In the
typical world every agent runs on its shipped spec-sheet installation; each healthy drive is another
truck of its vehicle type (its own seed, so its own unit), and a resumed agent's earlier drive is the
same truck (``--unit``) as the fault's, on another run.

Beside each delay goes its information bound (tools/health_scoring.py): Lorden's lower bound on the
delay of any detector with the monitor's false-alarm rate, for the shift the alarm's residual showed
after onset, in seconds of driving at that drive's share of qualifying time.

    python -m tools.benchmarks.health_detection [--quick] [--realism typical|ideal] [--jobs 2]
        [--json results.json]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from emulator.realism import TYPICAL
from emulator.vehicles import load_vehicle
from fume_agent.health.detectors import shewhart_threshold
from fume_agent.health.monitor import CHANNELS, FALSE_ALARM_MARGIN, HORIZON_S
from fume_hil import atomic
from fume_hil.streams import Sample, read_jsonl
from tools.benchmarks import run_cases
from tools.health_scoring import (
    ALARMS,
    alarm_time,
    detection,
    driving_seconds,
    false_alarms,
    information_bound,
)
from tools.ideal_world import IDEAL
from tools.processes import record_afap, replay_offline
from tools.scoring import by_name

VEHICLES = ("lmtv", "mrap", "class8")
CYCLES = ("hhddt_transient", "vecto_regional", "vecto_long_haul", "hhddt_cruise", "tactical:1")
LONG_CYCLES = ("vecto_long_haul", "hhddt_cruise")  # left out by --quick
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
    "tyres 1.2x regional": (
        "vecto_regional",
        "rolling_resistance",
        "multiplier = 1.2",
        900.0,
        ("force_balance",),
    ),
    "thermostat stuck open regional": (
        "vecto_regional",
        "thermostat",
        'state = "stuck_open"',
        500.0,
        ("coolant_low",),
    ),
    "thermostat stuck closed regional": (
        "vecto_regional",
        "thermostat",
        'state = "stuck_closed"',
        600.0,
        ("coolant_high",),
    ),
    "oil pump 0.7 regional": ("vecto_regional", "oil_pump_wear", "health = 0.7", 900.0, ("oil_pressure",)),
}

Streams = dict[str, list[Sample]]


LEARNED_CYCLE, LEARNED_SEED = "vecto_regional", "2"  # the earlier healthy drive a resumed agent learned on
FAULT_SEED = FAULT_UNIT = "1"  # the fault drives' run, and the truck both they and the learned drive are
HEALTHY_SEED0 = 100  # healthy drive i runs on seed (and unit) HEALTHY_SEED0 + i: every one another truck
SLOPE_SENSOR_FLOOR_S = 60.0  # friction 1.1x within this much driving where the bus has a slope sensor
SLOPE_SENSOR_VEHICLES = ("mrap",)  # the buses with SSI (the tractor's has none)


def _file(stem: Path, suffix: str) -> Path:
    """``stem`` with ``suffix`` added: a case's stem may hold dots ("friction 1.1x regional"), which
    ``with_suffix`` would take for a suffix to replace, and two cases' files would share a name."""
    return stem.with_name(stem.name + suffix)


def _record(
    stem: Path,
    vehicle: str,
    cycle: str,
    payload_kg: float,
    seed: str,
    scenario: str | None,
    realism: str,
    unit: str | None = None,
) -> Streams:
    log, truth = _file(stem, ".blf"), _file(stem, ".truth.jsonl")
    extra = ["--scenario", scenario] if scenario else []
    extra += ["--unit", unit] if unit else []
    record_afap(
        log,
        *("--vehicle", vehicle, "--cycle", cycle, "--payload-kg", f"{payload_kg:.0f}", "--seed", seed),
        *("--truth", str(truth), *extra),
        realism=realism,
    )
    return by_name(read_jsonl(truth))


def _replay(log: Path, vehicle: str, health: Path, realism: str, checkpoint: Path | None = None) -> Streams:
    resume = ["--checkpoint", str(checkpoint)] if checkpoint else []
    replay_offline(log, vehicle, "--health", str(health), *resume, realism=realism)
    return by_name(read_jsonl(health))


def _checkpoint(folder: str, vehicle: str) -> Path:
    return Path(folder) / f"{vehicle}.checkpoint.json"


def _payload_kg(vehicle: str, share: float) -> float:
    return share * load_vehicle(vehicle).payload_max_kg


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


def learned_case(vehicle: str, realism: str, folder: str) -> dict[str, float | str]:
    """The earlier healthy drive: replayed with a checkpoint, which the fault cases resume from."""
    stem = Path(folder) / f"{vehicle}-learned"
    truth = _record(
        stem, vehicle, LEARNED_CYCLE, _payload_kg(vehicle, 0.5), LEARNED_SEED, None, realism, FAULT_UNIT
    )
    checkpoint = _checkpoint(folder, vehicle)
    health = _replay(_file(stem, ".blf"), vehicle, _file(stem, ".health.jsonl"), realism, checkpoint)
    _file(stem, ".blf").unlink()
    return _healthy_figures(f"{vehicle} {LEARNED_CYCLE} seed {LEARNED_SEED} (checkpointed)", truth, health)


def fault_case(name: str, vehicle: str, realism: str, folder: str) -> dict[str, float | str]:
    cycle, kind, severity, onset, alarms = FAULTS[name]
    stem = Path(folder) / f"{vehicle}-{name.replace(' ', '_')}"
    scenario = _file(stem, ".toml")
    scenario.write_text(f'[[events]]\nkind = "{kind}"\nat_s = {onset}\n{severity}\n')
    truth = _record(stem, vehicle, cycle, _payload_kg(vehicle, 0.5), FAULT_SEED, str(scenario), realism)
    log = _file(stem, ".blf")
    health = _replay(log, vehicle, _file(stem, ".health.jsonl"), realism)
    learned = _checkpoint(folder, vehicle)
    resumed: Streams = {}  # no checkpoint: its drive failed, and was reported
    refused = ""
    if learned.exists():
        resumed_from = shutil.copyfile(learned, _file(stem, ".checkpoint.json"))
        try:
            resumed = _replay(log, vehicle, _file(stem, ".resumed.health.jsonl"), realism, resumed_from)
        except subprocess.CalledProcessError as err:  # the cold figures stand; say why there is no resumed
            refused = f"; resumed refused: {(err.stderr or '').strip().splitlines()[-1:]}"
    log.unlink()
    delay, driving, alarm = detection(truth, health, kind, alarms)
    baseline = _baseline_delay(truth, health, onset, alarms)
    _, resumed_driving, resumed_alarm = detection(truth, resumed, kind, alarms)
    return {
        "case": f"{name} {vehicle} ({alarm or 'missed'}; resumed: {resumed_alarm or 'missed'}{refused})",
        "delay s": delay,
        "driving s": driving,
        "bound driving s": information_bound(truth, health, onset, alarms),
        "fixed-threshold driving s": baseline,
        "ratio": driving / baseline if math.isfinite(baseline) and baseline > 0 else math.nan,
        "resumed driving s": resumed_driving,
        "resumed bound s": information_bound(truth, resumed, onset, alarms),
        "false before onset": float(sum(false_alarms(health, onset).values())),
        "resumed false before": float(sum(false_alarms(resumed, onset).values())),
    }


def healthy_case(
    vehicle: str, cycle: str, share: float, seed: int, realism: str, folder: str
) -> dict[str, float | str]:
    payload = _payload_kg(vehicle, share)
    stem = Path(folder) / f"{vehicle}-{cycle.replace(':', '')}-{payload:.0f}"
    truth = _record(stem, vehicle, cycle, payload, str(seed), None, realism)
    health = _replay(_file(stem, ".blf"), vehicle, _file(stem, ".health.jsonl"), realism)
    _file(stem, ".blf").unlink()
    return _healthy_figures(f"{vehicle} {cycle} {payload:.0f} kg seed {seed}", truth, health)


def _healthy_figures(case: str, truth: Streams, health: Streams) -> dict[str, float | str]:
    end = truth["speed_mps"][-1].t_sim
    result: dict[str, float | str] = {"case": case, "hours": end / 3600}
    result["driving h"] = driving_seconds(truth, 0.0, end) / 3600
    result.update({name: float(count) for name, count in false_alarms(health).items()})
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
    parser.add_argument("--quick", action="store_true", help="one payload, no long cycles")
    parser.add_argument(
        "--realism", choices=(TYPICAL, IDEAL), default=TYPICAL, help="the world (default typical)"
    )
    parser.add_argument("--vehicle", action="append", choices=VEHICLES, help="only these (repeatable)")
    parser.add_argument(
        "--skip-healthy", action="store_true", help="fault cases only (and their learned drives)"
    )
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", type=Path, help="also write every case's figures here")
    args = parser.parse_args(argv)
    cycles = tuple(c for c in CYCLES if c not in LONG_CYCLES) if args.quick else CYCLES
    shares = PAYLOAD_SHARES[:1] if args.quick else PAYLOAD_SHARES
    print(
        "CUSUM k "
        + ", ".join(f"{spec.name} {spec.cusum_k:g}" for spec in CHANNELS)
        + f"; ARL0 = {FALSE_ALARM_MARGIN:g} x {HORIZON_S:g} s x {len(CHANNELS)} channels",
        file=sys.stderr,
    )
    world = args.realism
    print(f"--realism {world}", file=sys.stderr)
    vehicles = tuple(args.vehicle or VEHICLES)
    with tempfile.TemporaryDirectory() as folder:
        learned = run_cases("learned", learned_case, [(v, world) for v in vehicles], folder, args.jobs)
        fault_cases = [(name, vehicle, world) for name, vehicle in itertools.product(FAULTS, vehicles)]
        faults = run_cases("fault", fault_case, fault_cases, folder, args.jobs)
        # Each drive's seed is its place in the whole matrix, so a subset runs the same trucks.
        drives = enumerate(itertools.product(VEHICLES, cycles, shares))
        healthy_cases = [(*d, HEALTHY_SEED0 + i, world) for i, d in drives if d[0] in vehicles]
        healthy = learned
        if not args.skip_healthy:
            healthy = learned + run_cases("healthy", healthy_case, healthy_cases, folder, args.jobs)
    _print_table(faults, total=False)
    print()
    _print_table(healthy, total=True)
    false_total = sum(float(r[name]) for r in healthy for name in ALARMS)
    hours = sum(float(r["driving h"]) for r in healthy)
    print(
        f"\n--realism {world}: {false_total:.0f} false alarms over {hours:.2f} h of healthy driving "
        f"= {false_total / max(hours, 1e-9):.3f} per hour (floor: 0 over >= 16 h)"
    )
    for r in faults:
        if str(r["case"]).startswith("friction 1.1x") and any(
            v in str(r["case"]) for v in SLOPE_SENSOR_VEHICLES
        ):
            best = min(float(r["driving s"]), float(r["resumed driving s"]))
            met = "met" if best <= SLOPE_SENSOR_FLOOR_S else "NOT met"
            print(
                f"slope-sensor friction floor ({SLOPE_SENSOR_FLOOR_S:g} s of driving): {r['case']}: "
                f"cold {float(r['driving s']):.1f} s, resumed {float(r['resumed driving s']):.1f} s: {met}"
            )
    if args.json:
        atomic.write_text(args.json, json.dumps({"faults": faults, "healthy": healthy}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
