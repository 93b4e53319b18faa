import numpy as np
import pytest

from emulator.cycles import builtin_cycles, load_cycle, parse_cycle
from fume_hil.errors import InputError


def test_shipped_cycles_load_with_their_published_statistics():
    assert {"hhddt_transient", "epa_55mph", "epa_65mph"} <= set(builtin_cycles())
    transient = load_cycle("hhddt_transient")
    assert transient.duration_s == 668.0
    assert transient.distance_m[-1] == pytest.approx(4570, rel=0.01)
    assert not transient.grade.any()
    graded = load_cycle("epa_55mph")
    assert graded.grade.min() < -0.04 and graded.grade.max() > 0.04


MILE_M = 1609.344


@pytest.mark.parametrize(
    ("name", "duration_s", "distance_m", "max_kmh", "grade_range"),
    [
        # Official HHDDT cruise: 23.1 mi, 59.3 mph, 2083 s. FASTSim's smoothed trace covers the same
        # 23.06 mi but peaks at 58.6 mph and runs 2222 s, ending in 263 s of idle (see the README).
        ("hhddt_cruise", 2222.0, 23.06 * MILE_M, 94.33, (0.0, 0.0)),
        # VECTO-derived carculator cycles: regional 25.8 km, long haul 108 km, both capped at 85 km/h.
        ("vecto_regional", 1675.0, 25_836.0, 85.0, (-0.0526, 0.0559)),
        ("vecto_long_haul", 5824.0, 108_191.0, 85.0, (-0.0696, 0.0673)),
    ],
)
def test_vendored_heavy_duty_cycles_match_their_sources(name, duration_s, distance_m, max_kmh, grade_range):
    cycle = load_cycle(name)
    assert cycle.duration_s == duration_s
    assert cycle.distance_m[-1] == pytest.approx(distance_m, rel=0.002)
    assert cycle.speed_mps.max() * 3.6 == pytest.approx(max_kmh, abs=0.05)
    assert (cycle.grade.min(), cycle.grade.max()) == pytest.approx(grade_range, abs=5e-4)
    assert cycle.speed_mps[-1] == 0.0
    # Every vendored trace is one a truck can follow: no step beyond ±1 m/s² at 1 Hz.
    assert np.abs(np.diff(cycle.speed_mps) / np.diff(cycle.time_s)).max() <= 1.0 + 1e-6


def test_hhddt_cruise_starts_moving_at_zero_seconds():
    cycle = load_cycle("hhddt_cruise")
    assert cycle.time_s[0] == 0.0 and np.all(np.diff(cycle.time_s) == 1.0)
    assert cycle.speed_mps[0] == pytest.approx(0.892332)


FASTSIM_2 = "\ufeffcycSecs,cycMps,cycGrade,cycRoadType\r\n0,0,0,0\r\n1,2.5,0.01,0\r\n2,5,0.02,0\r\n"
FASTSIM_3 = "time_seconds,speed_meters_per_second,grade\n0,0,0\n1,2.5,-0.01\n2,5,-0.02\n"


@pytest.mark.parametrize(("text", "grade"), [(FASTSIM_2, 0.02), (FASTSIM_3, -0.02)])
def test_fastsim_cycle_files_load_as_they_are(tmp_path, text, grade):
    path = tmp_path / "fastsim.csv"
    path.write_bytes(text.encode("utf-8"))
    cycle = load_cycle(str(path))
    assert cycle.name == "fastsim"
    assert cycle.time_s.tolist() == [0.0, 1.0, 2.0]
    assert cycle.speed_mps.tolist() == [0.0, 2.5, 5.0]
    assert cycle.distance_m[-1] == pytest.approx(5.0)
    assert cycle.grade_at_distance(5.0) == pytest.approx(grade)


@pytest.mark.parametrize(
    ("text", "where", "problem"),
    [
        ("cycSecs,cycMps\n0,1\n", ":1", "missing FASTSim-2 column(s) cycGrade"),
        ("\ufeffcycSecs,cycMps,cycGrade\n0,0,0\n1,x,0\n", ":3", "cycMps 'x' is not a number"),
        ("cycSecs,cycMps,cycGrade\n0,0,0\n1,-2,0\n", ":3", "cycMps -2.0 is negative"),
        ("time_seconds,speed_meters_per_second\n0,1\n", ":1", "missing FASTSim-3 column(s) grade"),
        ("time_seconds,speed_meters_per_second,grade\n0,1,0\n0,2,0\n", ":3", "time_seconds 0.0 does not"),
        ("time_seconds,speed_meters_per_second,grade\n0,1,0.7\n", ":2", "grade 0.7 is beyond"),
    ],
)
def test_bad_fastsim_files_get_one_line_naming_file_line_and_field(tmp_path, text, where, problem):
    path = tmp_path / "bad.csv"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(InputError) as caught:
        load_cycle(str(path))
    message = str(caught.value)
    assert message.startswith(f"{path}{where}:") and problem in message and "\n" not in message


def test_a_header_of_no_known_format_lists_the_accepted_ones():
    with pytest.raises(InputError) as caught:
        parse_cycle("t,v,g\n0,1,0\n", "cycle.csv", "cycle")
    assert "time_s,speed_mps,grade" in str(caught.value) and "FASTSim-2 cycSecs" in str(caught.value)


def test_grade_is_looked_up_by_distance_on_the_route():
    trace = load_cycle("hhddt_transient").with_route(load_cycle("epa_55mph"), start_m=1000.0)
    route = load_cycle("epa_55mph")
    for distance in (0.0, 500.0, 2000.0):
        assert trace.grade_at_distance(distance) == pytest.approx(route.grade_at_distance(distance + 1000.0))
    assert np.ptp(trace.grade) > 0.02


@pytest.mark.parametrize(
    ("text", "where", "problem"),
    [
        ("", "cycle.csv", "empty file"),
        ("time_s,speed_mps\n0,1\n", "cycle.csv:1", "missing column(s) grade"),
        ("time_s,speed_mps,grade\n0,1,0\n1,x,0\n", "cycle.csv:3", "speed_mps 'x' is not a number"),
        ("time_s,speed_mps,grade\n0,1,0\n1,nan,0\n", "cycle.csv:3", "speed_mps is nan"),
        ("time_s,speed_mps,grade\n0,1,0\n0,2,0\n", "cycle.csv:3", "time_s 0.0 does not increase"),
        ("time_s,speed_mps,grade\n0,-1,0\n1,2,0\n", "cycle.csv:2", "speed_mps -1.0 is negative"),
        ("time_s,speed_mps,grade\n0,1,0.9\n1,2,0\n", "cycle.csv:2", "grade 0.9 is beyond"),
        ("time_s,speed_mps,grade\n0,1,0\n", "cycle.csv", "needs at least 2 samples"),
    ],
)
def test_bad_cycles_get_one_line_naming_file_line_and_field(text, where, problem):
    with pytest.raises(InputError) as caught:
        parse_cycle(text, "cycle.csv", "cycle")
    message = str(caught.value)
    assert message.startswith(where + ":") and problem in message and "\n" not in message


def test_unknown_cycle_name_lists_the_shipped_ones():
    with pytest.raises(InputError, match=r"hhddt_transient.*tactical:<seed>"):
        load_cycle("no_such_cycle")


def test_tactical_courses_load_by_name():
    assert load_cycle("tactical:1").name == "tactical:1"
    with pytest.raises(
        InputError, match=r"^drive cycle 'tactical:x': seed 'x' is not a non-negative integer$"
    ):
        load_cycle("tactical:x")


def test_scalar_lookups_agree_with_numpy_interpolation():
    cycle = load_cycle("epa_55mph")
    rng = np.random.default_rng(0)
    for t in rng.uniform(-10, cycle.duration_s + 10, 200):
        assert cycle.speed_at(t) == pytest.approx(np.interp(t, cycle.time_s, cycle.speed_mps))
    for d in rng.uniform(-10, cycle.road_distance_m[-1] + 10, 200):
        expected = np.interp(d, cycle.road_distance_m, cycle.road_grade)
        assert cycle.grade_at_distance(d) == pytest.approx(expected)
