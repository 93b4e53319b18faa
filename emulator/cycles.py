"""Drive cycles: a speed trace against time, and a road grade profile against distance."""

from __future__ import annotations

import bisect
import csv
import io
import math
from dataclasses import dataclass
from functools import cached_property
from importlib import resources
from pathlib import Path

import numpy as np

from fume_hil.errors import InputError, read_text

COLUMNS = ("time_s", "speed_mps", "grade")
# Headers we read, by the columns that play time, speed and grade: ours, then FASTSim 2's (whose files may
# add cycRoadType and often start with a BOM) and FASTSim 3's, so their cycle files load unconverted.
FORMATS = {
    "": COLUMNS,
    "FASTSim-2 ": ("cycSecs", "cycMps", "cycGrade"),
    "FASTSim-3 ": ("time_seconds", "speed_meters_per_second", "grade"),
}
TACTICAL_PREFIX = "tactical:"
MAX_GRADE = 0.6  # 31°: steeper than any road a wheeled truck drives
MAX_SPEED_MPS = 50.0  # 180 km/h: a speed column in km/h or mph read as m/s lands beyond it
# The finest a drive trace comes (100 Hz); closer samples are a time column in the wrong unit, and a
# cycle of 10⁻¹² s gave a bus load of 4·10⁸ %.
MIN_STEP_S = 0.01


@dataclass(frozen=True)
class DriveCycle:
    """A speed trace (``time_s``, ``speed_mps``, and the distance it covers) and a road: grade
    against distance along it, by default the trace's own grade column at the trace's own distance."""

    name: str
    time_s: np.ndarray
    speed_mps: np.ndarray
    distance_m: np.ndarray  # the trace's own distance at each time sample
    road_distance_m: np.ndarray
    road_grade: np.ndarray

    @property
    def grade(self) -> np.ndarray:
        """Grade along the trace, at each of its time samples."""
        return np.interp(self.distance_m, self.road_distance_m, self.road_grade)

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1])

    # Scalar lookups happen several times per 10 ms step: bisect on lists beats np.interp's overhead.
    @cached_property
    def _speed_table(self) -> tuple[list[float], list[float]]:
        return self.time_s.tolist(), self.speed_mps.tolist()

    @cached_property
    def _road_table(self) -> tuple[list[float], list[float]]:
        return self.road_distance_m.tolist(), self.road_grade.tolist()

    def speed_at(self, t: float) -> float:
        return _lerp(*self._speed_table, t)

    def grade_at_distance(self, distance_m: float) -> float:
        return _lerp(*self._road_table, distance_m)

    def with_route(self, route: DriveCycle, start_m: float = 0.0) -> DriveCycle:
        """This speed trace on another cycle's road, starting ``start_m`` into it: the grade comes from
        ``route`` by distance (held at its last value past the route's end)."""
        length = route.road_distance_m[-1]
        if not 0.0 <= start_m < length:
            raise InputError(
                "route start", f"{start_m:g} m is outside route {route.name!r} (0..{length:.0f} m)"
            )
        name = f"{self.name}@{route.name}" + (f"+{start_m:g}m" if start_m else "")
        road_distance = route.road_distance_m - start_m
        return DriveCycle(name, self.time_s, self.speed_mps, self.distance_m, road_distance, route.road_grade)


def _lerp(xs: list[float], ys: list[float], x: float) -> float:
    """np.interp for one point: linear inside, the end values held outside."""
    i = bisect.bisect_right(xs, x)
    if i == 0:
        return ys[0]
    if i == len(xs):
        return ys[-1]
    x0, x1 = xs[i - 1], xs[i]
    return ys[i - 1] + (ys[i] - ys[i - 1]) * (x - x0) / (x1 - x0)


def builtin_cycles() -> list[str]:
    return sorted(
        entry.name[:-4] for entry in resources.files("drive_cycles").iterdir() if entry.name.endswith(".csv")
    )


def load_cycle(name_or_path: str) -> DriveCycle:
    """A shipped cycle by name (``hhddt_transient``), a generated tactical course (``tactical:<seed>``) or a
    CSV file by path (ours or FASTSim 2/3); errors name file and line."""
    if name_or_path.startswith(TACTICAL_PREFIX):
        return _tactical(name_or_path)
    path = Path(name_or_path)
    if path.suffix.lower() == ".csv":
        text = read_text(path, "drive cycle", encoding="utf-8-sig")
        return parse_cycle(text, str(path), path.stem)
    entry = resources.files("drive_cycles").joinpath(f"{name_or_path}.csv")
    if not entry.is_file():
        known = ", ".join(builtin_cycles())
        raise InputError(
            f"drive cycle {name_or_path!r}",
            f"no such cycle (shipped: {known}; or {TACTICAL_PREFIX}<seed>, or a .csv path)",
        )
    return parse_cycle(
        entry.read_text(encoding="utf-8-sig"), f"drive_cycles/{name_or_path}.csv", name_or_path
    )


def _tactical(name: str) -> DriveCycle:
    # Imported here because the generator builds on this module's DriveCycle.
    from emulator.courses import tactical_course

    seed = name.removeprefix(TACTICAL_PREFIX)
    if not (seed.isascii() and seed.isdigit()):
        raise InputError(f"drive cycle {name!r}", f"seed {seed!r} is not a non-negative integer")
    return tactical_course(int(seed))


def trace_distance(time_s: np.ndarray, speed_mps: np.ndarray) -> np.ndarray:
    """Distance covered by a speed trace at each of its samples, speed taken as linear between them."""
    return np.concatenate([[0.0], np.cumsum(0.5 * (speed_mps[1:] + speed_mps[:-1]) * np.diff(time_s))])


def _columns_for(header: list[str], source: str) -> tuple[str, ...]:
    """The time, speed and grade columns of whichever format the header shares most columns with."""
    label, columns = max(FORMATS.items(), key=lambda item: sum(column in header for column in item[1]))
    missing = [column for column in columns if column not in header]
    if missing:
        accepted = " or ".join(f"{fmt}{','.join(names)}" for fmt, names in FORMATS.items())
        raise InputError(f"{source}:1", f"missing {label}column(s) {', '.join(missing)} (need {accepted})")
    return columns


def parse_cycle(text: str, source: str, name: str) -> DriveCycle:
    reader = csv.reader(io.StringIO(text.removeprefix("\ufeff")))
    header = next(reader, None)
    if header is None:
        raise InputError(source, "empty file")
    header = [column.strip() for column in header]
    seen: set[str] = set()
    for column in header:
        if column in seen:
            raise InputError(f"{source}:1", f"column {column!r} appears twice")
        seen.add(column)
    columns = _columns_for(header, source)
    index = [header.index(column) for column in columns]
    time_column, speed_column, grade_column = columns
    rows: list[tuple[float, float, float]] = []
    for line_number, row in enumerate(reader, 2):
        if not row or all(not cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise InputError(f"{source}:{line_number}", f"{len(row)} fields, the header has {len(header)}")
        values = []
        for column, i in zip(columns, index, strict=True):
            cell = row[i].strip()
            try:
                value = float(cell)
            except ValueError:
                raise InputError(f"{source}:{line_number}", f"{column} {cell!r} is not a number") from None
            if not math.isfinite(value):
                raise InputError(f"{source}:{line_number}", f"{column} is {cell}")
            values.append(value)
        t, v, g = values
        if v < 0:
            raise InputError(f"{source}:{line_number}", f"{speed_column} {v} is negative")
        if v > MAX_SPEED_MPS:
            raise InputError(
                f"{source}:{line_number}",
                f"{speed_column} {v} is beyond {MAX_SPEED_MPS:g} m/s (a heavy truck's governed speed is ~30)",
            )
        if abs(g) > MAX_GRADE:
            raise InputError(
                f"{source}:{line_number}", f"{grade_column} {g} is beyond ±{MAX_GRADE} (rise over run)"
            )
        if rows and t <= rows[-1][0]:
            raise InputError(
                f"{source}:{line_number}", f"{time_column} {t} does not increase (previous {rows[-1][0]})"
            )
        if rows and t - rows[-1][0] < MIN_STEP_S:
            raise InputError(
                f"{source}:{line_number}",
                f"{time_column} {t} is {t - rows[-1][0]:.3g} s after the previous sample (at least "
                f"{MIN_STEP_S:g} s: seconds?)",
            )
        rows.append((t, v, g))
    if len(rows) < 2:
        raise InputError(source, f"needs at least 2 samples, has {len(rows)}")
    data = np.array(rows)
    time_s = data[:, 0] - data[0, 0]
    speed = data[:, 1]
    distance = trace_distance(time_s, speed)
    return DriveCycle(name, time_s, speed, distance, distance, data[:, 2])
