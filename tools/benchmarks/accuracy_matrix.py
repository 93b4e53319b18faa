"""Benchmark: issue 20's floors, the agent on typical trucks with spec-sheet installations.

The matrix: 3 vehicles (the Class 8 on its real tractor's bus, which has no accelerometer) × 3 cycles (flat,
graded, tactical) × 3 payloads × 3 units, recorded with ``--realism typical``; the prior mass is 20 % off
the truth in every case, the sign alternating. Each unit first makes one calibration drive at a known mass
(a weigh ticket: the truth's) on another cycle and seed; every drive of that unit is then replayed twice:
calibrated (mass error at 300 s of valid excitation and at the end) and uncalibrated (whether the published
95 % interval covers the truth at the end, and its half-width). Grade RMS is scored against the truth at
the instant the estimate was published (``t_sim``, what a live user gets) and at the one it refers to
(``t_ref``), with the lag between them. Sensitivity: the same recordings replayed with the installation's
driveline efficiency (−1 σ), wheel inertia (+1 σ) and rolling resistance (+1 σ) off, calibrated (the
calibration drive replayed on the same wrong installation) and uncalibrated. ``--realism ideal`` rows: the
shipped installations calibrated, and the oracle (tools/ideal_world.py) on the floors set before issue 19.

Recordings are kept in ``--folder`` and reused by later runs with the same settings.

    python -m tools.benchmarks.accuracy_matrix [--quick] [--duration 900] [--folder DIR] [--jobs 2]
        [--vehicles lmtv,mrap,class8] [--sensitivity subset|all|none] [--json results.json]
"""

from __future__ import annotations

import argparse
import functools
import itertools
import json
import math
import os
import re
import sys
import tempfile
from pathlib import Path

import numpy as np

from emulator.vehicles import load_vehicle
from fume_agent.installations import load_installation
from fume_hil import atomic
from fume_hil.streams import Sample, read_jsonl
from tools.benchmarks import run_cases
from tools.ideal_world import IDEAL, oracle_installation
from tools.processes import record_afap, replay_offline
from tools.scoring import (
    by_name,
    grade_rms_pct,
    interval_at_excitation,
    mass_error_at_excitation,
    publish_lag_s,
)

VEHICLES = ("lmtv", "mrap", "class8")
CYCLES = {"flat": "hhddt_cruise", "graded": "vecto_regional", "tactical": "tactical:{unit}"}
CALIBRATION_CYCLE = "hhddt_transient"  # in none of the matrix's cycles
SHARES = (0.1, 0.5, 0.9)
UNITS = (1, 2, 3)
PRIOR_OFF = 0.20  # the prior mass is this far from the truth, alternately high and low
MARK_S = 300.0  # of valid excitation, for the calibrated floors
ORACLE_MARK_S = 120.0  # the ideal world's
NO_ACCELEROMETER = "class8"  # on its default bus (the real tractor's): no VDC2
IDEAL_BUS = {"class8": "class8"}  # the ideal world's floors were set on the Class 8's old network, with VDC2
# Installation figures put off by their stated uncertainty: key in the TOML, direction in sigmas.
PERTURBATIONS = {"eta-1σ": ("efficiency", -1.0), "J+1σ": ("wheel_inertia_kgm2", 1.0), "crr+1σ": ("crr", 1.0)}
FLOORS = {  # issue 20
    "calibrated worst %": 2.5,
    "calibrated median %": 1.0,
    "coverage": 0.95,
    "grade %": 0.4,
    "ideal mass %": 2.0,
    "ideal grade %": 0.3,
}
NO_ACC_FLOORS = {"flat": (5.0, 1.0), "graded": (5.0, 1.0), "tactical": (10.0, 2.0)}  # mass %, grade %

Streams = dict[str, list[Sample]]
Row = dict[str, float | str]


def _recording(
    folder: Path,
    vehicle: str,
    cycle: str,
    payload_kg: float,
    unit: int,
    seed: int,
    realism: str,
    duration_s: float | None,
) -> tuple[Path, Streams]:
    """An --afap recording and its truth, made once per settings and kept in ``folder``."""
    length = "full" if duration_s is None else f"{duration_s:.0f}s"
    stem = (
        folder / f"{realism}-{vehicle}-{cycle.replace(':', '')}-{payload_kg:.0f}kg-u{unit}-s{seed}-{length}"
    )
    log, truth = stem.with_suffix(".blf"), stem.with_suffix(".truth.jsonl")
    if not (log.is_file() and truth.is_file()):
        # Into temporary names first: a run stopped half-way must not leave a recording that looks whole.
        partial_log, partial_truth = stem.with_suffix(".partial.blf"), stem.with_suffix(".partial.jsonl")
        args = ["--vehicle", vehicle, "--cycle", cycle, "--payload-kg", f"{payload_kg:.0f}"]
        args += ["--unit", str(unit), "--seed", str(seed), "--truth", str(partial_truth)]
        if duration_s is not None:
            args += ["--duration", f"{duration_s:g}"]
        if realism == IDEAL and vehicle in IDEAL_BUS:
            args += ["--bus-profile", IDEAL_BUS[vehicle]]
        record_afap(partial_log, *args, realism=realism)
        os.replace(partial_truth, truth)
        os.replace(partial_log, log)
    return log, by_name(read_jsonl(truth))


def perturbed_installation(vehicle: str, perturbation: str, folder: Path) -> Path:
    """The shipped installation of ``vehicle`` with one figure moved by its stated uncertainty, as a file."""
    key, sigmas = PERTURBATIONS[perturbation]
    shipped = load_installation(vehicle)
    figure = {
        "efficiency": shipped.driveline_efficiency,
        "wheel_inertia_kgm2": shipped.wheel_inertia_kgm2,
        "crr": shipped.crr,
    }[key]
    value = figure.value + sigmas * figure.one_sigma()
    if figure.low is not None and figure.high is not None:  # a range: its end, not a rounding beyond it
        value = min(max(value, figure.low), figure.high)
    text = _shipped_path(vehicle).read_text()
    pattern = re.compile(rf"^({re.escape(key)} = \{{ value = )([-+0-9.eE]+)", re.M)
    text, count = pattern.subn(lambda m: f"{m[1]}{value!r}", text)
    if count != 1:
        raise ValueError(f"{vehicle}'s installation: {key} found {count} times, expected once")
    path = folder / f"{vehicle}.{perturbation.replace('σ', 's')}.toml"
    atomic.write_text(path, text)
    assert abs(_figure_value(load_installation(path), key) - value) < 1e-12
    return path


def _shipped_path(vehicle: str) -> Path:
    from importlib import resources

    return Path(str(resources.files("fume_agent").joinpath("installations_data", f"{vehicle}.toml")))


def _figure_value(installation, key: str) -> float:
    return {
        "efficiency": installation.driveline_efficiency,
        "wheel_inertia_kgm2": installation.wheel_inertia_kgm2,
        "crr": installation.crr,
    }[key].value


def _installation_args(vehicle: str, perturbation: str | None, folder: Path) -> list[str]:
    if perturbation is None:
        return []
    return ["--installation", str(perturbed_installation(vehicle, perturbation, folder))]


def _calibration_path(folder: Path, realism: str, vehicle: str, unit: int, perturbation: str | None) -> Path:
    label = "shipped" if perturbation is None else perturbation.replace("σ", "s")
    return folder / f"cal-{realism}-{vehicle}-u{unit}-{label}.json"


def calibration_case(
    vehicle: str,
    unit: int,
    perturbation: str | None,
    folder: str,
    realism: str = "typical",
    duration_s: float | None = None,
) -> Row:
    """One unit's calibration drive on CALIBRATION_CYCLE at mid payload, replayed at its known mass on the
    shipped installation (or a perturbed one); the calibration file is kept in ``folder``."""
    where = Path(folder)
    payload = round(0.5 * load_vehicle(vehicle).payload_max_kg)
    log, truth = _recording(
        where, vehicle, CALIBRATION_CYCLE, payload, unit, 1000 + unit, realism, duration_s
    )
    mass = truth["mass_kg"][0].value
    out = _calibration_path(where, realism, vehicle, unit, perturbation)
    replay_offline(
        log,
        vehicle,
        *("--calibration-mass-kg", f"{mass:.1f}", "--calibration-out", str(out)),
        *_installation_args(vehicle, perturbation, where),
        realism="typical",  # shipped (or perturbed) installation, never the oracle
    )
    body = json.loads(out.read_text())
    true_gain = (
        truth["realism/reported_torque_gain"][0].value
        if "realism/reported_torque_gain" in truth
        else math.nan
    )
    return {
        "case": f"{realism} {vehicle} u{unit} {perturbation or 'shipped'}",
        "k": body["tractive_gain"],
        "k σ": body["tractive_gain_sigma"],
        "crr": body["crr"],
        "torque report gain (truth)": true_gain,
        "excitation s": body["valid_excitation_s"],
    }


def _replay(log: Path, vehicle: str, out: Path, *args: str) -> Streams:
    replay_offline(log, vehicle, "--estimates", str(out), *args, realism="typical")
    return by_name(read_jsonl(out))


def _final_error_pct(truth: Streams, estimates: Streams) -> float:
    last = estimates["mass_kg"][-1]
    truth_t = [s.t_sim for s in truth["mass_kg"]]
    true = float(
        np.interp(float(last.extra.get("t_ref", last.t_sim)), truth_t, [s.value for s in truth["mass_kg"]])
    )
    return 100 * (last.value / true - 1)


def drive_case(
    vehicle: str,
    kind: str,
    share: float,
    unit: int,
    folder: str,
    realism: str = "typical",
    duration_s: float | None = None,
    perturbations: tuple[str, ...] = (),
) -> Row:
    """One drive of a unit: replayed calibrated and uncalibrated (and, in the ideal world, on the oracle),
    then with each of ``perturbations`` calibrated and uncalibrated."""
    where = Path(folder)
    ci, si, ui = list(CYCLES).index(kind), SHARES.index(share) if share in SHARES else 1, unit
    cycle = CYCLES[kind].format(unit=unit)
    payload = round(share * load_vehicle(vehicle).payload_max_kg)
    seed = 100 * unit + 10 * si + ci
    log, truth = _recording(where, vehicle, cycle, payload, unit, seed, realism, duration_s)
    true_mass = truth["mass_kg"][0].value
    sign = 1.0 if (ci + si + ui) % 2 == 0 else -1.0
    prior = ("--prior-mass-kg", f"{true_mass * (1 + sign * PRIOR_OFF):.0f}")
    stem = log.with_suffix("")
    row: Row = {"case": f"{realism} {vehicle} {kind} {payload} kg u{unit}", "prior %": 100 * sign * PRIOR_OFF}

    def calibrated(perturbation: str | None) -> Streams | None:
        cal = _calibration_path(where, realism, vehicle, unit, perturbation)
        if not cal.is_file():
            return None
        label = perturbation or "cal"
        return _replay(
            log,
            vehicle,
            stem.with_suffix(f".{label}.jsonl"),
            *prior,
            *("--calibration", str(cal)),
            *_installation_args(vehicle, perturbation, where),
        )

    estimates = calibrated(None)
    if estimates is not None:
        (row[f"cal@{MARK_S:.0f}s %"],) = mass_error_at_excitation(truth, estimates, (MARK_S,))
        row["cal final %"] = _final_error_pct(truth, estimates)
        row["grade t_sim %"] = grade_rms_pct(truth, estimates, at="t_sim")
        row["grade t_ref %"] = grade_rms_pct(truth, estimates, at="t_ref")
        row["lag s"] = publish_lag_s(estimates)
        row["excitation s"] = estimates["valid_excitation_s"][-1].value
    uncalibrated = _replay(log, vehicle, stem.with_suffix(".uncal.jsonl"), *prior)
    row["uncal final %"] = _final_error_pct(truth, uncalibrated)
    covered, half_width = interval_at_excitation(truth, uncalibrated)
    row["uncal covered"], row["uncal ±%"] = float(covered), half_width
    if realism == IDEAL:
        oracle = ("--installation", str(oracle_installation(vehicle, where)))
        exact = _replay(log, vehicle, stem.with_suffix(".oracle.jsonl"), *prior, *oracle)
        (row[f"oracle@{ORACLE_MARK_S:.0f}s %"],) = mass_error_at_excitation(truth, exact, (ORACLE_MARK_S,))
        row["oracle grade t_ref %"] = grade_rms_pct(truth, exact, at="t_ref")
        row["oracle grade t_sim %"] = grade_rms_pct(truth, exact, at="t_sim")
    for perturbation in perturbations:
        off = calibrated(perturbation)
        row[f"{perturbation} cal %"] = math.nan if off is None else _final_error_pct(truth, off)
        wrong = _installation_args(vehicle, perturbation, where)
        plain = _replay(log, vehicle, stem.with_suffix(f".{perturbation}.uncal.jsonl"), *prior, *wrong)
        row[f"{perturbation} uncal %"] = _final_error_pct(truth, plain)
    return row


def _print_table(title: str, rows: list[Row], columns: list[str]) -> None:
    rows = [r for r in rows if any(c in r for c in columns)]
    if not rows:
        return
    print(f"\n{title}")
    width = max(len(str(r["case"])) for r in rows)
    print(f"{'case':<{width}} " + " ".join(f"{c:>14}" for c in columns))
    for r in rows:
        print(f"{r['case']:<{width}} " + " ".join(f"{float(r.get(c, math.nan)):14.2f}" for c in columns))
    table = np.array([[float(r.get(c, math.nan)) for c in columns] for r in rows])
    with np.errstate(all="ignore"):
        print(f"{'median':<{width}} " + " ".join(f"{v:14.2f}" for v in np.nanmedian(table, axis=0)))
        worst = np.nanmax(np.abs(table), axis=0)
    print(f"{'worst |x|':<{width}} " + " ".join(f"{v:14.2f}" for v in worst))


def _stats(rows: list[Row], column: str) -> tuple[float, float, int]:
    """Worst |x|, median |x| and the count of cases that have ``column`` (NaN: never reached, counted)."""
    values = np.array([float(r[column]) for r in rows if column in r])
    if values.size == 0:
        return math.nan, math.nan, 0
    finite = np.abs(values[np.isfinite(values)])
    worst = math.inf if finite.size < values.size else float(finite.max(initial=0.0))
    return worst, float(np.median(finite)) if finite.size else math.nan, int(values.size)


def summary(rows: list[Row]) -> list[str]:
    """One line per floor: the measured figure, the floor, and whether it holds."""
    lines = []

    def line(label: str, value: float, floor: float, at_most: bool = True) -> None:
        holds = value <= floor if at_most else value >= floor
        lines.append(f"{'PASS' if holds else 'FAIL'}  {label}: {value:.3f} (floor {floor:g})")

    typical = [r for r in rows if str(r["case"]).startswith("typical")]
    accel = [r for r in typical if f" {NO_ACCELEROMETER} " not in str(r["case"])]
    no_acc = [r for r in typical if f" {NO_ACCELEROMETER} " in str(r["case"])]
    ideal = [r for r in rows if str(r["case"]).startswith(IDEAL)]
    mark = f"cal@{MARK_S:.0f}s %"
    worst, median, n = _stats(accel, mark)
    line(f"with accelerometer, calibrated mass worst |error| at {MARK_S:.0f} s ({n} cases)", worst, 2.5)
    line(f"with accelerometer, calibrated mass median |error| at {MARK_S:.0f} s", median, 1.0)
    for label, group in (("with accelerometer", accel), ("no accelerometer", no_acc)):
        covered = [float(r["uncal covered"]) for r in group if "uncal covered" in r]
        if covered:
            half = [float(r["uncal ±%"]) for r in group if "uncal ±%" in r]
            line(
                f"{label}, uncalibrated 95 % interval coverage ({len(covered)} cases; half-width median "
                f"{np.nanmedian(half):.1f} %, worst {np.nanmax(half):.1f} %)",
                float(np.mean(covered)),
                0.95,
                at_most=False,
            )
    worst_grade, _, n = _stats(accel, "grade t_sim %")
    lag = np.nanmedian([float(r["lag s"]) for r in accel if "lag s" in r]) if n else math.nan
    line(
        f"with accelerometer, grade RMS at publish time, worst ({n} cases; median lag {lag:.2f} s)",
        worst_grade,
        0.4,
    )
    for kind, (mass_floor, grade_floor) in NO_ACC_FLOORS.items():
        group = [r for r in no_acc if f" {kind} " in str(r["case"])]
        if group:
            line(
                f"no accelerometer, {kind}: calibrated mass worst |error| at {MARK_S:.0f} s",
                _stats(group, mark)[0],
                mass_floor,
            )
            line(
                f"no accelerometer, {kind}: grade RMS at publish time, worst",
                _stats(group, "grade t_sim %")[0],
                grade_floor,
            )
    if ideal:
        line(
            f"ideal, oracle mass worst |error| at {ORACLE_MARK_S:.0f} s",
            _stats(ideal, f"oracle@{ORACLE_MARK_S:.0f}s %")[0],
            2.0,
        )
        line("ideal, oracle grade RMS worst (t_ref)", _stats(ideal, "oracle grade t_ref %")[0], 0.3)
        line(
            f"ideal, shipped installation calibrated, mass worst |error| at {MARK_S:.0f} s",
            _stats(ideal, mark)[0],
            2.0,
        )
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the middle payload and the first unit only")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument(
        "--duration", type=float, default=900.0, help="seconds of each drive (0: whole cycle)"
    )
    parser.add_argument(
        "--calibration-duration", type=float, default=0.0, help="seconds of each calibration drive (0: whole)"
    )
    parser.add_argument(
        "--folder", type=Path, help="keep recordings here and reuse them (default: a tmp one)"
    )
    parser.add_argument("--vehicles", default=",".join(VEHICLES), help="comma-separated subset")
    parser.add_argument(
        "--cycles", default=",".join(CYCLES), help="comma-separated subset of " + ",".join(CYCLES)
    )
    parser.add_argument(
        "--sensitivity",
        choices=("subset", "all", "none"),
        default="subset",
        help="which drives are replayed on perturbed installations (subset: the middle payload, first unit)",
    )
    parser.add_argument("--no-ideal", action="store_true", help="leave out the --realism ideal rows")
    parser.add_argument("--json", type=Path, help="also write every case's figures here")
    args = parser.parse_args(argv)
    vehicles, kinds = args.vehicles.split(","), args.cycles.split(",")
    shares, units = ((0.5,), (1,)) if args.quick else (SHARES, UNITS)
    duration = args.duration or None
    calibration_duration = args.calibration_duration or None

    def sensitive(share: float, unit: int) -> tuple[str, ...]:
        chosen = args.sensitivity == "all" or (
            args.sensitivity == "subset" and share == 0.5 and unit == units[0]
        )
        return tuple(PERTURBATIONS) if chosen else ()

    with tempfile.TemporaryDirectory() as scratch:
        folder = args.folder or Path(scratch)
        folder.mkdir(parents=True, exist_ok=True)
        perturbed_units = {u for s in shares for u in units if sensitive(s, u)}
        # The shipped installation's calibrations record the drives the perturbed ones replay again.
        cal_typical = functools.partial(calibration_case, duration_s=calibration_duration)
        shipped = [(v, u, None) for v in vehicles for u in units]
        cal_rows = run_cases("calibration", cal_typical, shipped, str(folder), args.jobs)
        perturbed = [(v, u, p) for v in vehicles for u in sorted(perturbed_units) for p in PERTURBATIONS]
        cal_rows += run_cases("calibration, perturbed", cal_typical, perturbed, str(folder), args.jobs)
        drives = [
            (v, k, s, u, str(folder), "typical", duration, sensitive(s, u))
            for v, k, s, u in itertools.product(vehicles, kinds, shares, units)
        ]
        if not args.no_ideal:
            cal_ideal = functools.partial(calibration_case, realism=IDEAL, duration_s=calibration_duration)
            cal_rows += run_cases(
                "calibration ideal", cal_ideal, [(v, 1, None) for v in vehicles], str(folder), args.jobs
            )
            drives += [(v, k, 0.5, 1, str(folder), IDEAL, duration, ()) for v in vehicles for k in kinds]
        rows = run_cases("drive", _drive, drives, "", args.jobs)
    _print_table(
        "calibration drives (k: learned tractive gain)",
        cal_rows,
        ["k", "k σ", "crr", "torque report gain (truth)", "excitation s"],
    )
    typical = [r for r in rows if str(r["case"]).startswith("typical")]
    accel = [r for r in typical if f" {NO_ACCELEROMETER} " not in str(r["case"])]
    no_acc = [r for r in typical if f" {NO_ACCELEROMETER} " in str(r["case"])]
    ideal = [r for r in rows if str(r["case"]).startswith(IDEAL)]
    mark = f"cal@{MARK_S:.0f}s %"
    grades = ["grade t_sim %", "grade t_ref %", "lag s"]
    _print_table(
        "typical, calibrated (with accelerometer)",
        accel,
        ["prior %", mark, "cal final %", *grades, "excitation s"],
    )
    _print_table(
        "typical, uncalibrated (with accelerometer)",
        accel,
        ["prior %", "uncal final %", "uncal covered", "uncal ±%"],
    )
    _print_table(
        "typical, no accelerometer (class8 on the tractor bus)",
        no_acc,
        ["prior %", mark, "cal final %", *grades, "uncal final %", "uncal covered", "uncal ±%"],
    )
    oracle = [f"oracle@{ORACLE_MARK_S:.0f}s %", "oracle grade t_ref %", "oracle grade t_sim %"]
    _print_table(
        "ideal (shipped installation calibrated; oracle)",
        ideal,
        ["prior %", mark, "cal final %", *grades, "uncal final %", *oracle],
    )
    sensitivity = [f"{p} {how} %" for p in PERTURBATIONS for how in ("cal", "uncal")]
    _print_table(
        "sensitivity: final mass error with one installation figure off",
        typical,
        ["cal final %", "uncal final %", *sensitivity],
    )
    print()
    for text in summary(rows):
        print(text)
    if args.json:
        atomic.write_text(args.json, json.dumps({"calibration": cal_rows, "drives": rows}, indent=1))
    return 0


def _drive(
    vehicle: str,
    kind: str,
    share: float,
    unit: int,
    folder: str,
    realism: str,
    duration_s: float | None,
    perturbations: tuple[str, ...],
    _unused: str,
) -> Row:
    """:func:`drive_case` in run_cases' calling form (the folder travels with the case)."""
    return drive_case(vehicle, kind, share, unit, folder, realism, duration_s, perturbations)


if __name__ == "__main__":
    sys.exit(main())
