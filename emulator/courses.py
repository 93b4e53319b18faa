"""Synthetic tactical courses: a hilly gravel road with checkpoints, and a speed trace a driver could follow.

The Army's hilly test courses (Churchville B, Munson) publish no time series, so this builds seeded
stand-ins for them. The road comes first, by distance: grade segments up to ``max_grade`` joined by ramps
whose grade changes at a fixed rate per metre (a road designer's parabolic vertical curve), speed-limit
zones of a gravel road, and checkpoints. The speed trace is then the fastest one that keeps to the limits
with gentle acceleration and braking, dwells at each checkpoint, and is sampled at 1 Hz like the shipped
cycles. The same seed gives the same course (``numpy.random.default_rng``).
"""

from __future__ import annotations

import math

import numpy as np

from emulator.cycles import MAX_GRADE, TACTICAL_PREFIX, DriveCycle, trace_distance
from fume_hil.errors import InputError

ROAD_STEP_M = 1.0  # a ramp at the default rate changes grade 0.2 % per step, and stops land within 1 m
SEGMENT_M = (200.0, 600.0)  # a grade segment; 200 m holds a ramp from −15 % to +15 % at the default rate
ZONE_M = (400.0, 1500.0)  # a speed-limit zone
FLAT_ENDS_M = 200.0  # level ground at the start and the finish, where a convoy forms up and parks
STEEP_SHARE = 0.75  # one segment at least this share of max_grade, so every course has a real climb
ELEVATION_SCALE_M = 40.0  # hills lean back toward the start's elevation, so a course is not one long climb
# A driver's own limit on steep pitches, as (|grade|, km/h): none up to 5 %, then from 50 km/h down to 20.
GRADE_SPEED = ((0.05, 50.0), (0.15, 20.0))
FULL_CLIMB_GRADE = 0.15  # on a climb this steep only CLIMB_ACCEL_SHARE of the level-road acceleration is left
CLIMB_ACCEL_SHARE = 0.3
STOPS = (2, 4)  # checkpoints on the way, not counting the finish
DWELL_S = (10.0, 60.0)
IDLE_S = 10.0  # at rest before the first pull-away and after the finish, as the regulatory cycles do
KMH = 1 / 3.6


def tactical_course(
    seed: int,
    length_m: float = 8000.0,
    max_grade: float = 0.15,
    *,
    grade_rate_per_m: float = 0.002,
    speed_limits_kmh: tuple[float, float] = (25.0, 50.0),
    accel_mps2: float = 0.6,
    decel_mps2: float = 0.7,
    stop_decel_mps2: float = 1.2,
) -> DriveCycle:
    """A seeded course of ``length_m`` metres: grades within ±``max_grade`` with at least one stretch at
    three quarters of it or more, grade changing at most ``grade_rate_per_m`` per metre, speed-limit zones
    of 5 km/h steps within ``speed_limits_kmh`` (slower on steep grades), two to four checkpoints with a
    10–60 s dwell, and a trace that accelerates at ``accel_mps2`` at most (less on climbs), slows for lower
    limits at ``decel_mps2`` and brakes into stops at ``stop_decel_mps2``."""
    where = f"{TACTICAL_PREFIX}{seed}"
    _check(where, "length_m", length_m, 2000.0, 100_000.0)
    _check(where, "max_grade", max_grade, 0.01, MAX_GRADE)
    _check(where, "grade_rate_per_m", grade_rate_per_m, 1e-4, 0.01)
    _check(where, "speed_limits_kmh[0]", speed_limits_kmh[0], 5.0, speed_limits_kmh[1])
    _check(where, "speed_limits_kmh[1]", speed_limits_kmh[1], speed_limits_kmh[0], 120.0)
    _check(where, "accel_mps2", accel_mps2, 0.05, 1.0)
    _check(where, "decel_mps2", decel_mps2, 0.05, 1.0)
    _check(where, "stop_decel_mps2", stop_decel_mps2, 0.05, 1.5)
    if 2 * max_grade / grade_rate_per_m > SEGMENT_M[0]:
        # Else a ramp from one extreme to the other would not finish within the shortest segment.
        raise InputError(
            where,
            f"max_grade {max_grade:g} needs grade_rate_per_m ≥ {2 * max_grade / SEGMENT_M[0]:g} "
            f"to ramp between ±max_grade within {SEGMENT_M[0]:g} m",
        )
    rng = np.random.default_rng(seed)
    distance = np.arange(0.0, length_m + ROAD_STEP_M / 2, ROAD_STEP_M)
    grade = _grade_profile(rng, distance, max_grade, grade_rate_per_m)
    limit = np.minimum(_zone_limits(rng, distance, speed_limits_kmh), _grade_limit(grade))
    stops = _stops(rng, distance)
    dwell = rng.integers(int(DWELL_S[0]), int(DWELL_S[1]) + 1, len(stops)).astype(float)
    speed = _speed_profile(grade, limit, stops, accel_mps2, decel_mps2, stop_decel_mps2)
    time_s, speed_mps = _sample_1hz(speed, stops, dwell)
    return DriveCycle(where, time_s, speed_mps, trace_distance(time_s, speed_mps), distance, grade)


def _check(where: str, name: str, value: float, low: float, high: float) -> None:
    if not low <= value <= high:
        raise InputError(where, f"{name} {value:g} is outside {low:g}..{high:g}")


def _grade_profile(
    rng: np.random.Generator, distance: np.ndarray, max_grade: float, rate: float
) -> np.ndarray:
    """Grade at each road point: level ends, random segments between, and ramps of ``rate`` per metre."""
    length = distance[-1]
    bounds = [0.0, FLAT_ENDS_M]
    while bounds[-1] < length - FLAT_ENDS_M - SEGMENT_M[0]:
        bounds.append(min(bounds[-1] + rng.uniform(*SEGMENT_M), length - FLAT_ENDS_M))
    bounds[-1] = length - FLAT_ENDS_M  # the last inner segment absorbs what is left, at least SEGMENT_M[0]
    bounds.append(length)
    inner = len(bounds) - 3
    # Mostly gentle road, some moderate hills and a few steep pitches, as on a rolling gravel course.
    gentle = min(0.02, max_grade)
    magnitude = np.where(
        rng.random(inner) < 0.35,
        rng.uniform(0.0, gentle, inner),
        rng.uniform(gentle, max_grade, inner),
    )
    magnitude[rng.integers(inner)] = rng.uniform(STEEP_SHARE, 1.0) * max_grade
    targets = [0.0]
    elevation = 0.0
    for k, size in enumerate(magnitude):
        up = rng.random() < 1 / (1 + math.exp(elevation / ELEVATION_SCALE_M))
        targets.append(size if up else -size)
        elevation += targets[-1] * (bounds[k + 2] - bounds[k + 1])
    targets.append(0.0)
    target = np.asarray(targets)[np.searchsorted(bounds, distance, side="right").clip(1, len(targets)) - 1]
    # Ramps start where a segment starts; tactical_course checked that the shortest segment can hold a
    # ramp between the two extremes, so every segment reaches its grade.
    grade = np.empty_like(target)
    grade[0] = target[0]
    step = rate * ROAD_STEP_M
    for i in range(1, len(target)):
        grade[i] = grade[i - 1] + min(max(target[i] - grade[i - 1], -step), step)
    return grade


def _zone_limits(
    rng: np.random.Generator, distance: np.ndarray, limits_kmh: tuple[float, float]
) -> np.ndarray:
    """The posted limit at each road point: zones of random length, limits in 5 km/h steps."""
    choices = np.arange(limits_kmh[0], limits_kmh[1] + 1e-9, 5.0)
    limit = np.empty_like(distance)
    start = 0.0
    while start <= distance[-1]:
        end = start + rng.uniform(*ZONE_M)
        limit[(distance >= start) & (distance < end)] = rng.choice(choices) * KMH
        start = end
    return limit


def _grade_limit(grade: np.ndarray) -> np.ndarray:
    """A driver's own limit on a steep pitch: a laden truck crawls up it and holds back going down."""
    (gentle, fast), (steep, slow) = GRADE_SPEED
    steepness = np.abs(grade)
    return np.where(steepness <= gentle, np.inf, np.interp(steepness, [gentle, steep], [fast, slow]) * KMH)


def _stops(rng: np.random.Generator, distance: np.ndarray) -> np.ndarray:
    """Road indices of the checkpoints: one in the middle three fifths of each of a few equal stretches,
    so they are spread out and never on the level ends."""
    count = int(rng.integers(STOPS[0], STOPS[1] + 1))
    edges = np.linspace(FLAT_ENDS_M, distance[-1] - FLAT_ENDS_M, count + 1)
    width = np.diff(edges)
    at = edges[:-1] + width * rng.uniform(0.2, 0.8, count)
    return np.searchsorted(distance, at)


def _speed_profile(
    grade: np.ndarray,
    limit: np.ndarray,
    stops: np.ndarray,
    accel: float,
    decel: float,
    stop_decel: float,
) -> np.ndarray:
    """Speed at each road point: the fastest within ``limit`` that starts and ends at rest, is at rest at
    each stop, and keeps to the acceleration and braking rates (constant acceleration between points)."""
    at_rest = np.full_like(limit, np.inf)
    at_rest[[0, *stops, -1]] = 0.0
    # Braking for a lower limit is gentler than braking into a stop, so each gets its own backward pass.
    speed = np.minimum(_brake_into(limit, decel), _brake_into(at_rest, stop_decel))
    climb = np.clip(grade / FULL_CLIMB_GRADE, 0.0, 1.0)
    available = accel * (1 - (1 - CLIMB_ACCEL_SHARE) * climb)
    for i in range(1, len(speed)):
        speed[i] = min(speed[i], math.sqrt(speed[i - 1] ** 2 + 2 * available[i - 1] * ROAD_STEP_M))
    return speed


def _brake_into(ceiling: np.ndarray, decel: float) -> np.ndarray:
    """The highest speeds under ``ceiling`` that meet each later, lower ceiling braking at ``decel``."""
    speed = ceiling.copy()
    reach = 2 * decel * ROAD_STEP_M
    for i in range(len(speed) - 2, -1, -1):
        speed[i] = min(speed[i], math.sqrt(speed[i + 1] ** 2 + reach))
    return speed


def _sample_1hz(speed: np.ndarray, stops: np.ndarray, dwell: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The trace against time at 1 Hz, with idle at both ends and the dwell at each stop.

    Between road points the acceleration is constant, so speed is linear in time there and the step takes
    2·ds/(v0 + v1); a 1 Hz sample of that keeps each second's mean acceleration within the rates."""
    step_s = 2 * ROAD_STEP_M / (speed[1:] + speed[:-1])
    arrival = IDLE_S + np.concatenate([[0.0], np.cumsum(step_s)])
    held = np.zeros_like(arrival)
    held[stops] = dwell
    arrival += np.concatenate([[0.0], np.cumsum(held)[:-1]])
    # Each stop is at rest from its arrival to its departure; the start and finish rest in the idle.
    time_points = np.concatenate([[0.0], arrival, arrival[stops] + dwell, [arrival[-1] + IDLE_S]])
    speed_points = np.concatenate([[0.0], speed, np.zeros(len(stops)), [0.0]])
    order = np.argsort(time_points, kind="stable")
    time_s = np.arange(0.0, math.ceil(time_points[-1]) + 1)
    return time_s, np.interp(time_s, time_points[order], speed_points[order])
