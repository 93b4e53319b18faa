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
    with pytest.raises(InputError, match="hhddt_transient"):
        load_cycle("no_such_cycle")
