"""Benchmark: the agent's accuracy over a matrix of vehicles × cycles × payloads × seeds, each an --afap
recording replayed through the agent and judged against its truth stream.

Per case: mass error after 60, 120 and 300 s of valid excitation (driving the estimator accepted),
grade RMS error, C1 and C3 errors, time until the mass stays within 2 %, and the identified g. The
table ends with the median and the worst case of each column. Floors (issue 5): mass within 2 % by
120 s of valid excitation, grade RMS within 0.3 % grade.

    python -m tools.benchmarks.accuracy [--quick] [--jobs 2]
"""

from __future__ import annotations

import argparse
import itertools
import math
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from emulator.vehicles import load_vehicle
from fume_hil.streams import read_jsonl
from tools.processes import record_afap
from tools.scoring import by_name, convergence_time

VEHICLES = ("lmtv", "mrap", "class8")
CYCLES = ("hhddt_transient", "epa_55mph", "tactical:1")
PAYLOAD_SHARES = (0.1, 0.5, 0.9)
SEEDS = (1, 2, 3)
EXCITATION_MARKS_S = (60, 120, 300)


def _case(vehicle: str, cycle: str, share: float, seed: int, folder: str) -> dict[str, float | str]:
    payload = round(share * load_vehicle(vehicle).payload_max_kg)
    stem = Path(folder) / f"{vehicle}-{cycle.replace(':', '')}-{payload}-{seed}"
    log, truth_path, estimates_path = (
        stem.with_suffix(s) for s in (".blf", ".truth.jsonl", ".estimates.jsonl")
    )
    record_afap(
        log,
        "--vehicle",
        vehicle,
        "--cycle",
        cycle,
        "--payload-kg",
        str(payload),
        "--seed",
        str(seed),
        "--truth",
        str(truth_path),
    )
    subprocess.run(
        [
            sys.executable,
            "-m",
            "fume_agent.cli",
            "replay",
            str(log),
            "--vehicle",
            vehicle,
            "--no-zenoh",
            "--quiet",
            "--estimates",
            str(estimates_path),
        ],
        check=True,
        capture_output=True,
    )
    truth, estimates = by_name(read_jsonl(truth_path)), by_name(read_jsonl(estimates_path))
    mass_true = truth["mass_kg"][0].value
    mass = np.array([s.value for s in estimates["mass_kg"]])
    mass_t = np.array([s.extra["t_ref"] for s in estimates["mass_kg"]])
    excitation = np.array([s.value for s in estimates["valid_excitation_s"]])
    error = 100 * (mass - mass_true) / mass_true
    result: dict[str, float | str] = {"case": f"{vehicle} {cycle} {payload} kg s{seed}"}
    for mark in EXCITATION_MARKS_S:
        reached = np.flatnonzero(excitation >= mark)
        result[f"mass@{mark}s %"] = float(error[reached[0]]) if reached.size else math.nan
    grade_t = np.array([s.extra["t_ref"] for s in estimates["grade"]])
    grade = np.array([s.value for s in estimates["grade"]])
    truth_t = np.array([s.t_sim for s in truth["grade"]])
    inside = grade_t >= grade_t[0] + 10
    true_grade = np.interp(grade_t[inside], truth_t, [s.value for s in truth["grade"]])
    result["grade RMS %"] = 100 * float(np.sqrt(np.mean((grade[inside] - true_grade) ** 2)))
    for name in ("c1_n", "c3_n_per_mps2"):
        true = truth[name][-1].value
        result[f"{name} %"] = 100 * (estimates[name][-1].value - true) / true
    result["2 % after s"] = convergence_time(mass_t, error / 100, 0.02)
    result["g m/s²"] = estimates["g_mps2"][-1].value
    result["excitation s"] = float(excitation[-1])
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one seed and the middle payload only")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args(argv)
    shares, seeds = ((0.5,), (1,)) if args.quick else (PAYLOAD_SHARES, SEEDS)
    cases = list(itertools.product(VEHICLES, CYCLES, shares, seeds))
    results = []
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder, ProcessPoolExecutor(args.jobs) as pool:
        futures = [pool.submit(_case, *case, folder) for case in cases]
        for done, future in enumerate(as_completed(futures), 1):
            results.append(future.result())
            print(
                f"  [{done}/{len(cases)}] {results[-1]['case']}  ({time.perf_counter() - started:.0f} s)",
                file=sys.stderr,
                flush=True,
            )
    columns = [key for key in results[0] if key != "case"]
    results.sort(key=lambda r: str(r["case"]))
    width = max(len(str(r["case"])) for r in results)
    print(f"{'case':<{width}} " + " ".join(f"{c:>13}" for c in columns))
    for r in results:
        print(f"{r['case']:<{width}} " + " ".join(f"{r[c]:13.2f}" for c in columns))
    table = np.array([[float(r[c]) for c in columns] for r in results])
    print(f"{'median':<{width}} " + " ".join(f"{v:13.2f}" for v in np.nanmedian(table, axis=0)))
    worst = [
        np.nanmax(np.abs(col)) if "%" in c else np.nanmax(col)
        for c, col in zip(columns, table.T, strict=True)
    ]
    print(f"{'worst |x|':<{width}} " + " ".join(f"{v:13.2f}" for v in worst))
    return 0


if __name__ == "__main__":
    sys.exit(main())
