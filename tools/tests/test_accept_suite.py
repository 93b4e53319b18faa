"""Suite loading: the shipped example, list expansion, and one-line errors naming file and field."""

import pytest

from fume_hil.errors import InputError
from tools.accept.suite import load_suite

GOOD = """
[criteria]
grade_rms_pct = 0.3
[[cases]]
vehicle = ["lmtv", "mrap"]
cycle = "hhddt_transient"
payload_kg = [500, 2000]
"""


def _load(tmp_path, text):
    path = tmp_path / "suite.toml"
    path.write_text(text)
    return path, load_suite(str(path))


def test_the_example_loads_by_name():
    suite = load_suite("example")
    assert suite.name == "example" and len(suite.cases) == 3
    assert {c.vehicle for c in suite.cases} == {"lmtv", "mrap"}
    drop = next(c for c in suite.cases if c.scenario == "payload_drop")
    assert {c.name for c in drop.criteria} >= {"mass_error_pct", "grade_rms_pct", "payload_reacquire_s"}


def test_lists_expand_into_every_combination(tmp_path):
    _, suite = _load(tmp_path, GOOD)
    assert [c.id for c in suite.cases] == [
        "lmtv-hhddt_transient-500kg-s1",
        "lmtv-hhddt_transient-2000kg-s1",
        "mrap-hhddt_transient-500kg-s1",
        "mrap-hhddt_transient-2000kg-s1",
    ]
    assert suite.name == "suite"


@pytest.mark.parametrize(
    ("replace", "by", "message"),
    [
        ('vehicle = ["lmtv", "mrap"]', 'vehicle = "bike"', "cases[0].vehicle: 'bike' is not a vehicle"),
        ("payload_kg = [500, 2000]", "payload_kg = 5000", "cases[0].payload_kg: 5000 exceeds lmtv's 2268 kg"),
        ("payload_kg = [500, 2000]", 'payload_kg = "heavy"', "cases[0].payload_kg: must be a number >= 0"),
        ('cycle = "hhddt_transient"', 'cycle = "nowhere"', "cases[0].cycle: drive cycle 'nowhere': no such"),
        ("payload_kg = [500, 2000]", 'scenario = "nope"', "cases[0].scenario: scenario 'nope': no such"),
        ("grade_rms_pct = 0.3", "grade_rms = 0.3", "criteria.grade_rms: unknown criterion"),
        ("grade_rms_pct = 0.3", "grade_rms_pct = -1", "criteria.grade_rms_pct.max: must be a number >= 0"),
        ("grade_rms_pct = 0.3", "mass_error_pct = { at_excitation_s = 120 }", "mass_error_pct.max: missing"),
        (
            "grade_rms_pct = 0.3",
            "mass_error_pct = { max = 2, at = 1 }",
            "criteria.mass_error_pct.at: unknown",
        ),
        (
            "grade_rms_pct = 0.3",
            'false_alarms = { max = 0, alarms = "x" }',
            "alarms: must be a list of names",
        ),
        ("grade_rms_pct = 0.3", "", "cases[0].criteria: no pass criteria"),
        (
            'cycle = "hhddt_transient"',
            'cycle = "hhddt_transient"\ncolour = 1',
            "cases[0].colour: unknown field",
        ),
        (
            'cycle = "hhddt_transient"',
            'cycle = "hhddt_transient"\nname = "x"',
            "cases[0].name: names one case",
        ),
        ('vehicle = ["lmtv", "mrap"]', 'vehicle = ["lmtv", "lmtv"]', "cases: case 'lmtv-hhddt"),
        ("[[cases]]", "[[casez]]", "casez: unknown field"),
    ],
)
def test_bad_suites_are_one_line_naming_file_and_field(tmp_path, replace, by, message):
    path = tmp_path / "suite.toml"
    path.write_text(GOOD.replace(replace, by))
    with pytest.raises(InputError) as raised:
        load_suite(str(path))
    text = str(raised.value)
    assert "\n" not in text and text.startswith(f"{path}: ") and message in text, text


def test_unknown_suite_name_and_bad_toml(tmp_path):
    with pytest.raises(InputError, match=r"no such suite .*shipped: example"):
        load_suite("missing")
    path = tmp_path / "broken.toml"
    path.write_text("[criteria\n")
    with pytest.raises(InputError, match=f"{path}: not valid TOML"):
        load_suite(str(path))
