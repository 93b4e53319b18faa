import numpy as np
import pytest

from emulator.courses import tactical_course
from fume_hil.errors import InputError

SEEDS = range(8)


@pytest.fixture(scope="module")
def courses():
    return {seed: tactical_course(seed) for seed in SEEDS}


def test_same_seed_same_course_other_seed_other_course(courses):
    again = tactical_course(3)
    assert np.array_equal(again.speed_mps, courses[3].speed_mps)
    assert np.array_equal(again.road_grade, courses[3].road_grade)
    assert not np.array_equal(courses[3].road_grade, courses[4].road_grade)
    assert not np.array_equal(courses[3].speed_mps[:500], courses[4].speed_mps[:500])


@pytest.mark.parametrize("seed", SEEDS)
def test_road_is_hilly_within_the_grade_bound_and_ramps_smoothly(courses, seed):
    course = courses[seed]
    assert course.road_distance_m[-1] == 8000.0
    grade = course.road_grade
    assert np.abs(grade).max() <= 0.15
    assert np.abs(grade).max() > 0.10
    assert grade.min() < -0.02 and grade.max() > 0.02
    step = np.diff(course.road_distance_m)
    assert (np.abs(np.diff(grade)) / step).max() <= 0.002 + 1e-12
    assert grade[0] == 0.0 and grade[-1] == 0.0


@pytest.mark.parametrize("seed", SEEDS)
def test_trace_is_drivable_and_covers_the_road(courses, seed):
    course = courses[seed]
    speed = course.speed_mps
    assert np.all(np.diff(course.time_s) == 1.0)
    assert speed.min() >= 0.0 and speed[0] == 0.0 and speed[-1] == 0.0
    assert speed.max() * 3.6 <= 50.0 + 1e-9
    accel = np.diff(speed) / np.diff(course.time_s)
    assert accel.max() <= 1.0 and accel.min() >= -1.5
    assert course.distance_m[-1] == pytest.approx(8000.0, abs=2.0)
    # Checkpoints: stretches at rest of 10-60 s between the start and the finish.
    moving = speed > 0.0
    starts = np.flatnonzero(~moving[:-1] & moving[1:])[1:] + 1
    stops = np.flatnonzero(moving[:-1] & ~moving[1:]) + 1
    dwell = starts - stops[: len(starts)]
    assert 2 <= len(dwell) <= 4 and np.all((dwell >= 9) & (dwell <= 61))


@pytest.mark.parametrize("seed", SEEDS)
def test_steep_grades_are_driven_slower(courses, seed):
    course = courses[seed]
    steep = np.abs(course.grade) > 0.12
    assert steep.any()
    assert course.speed_mps[steep].max() * 3.6 < 30.0


def test_options_shape_the_course():
    gentle = tactical_course(1, length_m=3000.0, max_grade=0.06, speed_limits_kmh=(20.0, 30.0))
    assert gentle.road_distance_m[-1] == 3000.0
    assert 0.045 <= np.abs(gentle.road_grade).max() <= 0.06
    assert gentle.speed_mps.max() * 3.6 <= 30.0 + 1e-9
    # The steep-grade limit only ever lowers a zone's limit: faster zones are driven faster.
    fast = tactical_course(1, speed_limits_kmh=(60.0, 90.0))
    assert fast.speed_mps.max() * 3.6 > 60.0


@pytest.mark.parametrize(
    ("options", "problem"),
    [
        ({"length_m": 500.0}, "length_m 500 is outside 2000..100000"),
        ({"max_grade": 0.7}, "max_grade 0.7 is outside"),
        ({"accel_mps2": 1.2}, "accel_mps2 1.2 is outside"),
        ({"max_grade": 0.3}, "max_grade 0.3 needs grade_rate_per_m ≥ 0.003"),
    ],
)
def test_bad_options_get_one_line(options, problem):
    with pytest.raises(InputError) as caught:
        tactical_course(1, **options)
    message = str(caught.value)
    assert message.startswith("tactical:1: ") and problem in message and "\n" not in message
