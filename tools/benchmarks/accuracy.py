"""Benchmark: the agent's accuracy over a matrix of vehicles × cycles × payloads × seeds, each an --afap
recording replayed through the agent and judged against its truth stream, plus payload changes at a stop.

Matrix, per case: mass error after 60, 120 and 300 s of valid excitation (driving the estimator
accepted) for the published filter (Kalman) and at 120 s for the RLS baseline, grade RMS error, C1 and
C3 errors, time until the mass stays within 2 %, the identified g, and the same recording replayed
without its accelerometer (grade estimated jointly with mass). Payload changes: a truck loaded to 90 %
unloads to 10 % at a stop (and the reverse), on the VECTO regional cycle; time of driving until the
estimate stays within 5 % of the new mass, and the error after 120 s of valid excitation since the stop.
Accelerometer offsets: the estimated mounting offset, and grade and mass errors with it.
Each table ends with the median and the worst case of each column. Floors (issue 5): mass within 2 %
by 120 s of valid excitation, grade RMS within 0.3 % grade, mass re-acquired within 120 s after a
payload change.

Every recording is of a ``typical`` truck (``--realism``: unit-to-unit variation and real losses, the
Class 8 on a real tractor's bus); ``--realism ideal`` gives the world the floors were first set in.

    python -m tools.benchmarks.accuracy [--quick] [--realism typical] [--vehicles lmtv,mrap]
        [--cycles vecto_regional] [--jobs 2] [--json results.json]
"""

from __future__ import annotations

import argparse
import functools
import itertools
import json
import math
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bus_profiles import load_bus_profile
from emulator.vehicles import load_vehicle
from fume_hil import atomic
from fume_hil.streams import Sample, read_jsonl
from tools.benchmarks import run_cases
from tools.processes import prior_mass_args, record_afap, replay_offline
from tools.scoring import (
    by_name,
    convergence_time,
    grade_rms_pct,
    mass_error_at_excitation,
    payload_changes,
    reacquisition_s,
)

VEHICLES = ("lmtv", "mrap", "class8")
CYCLES = ("hhddt_transient", "vecto_regional", "tactical:1")
PAYLOAD_SHARES = (0.1, 0.5, 0.9)
SEEDS = (1, 2, 3)
EXCITATION_MARKS_S = (60, 120, 300)
PAYLOAD_CYCLE = "vecto_regional"
PAYLOAD_CHANGE_AT_S = 700.0  # the first stop after this (~730 s) is where the load changes
PAYLOAD_SHARE_PAIRS = ((0.9, 0.1), (0.1, 0.9))
OFFSETS_MPS2 = (0.1, -0.05)  # 0.6° nose up, 0.3° nose down

Streams = dict[str, list[Sample]]


def _replay(log: Path, vehicle: str, estimates: Path, world: World, *extra: str) -> Streams:
    replay_offline(log, vehicle, "--estimates", str(estimates), *extra, realism=world.realism)
    return by_name(read_jsonl(estimates))


@dataclass(frozen=True)
class World:
    """The truck's world: its realism (issue 19: the benchmark measures the agent on the truck a real one
    is, ``typical``) and, if not the vehicle's own, its network."""

    realism: str = "typical"
    bus_profile: str | None = None

    def emulator_args(self) -> tuple[str, ...]:
        return () if self.bus_profile is None else ("--bus-profile", self.bus_profile)


def _record(
    stem: Path, vehicle: str, cycle: str, payload_kg: float, seed: int, world: World, *extra: str
) -> tuple[Path, Streams]:
    log, truth_path = stem.with_suffix(".blf"), stem.with_suffix(".truth.jsonl")
    record_afap(
        log,
        *("--vehicle", vehicle, "--cycle", cycle, "--payload-kg", f"{payload_kg:.0f}", "--seed", str(seed)),
        *("--truth", str(truth_path), *world.emulator_args(), *extra),
        realism=world.realism,
    )
    return log, by_name(read_jsonl(truth_path))


def _relative_error_pct(estimates: Streams, truth: Streams, name: str) -> float:
    return 100 * (estimates[name][-1].value / truth[name][-1].value - 1)


def matrix_case(
    vehicle: str,
    cycle: str,
    share: float,
    seed: int,
    folder: str,
    without_accelerometer: bool = True,
    world: World = World(),
    prior_off: float | None = None,
) -> dict[str, float | str]:
    """Record one case and replay it (and, with ``without_accelerometer``, once more ignoring VDC2), the
    prior mass ``prior_off`` (a share, either sign) from the truth, or the installation's if None."""
    payload = round(share * load_vehicle(vehicle).payload_max_kg)
    stem = Path(folder) / f"{vehicle}-{cycle.replace(':', '')}-{payload}-{seed}"
    log, truth = _record(stem, vehicle, cycle, payload, seed, world)
    prior = [] if prior_off is None else prior_mass_args(vehicle, payload, prior_off)
    estimates = _replay(log, vehicle, stem.with_suffix(".estimates.jsonl"), world, *prior)
    result: dict[str, float | str] = {"case": f"{vehicle} {cycle} {payload} kg s{seed}"}
    marks = mass_error_at_excitation(truth, estimates, EXCITATION_MARKS_S)
    for mark, error in zip(EXCITATION_MARKS_S, marks, strict=True):
        result[f"mass@{mark}s %"] = error
    result["rls@120s %"] = mass_error_at_excitation(truth, estimates, (120,), "mass_kg/rls")[0]
    result["grade RMS %"] = grade_rms_pct(truth, estimates)
    result["c1 %"] = _relative_error_pct(estimates, truth, "c1_n")
    result["c3 %"] = _relative_error_pct(estimates, truth, "c3_n_per_mps2")
    mass_t = np.array([s.extra["t_ref"] for s in estimates["mass_kg"]])
    mass_error = np.array([s.value for s in estimates["mass_kg"]]) / truth["mass_kg"][0].value - 1
    result["2 % after s"] = convergence_time(mass_t, mass_error, 0.02)
    result["g m/s²"] = estimates["g_mps2"][-1].value
    result["excitation s"] = estimates["valid_excitation_s"][-1].value
    if without_accelerometer:
        joint = _replay(log, vehicle, stem.with_suffix(".joint.jsonl"), world, "--no-accelerometer", *prior)
        result["no-acc mass@120s %"] = mass_error_at_excitation(truth, joint, (120,))[0]
        result["no-acc grade RMS %"] = grade_rms_pct(truth, joint)
    return result


def payload_case(
    vehicle: str, shares: tuple[float, float], folder: str, world: World = World()
) -> dict[str, float | str]:
    payload_max = load_vehicle(vehicle).payload_max_kg
    before, after = (round(share * payload_max) for share in shares)
    stem = Path(folder) / f"{vehicle}-payload-{before}-{after}"
    scenario = stem.with_suffix(".scenario.toml")
    scenario.write_text(
        f'[[events]]\nkind = "payload_change"\nat_s = {PAYLOAD_CHANGE_AT_S}\npayload_kg = {after}\n'
    )
    log, truth = _record(stem, vehicle, PAYLOAD_CYCLE, before, 1, world, "--scenario", str(scenario))
    estimates = _replay(log, vehicle, stem.with_suffix(".estimates.jsonl"), world)
    (change,) = payload_changes(truth)
    result: dict[str, float | str] = {"case": f"{vehicle} {before} -> {after} kg at {change.changed_s:.0f} s"}
    for label, name in (("", "mass_kg"), ("rls ", "mass_kg/rls")):
        result[f"{label}5 % after s"] = reacquisition_s(change, estimates, 0.05, name)
        after_stop = mass_error_at_excitation(truth, estimates, (30, 120), name, change.moved_off_s)
        result[f"{label}@30s %"], result[f"{label}@120s %"] = after_stop
    result["changes seen"] = estimates["payload_changes"][-1].value
    return result


def offset_case(
    vehicle: str, offset_mps2: float, folder: str, world: World = World(), prior_off: float | None = None
) -> dict[str, float | str]:
    """An accelerometer reading ``offset_mps2`` high from the start, on the VECTO regional cycle, the prior
    mass ``prior_off`` from the truth (None: the installation's)."""
    stem = Path(folder) / f"{vehicle}-offset-{offset_mps2:g}"
    scenario = stem.with_suffix(".scenario.toml")
    scenario.write_text(f'[[events]]\nkind = "accel_offset"\nat_s = 0\noffset_mps2 = {offset_mps2}\n')
    payload = round(0.5 * load_vehicle(vehicle).payload_max_kg)
    log, truth = _record(stem, vehicle, PAYLOAD_CYCLE, payload, 1, world, "--scenario", str(scenario))
    prior = [] if prior_off is None else prior_mass_args(vehicle, payload, prior_off)
    estimates = _replay(log, vehicle, stem.with_suffix(".estimates.jsonl"), world, *prior)
    network = load_bus_profile(world.bus_profile or load_vehicle(vehicle).bus_profile)
    reference = "inclinometer" if "SSI" in network.messages else "tyre C_rr"
    return {
        "case": f"{vehicle} offset {offset_mps2:g} m/s² ({reference})",
        "estimated m/s²": estimates["accelerometer_offset_mps2"][-1].value,
        "grade RMS %": grade_rms_pct(truth, estimates),
        "mass@120s %": mass_error_at_excitation(truth, estimates, (120,))[0],
        "c1 %": _relative_error_pct(estimates, truth, "c1_n"),
    }


def _print_table(results: list[dict[str, float | str]]) -> None:
    if not results:
        return
    columns = [key for key in results[0] if key != "case"]
    width = max(len(str(r["case"])) for r in results)
    print(f"{'case':<{width}} " + " ".join(f"{c:>18}" for c in columns))
    for r in results:
        print(f"{r['case']:<{width}} " + " ".join(f"{r[c]:18.2f}" for c in columns))
    table = np.array([[float(r[c]) for c in columns] for r in results])
    print(f"{'median':<{width}} " + " ".join(f"{v:18.2f}" for v in np.nanmedian(table, axis=0)))
    worst = [
        np.nanmax(np.abs(col)) if "%" in c else np.nanmax(col)
        for c, col in zip(columns, table.T, strict=True)
    ]
    print(f"{'worst |x|':<{width}} " + " ".join(f"{v:18.2f}" for v in worst))


def _verdict(matrix: list[dict[str, float | str]], payload: list[dict[str, float | str]]) -> str:
    mass = max(abs(float(r["mass@120s %"])) for r in matrix if not math.isnan(float(r["mass@120s %"])))
    grade = max(float(r["grade RMS %"]) for r in matrix)
    reacquire = max((float(r["5 % after s"]) for r in payload), default=math.nan)
    after = max((abs(float(r["@120s %"])) for r in payload), default=math.nan)
    return (
        f"floors: worst mass error at 120 s of valid excitation {mass:.2f} % (floor 2 %), worst grade RMS "
        f"{grade:.3f} % grade (floor 0.3 %), payload change re-acquired to 5 % within {reacquire:.0f} s of "
        f"driving (floor 120 s) and {after:.2f} % off after 120 s of valid excitation"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one seed and the middle payload only")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", type=Path, help="also write every case's figures here")
    parser.add_argument("--realism", choices=("ideal", "typical", "harsh"), default=World.realism)
    parser.add_argument("--vehicles", default=",".join(VEHICLES), help="comma-separated subset")
    parser.add_argument("--cycles", default=",".join(CYCLES), help="comma-separated subset")
    args = parser.parse_args(argv)
    vehicles, cycles = args.vehicles.split(","), args.cycles.split(",")
    shares, seeds = ((0.5,), (1,)) if args.quick else (PAYLOAD_SHARES, SEEDS)
    matrix_cases = list(itertools.product(vehicles, cycles, shares, seeds))
    payload_cases = list(
        itertools.product(vehicles, PAYLOAD_SHARE_PAIRS[:1] if args.quick else PAYLOAD_SHARE_PAIRS)
    )
    offset_cases = list(itertools.product(vehicles, OFFSETS_MPS2[:1] if args.quick else OFFSETS_MPS2))
    world = World(args.realism)
    print(f"realism {args.realism}", file=sys.stderr)
    with tempfile.TemporaryDirectory() as folder:
        tables = [
            run_cases(label, functools.partial(work, world=world), cases, folder, args.jobs)
            for label, work, cases in (
                ("matrix", matrix_case, matrix_cases),
                ("payload", payload_case, payload_cases),
                ("offset", offset_case, offset_cases),
            )
        ]
    matrix, payload, offsets = tables
    for table in (matrix, payload, offsets):
        _print_table(table)
        print()
    print(_verdict(matrix, payload))
    if args.json:
        atomic.write_text(
            args.json, json.dumps({"matrix": matrix, "payload": payload, "offset": offsets}, indent=1)
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
