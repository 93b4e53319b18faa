"""One PNG per case: mass (with its 95 % interval) and grade estimated against truth, and speed, on the
simulation timeline, with each fault's onset marked."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display on a bench or CI machine

import matplotlib.pyplot as plt

from fume_hil.atomic import commit, partial_path
from tools.accept.criteria import CaseData, Streams, faults


def _truth(streams: Streams, name: str) -> tuple[list[float], list[float]]:
    samples = streams.get(name, [])
    return [s.t_sim for s in samples], [s.value for s in samples]


def _estimate(streams: Streams, name: str) -> tuple[list[float], list[float]]:
    samples = streams.get(name, [])
    return [float(s.extra.get("t_ref", s.t_sim)) for s in samples], [s.value for s in samples]


def plot_case(path: Path, data: CaseData, title: str) -> None:
    figure, (mass, grade, speed) = plt.subplots(3, 1, figsize=(10, 8), sharex=True, layout="constrained")
    figure.suptitle(title)

    mass_samples = [s for s in data.estimates.get("mass_kg", []) if "ci95" in s.extra]
    if mass_samples:
        mass.fill_between(
            [float(s.extra["t_ref"]) for s in mass_samples],
            [s.extra["ci95"][0] for s in mass_samples],
            [s.extra["ci95"][1] for s in mass_samples],
            color="tab:blue",
            alpha=0.2,
            label="95 % interval",
        )
    mass.plot(*_estimate(data.estimates, "mass_kg"), color="tab:blue", label="estimate")
    mass.plot(*_truth(data.truth, "mass_kg"), color="black", linestyle="--", label="truth")
    truth_mass = _truth(data.truth, "mass_kg")[1]
    if truth_mass:  # the prior's interval is tonnes wide: keep the truth in view
        mass.set_ylim(0.7 * min(truth_mass), 1.3 * max(truth_mass))
    mass.set_ylabel("mass (kg)")

    t, g = _estimate(data.estimates, "grade")
    grade.plot(t, [100 * v for v in g], color="tab:orange", label="estimate")
    t, g = _truth(data.truth, "grade")
    grade.plot(t, [100 * v for v in g], color="black", linestyle="--", label="truth")
    grade.set_ylabel("grade (%)")

    t, v = _estimate(data.estimates, "speed_mps")
    speed.plot(t, [3.6 * x for x in v], color="tab:green", label="estimate")
    t, v = _truth(data.truth, "speed_mps")
    speed.plot(t, [3.6 * x for x in v], color="black", linestyle="--", linewidth=0.8, label="truth")
    speed.set_ylabel("speed (km/h)")
    speed.set_xlabel("simulation time (s)")

    for name, onset in faults(data.truth).items():
        for axes in (mass, grade, speed):
            axes.axvline(onset, color="tab:red", linewidth=0.8)
        mass.annotate(name, (onset, 1), xycoords=("data", "axes fraction"), color="tab:red", va="top")
    for axes in (mass, grade, speed):
        axes.grid(alpha=0.3)
        axes.legend(loc="upper right", fontsize="small")
    figure.savefig(partial_path(path), dpi=90)
    commit(partial_path(path), path)
    plt.close(figure)
