"""Benchmark: how fast the agent re-acquires the mass after the shipped ``payload_drop`` scenario unloads
the truck at a stop, on the hil test's route and on held-out routes, seeds and vehicles.

Each case is an --afap recording of a fully laden truck on ``payload_drop`` (the whole payload off at the
first stop of at least 25 s after 120 s that 300 s of route follow), replayed through the agent with the
prior mass 20 % off the first truth (high on odd seeds, low on even ones). Worlds: ``typical`` (one truck,
``--unit``, its shipped spec-sheet installation, replayed after one calibration drive of that unit, see
tools/benchmarks/accuracy_matrix.py, and without it) and ``ideal`` (the oracle installation,
tools/ideal_world.py). The Class 8 runs on its default bus, the real tractor's, which has no accelerometer.

Per case, times in s of the published estimate (``t_sim``, what a live user gets) from moving off after the
unload: until the agent reports the change (``payload_changes`` goes up), until ``mass_kg`` stays within
5 % and 2.5 % of the new truth to the end (inf: never); the error before the stop against the first truth
(proof that it learned the first mass) and at the end against the new one. Each table ends with the
median and the worst case of each column.

    python -m tools.benchmarks.payload_reacquisition [--quick] [--vehicles lmtv,mrap,class8]
        [--routes vecto_regional,hhddt_transient,tactical:2] [--seeds 1,2] [--worlds typical,ideal]
        [--folder DIR] [--jobs 2] [--json results.json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from emulator.vehicles import load_vehicle
from fume_hil import atomic
from fume_hil.streams import Sample, read_jsonl
from tools.benchmarks import run_cases
from tools.benchmarks.accuracy_matrix import _calibration_path, calibration_case
from tools.processes import record_afap, replay_offline
from tools.scoring import PayloadChange, by_name, convergence_time, payload_changes

SCENARIO = "payload_drop"
TEST_ROUTE = "vecto_regional"  # hil_tests/test_accuracy_floors.py's
ROUTES = (TEST_ROUTE, "hhddt_transient", "tactical:2")
VEHICLES = ("lmtv", "mrap", "class8")
SEEDS = (1, 2)
WORLDS = ("typical", "ideal")
UNIT = 1  # one truck in the typical world, calibrated once
PRIOR_OFF = 0.20
TOLERANCES = (0.05, 0.025)

Streams = dict[str, list[Sample]]
Row = dict[str, float | str]


def prior_sign(seed: int) -> float:
    return 1.0 if seed % 2 else -1.0


def record_drop(vehicle: str, route: str, seed: int, world: str, folder: Path, unit: int = UNIT) -> Path:
    """The fully laden truck on ``payload_drop``, recorded once into ``folder``; returns the stem."""
    stem = folder / f"{world}-{vehicle}-{route.replace(':', '')}-u{unit}-s{seed}-{SCENARIO}"
    log, truth = stem.with_suffix(".blf"), stem.with_suffix(".truth.jsonl")
    if not (log.is_file() and truth.is_file()):
        payload = load_vehicle(vehicle).payload_max_kg
        record_afap(
            log,
            *("--vehicle", vehicle, "--cycle", route, "--payload-kg", f"{payload:.0f}"),
            *("--scenario", SCENARIO, "--unit", str(unit), "--seed", str(seed), "--truth", str(truth)),
            realism=world,
        )
    return stem


def settled_s(change: PayloadChange, mass: list[Sample], tolerance: float) -> float:
    """Seconds from moving off after ``change`` until the published mass stays within ``tolerance`` of
    the new truth to the end of the run (inf: it never does), by publish time."""
    t = np.array([s.t_sim for s in mass])
    error = np.array([s.value for s in mass]) / change.mass_kg - 1
    inside = t >= change.moved_off_s
    if not inside.any():
        return math.inf
    return convergence_time(t[inside], error[inside], tolerance) + float(t[inside][0] - change.moved_off_s)


def reacquisition(truth: Streams, estimates: Streams) -> Row:
    """The figures of one replay of a recording with one payload change (see the module's docstring)."""
    changes = payload_changes(truth)
    if len(changes) != 1:
        raise ValueError(f"expected one payload change in the truth, found {len(changes)}")
    (change,) = changes
    first = truth["mass_kg"][0].value
    mass, counts = estimates["mass_kg"], estimates["payload_changes"]
    before = [s for s in mass if s.t_sim < change.changed_s]
    counted_before = max((s.value for s in counts if s.t_sim < change.changed_s), default=0.0)
    adopted = [s.t_sim for s in counts if s.t_sim >= change.moved_off_s and s.value > counted_before]
    row: Row = {
        "unload s": change.changed_s,
        "before %": 100 * (before[-1].value / first - 1) if before else math.nan,
        "changes": counts[-1].value - counted_before,
        "adopt s": adopted[0] - change.moved_off_s if adopted else math.inf,
    }
    for tolerance in TOLERANCES:
        row[f"{100 * tolerance:g} % s"] = settled_s(change, mass, tolerance)
    row["final %"] = 100 * (mass[-1].value / change.mass_kg - 1)
    row["driven s"] = mass[-1].t_sim - change.moved_off_s
    return row


def drop_case(
    vehicle: str,
    route: str,
    seed: int,
    world: str,
    folder: str,
    calibration: Path | None = None,
    prior_off: float | None = None,
) -> Row:
    """One recording replayed with the prior ``prior_off`` (a share, either sign; default ±PRIOR_OFF by
    the seed) from the first truth, calibrated with ``calibration`` if given."""
    stem = record_drop(vehicle, route, seed, world, Path(folder))
    truth = by_name(read_jsonl(stem.with_suffix(".truth.jsonl")))
    off = prior_sign(seed) * PRIOR_OFF if prior_off is None else prior_off
    prior = truth["mass_kg"][0].value * (1 + off)
    args = ["--prior-mass-kg", f"{prior:.0f}"]
    if calibration is not None:
        args += ["--calibration", str(calibration)]
    label = "cal" if calibration is not None else "uncal"
    estimates = stem.with_suffix(f".{label}.jsonl")
    replay_offline(stem.with_suffix(".blf"), vehicle, "--estimates", str(estimates), *args, realism=world)
    calibrated = "" if world == "ideal" else f" {label}"
    case = f"{world}{calibrated} {vehicle} {route} s{seed} prior {100 * off:+.0f} %"
    return {"case": case, "prior %": 100 * off} | reacquisition(truth, by_name(read_jsonl(estimates)))


def unit_calibration(folder: Path, vehicle: str) -> Path:
    """Where calibration_case(vehicle, UNIT, None, folder) keeps the unit's calibration."""
    return _calibration_path(folder, "typical", vehicle, UNIT, None)


def typical_case(vehicle: str, route: str, seed: int, folder: str) -> list[Row]:
    """The typical world's recording replayed calibrated (if the unit's calibration exists) and not."""
    calibration = unit_calibration(Path(folder), vehicle)
    rows = [drop_case(vehicle, route, seed, "typical", folder)]
    if calibration.is_file():
        rows.append(drop_case(vehicle, route, seed, "typical", folder, calibration))
    return rows


def _case(vehicle: str, route: str, seed: int, world: str, folder: str) -> Row:
    """run_cases' unit of work: one row, or several joined under one case name."""
    if world == "typical":
        rows = typical_case(vehicle, route, seed, folder)
    else:
        rows = [drop_case(vehicle, route, seed, world, folder)]
    return {"case": rows[0]["case"], "rows": rows}  # type: ignore[dict-item]


def print_table(title: str, rows: list[Row]) -> None:
    if not rows:
        return
    columns = [key for key in rows[0] if key != "case"]
    width = max(len(str(r["case"])) for r in rows)
    print(f"\n{title}")
    print(f"{'case':<{width}} " + " ".join(f"{c:>9}" for c in columns))
    for r in rows:
        print(f"{r['case']:<{width}} " + " ".join(f"{float(r[c]):9.1f}" for c in columns))
    table = np.array([[float(r[c]) for c in columns] for r in rows])
    median = np.median(table, axis=0)  # inf counts: the median of cases that never settle is never
    worst = [
        np.max(np.abs(col)) if c.endswith("%") else np.max(col)
        for c, col in zip(columns, table.T, strict=True)
    ]
    print(f"{'median':<{width}} " + " ".join(f"{v:9.1f}" for v in median))
    print(f"{'worst':<{width}} " + " ".join(f"{v:9.1f}" for v in worst))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one seed, the LMTV and the hil test's route")
    parser.add_argument("--vehicles", default=",".join(VEHICLES))
    parser.add_argument("--routes", default=",".join(ROUTES))
    parser.add_argument("--seeds", default=",".join(map(str, SEEDS)))
    parser.add_argument("--worlds", default=",".join(WORLDS))
    parser.add_argument("--folder", type=Path, help="keep (and reuse) recordings here")
    parser.add_argument("--jobs", type=int, default=2, help="processes at a time (at most 2 here)")
    parser.add_argument("--json", type=Path, help="also write every row's figures here")
    args = parser.parse_args(argv)
    vehicles, routes = args.vehicles.split(","), args.routes.split(",")
    seeds, worlds = [int(s) for s in args.seeds.split(",")], args.worlds.split(",")
    if args.quick:
        vehicles, routes, seeds = ["lmtv"], [TEST_ROUTE], seeds[:1]
    jobs = max(1, min(args.jobs, 2))
    with tempfile.TemporaryDirectory() as scratch:
        folder = args.folder or Path(scratch)
        folder.mkdir(parents=True, exist_ok=True)
        if "typical" in worlds:
            calibrations = [(v, UNIT, None) for v in vehicles]
            for row in run_cases("calibration", calibration_case, calibrations, str(folder), jobs):
                print(row, file=sys.stderr)
        cases = [(v, r, s, w) for w in worlds for v in vehicles for r in routes for s in seeds]
        results = run_cases(SCENARIO, _case, cases, str(folder), jobs)
    rows = [row for result in results for row in result["rows"]]  # type: ignore[union-attr]
    titles = {"typical cal": "typical, calibrated", "typical uncal": "typical, uncalibrated"}
    titles["ideal"] = "ideal (oracle installation)"
    for world, label in titles.items():
        print_table(label, [r for r in rows if str(r["case"]).startswith(world + " ")])
    if args.json:
        atomic.write_text(args.json, json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
