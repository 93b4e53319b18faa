"""Installations: spec-sheet figures, never the plant's; a strict loader; a user's file reaches the agent."""

from __future__ import annotations

import ast
import math
import subprocess
import sys
import tomllib
from importlib import resources
from pathlib import Path

import pytest

from fume_agent.installations import DATA, load_installation, shipped
from fume_hil.errors import InputError
from fume_hil.streams import read_jsonl
from tools.processes import record_afap

AGENT = Path(__file__).resolve().parents[1]
TESTS = AGENT / "tests"
ROOT = AGENT.parent
# The agent reads the project's J1939 database from bus_profiles, nothing of a vehicle's bus profile.
BUS_PROFILES_ALLOWED = {"load_database", "dbc_text", "DBC_NAME"}


def _agent_sources() -> list[Path]:
    return [path for path in AGENT.rglob("*.py") if TESTS not in path.parents]


def test_agent_never_touches_the_plant():
    offences = []
    for path in _agent_sources():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                modules = [(alias.name, None) for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                modules = [(node.module, alias.name) for alias in node.names]
            elif isinstance(node, ast.Constant) and isinstance(node.value, str):
                # importlib.import_module("emulator..."), resources.files("emulator.vehicles"), paths
                text = node.value
                if text.startswith("emulator") or "vehicles" in text:
                    offences.append(f"{path}:{node.lineno}: string {text!r}")
                continue
            else:
                continue
            for module, name in modules:
                top = module.split(".")[0]
                if top == "emulator" or (top == "bus_profiles" and name not in BUS_PROFILES_ALLOWED):
                    offences.append(f"{path}:{node.lineno}: imports {module}.{name or ''}")
    for path in AGENT.joinpath(DATA).glob("*.toml"):
        if "emulator" in path.read_text(encoding="utf-8"):
            offences.append(f"{path}: mentions the emulator")
    assert not offences, "\n".join(offences)
    assert len(_agent_sources()) > 20  # the walk saw the package


def _plant(vehicle: str) -> dict[str, float]:
    """The plant's own figures, read here only, to show the installation is not them."""
    with open(ROOT / "emulator" / "vehicles" / f"{vehicle}.toml", "rb") as file:
        plant = tomllib.load(file)["plant"]
    return {
        "driveline_efficiency": plant["driveline_efficiency"],
        "rotating_mass_kg": plant["wheel_inertia_kgm2"] / plant["wheel_radius_m"] ** 2,
        "crr": plant["crr"],
        "rolling_radius_m": plant["wheel_radius_m"],
    }


@pytest.mark.parametrize("vehicle", ["lmtv", "mrap", "class8"])
def test_installation_is_uncertain_not_the_plant(vehicle):
    fitted = load_installation(vehicle)
    assert fitted.vehicle == vehicle
    figures = {
        "driveline_efficiency": fitted.driveline_efficiency,
        "rotating_mass_kg": fitted.rotating_mass_kg,
        "crr": fitted.crr,
        "rolling_radius_m": fitted.rolling_radius_m,
    }
    for name, truth in _plant(vehicle).items():
        figure = figures[name]
        low, high = figure.band()
        assert not math.isclose(figure.value, truth, rel_tol=1e-3), f"{vehicle} {name} is the plant's {truth}"
        assert low <= truth <= high, f"{vehicle} {name}: plant {truth:g} outside {low:g}..{high:g}"
        assert figure.source
    config = fitted.agent_config()
    assert config.driveline_efficiency == fitted.driveline_efficiency.value
    assert config.wheel_rotating_mass_kg == pytest.approx(fitted.rotating_mass_kg.value)
    assert (
        fitted.curb_mass_kg.value < config.prior_mass_kg < fitted.curb_mass_kg.value + fitted.payload_kg.value
    )


def test_radius_follows_the_designation():
    fitted = load_installation("class8")  # 295/75R22.5: 22.5 in rim, 221.25 mm section height
    assert fitted.free_radius_m == pytest.approx(22.5 * 0.0254 / 2 + 0.22125)
    assert fitted.rolling_radius_m.value == pytest.approx(fitted.free_radius_m * 0.975)
    assert shipped() == ["class8", "lmtv", "mrap"]


def _shipped_text(vehicle: str = "lmtv") -> str:
    return resources.files("fume_agent").joinpath(DATA, f"{vehicle}.toml").read_text(encoding="utf-8")


@pytest.mark.parametrize(
    ("old", "new", "field", "problem"),
    [
        ('vehicle = "lmtv"', 'vehicle = "lmtv"\ncolour = "green"', "", "unknown field(s) colour"),
        ("wheels = 4\n", "", "tyre", "missing field 'wheels'"),
        ("wheels = 4", 'wheels = "four"', "tyre.wheels", "expected int"),
        ("wheels = 4", "wheels = 40", "tyre.wheels", "40 is outside 2..26"),
        ("value = 0.86", "value = 1.3", "driveline.efficiency.value", "1.3 is outside the plausible 0.5..1"),
        ("value = 0.86, sigma = 0.03,", "value = 0.86,", "driveline.efficiency", "missing its uncertainty"),
        ("value = 0.009, low", "value = 0.02, low", "rolling_resistance.crr", "not within low..high"),
        ('"395/85R20"', '"16.00R20"', "tyre.designation", "not a metric size"),
        ("value = 7978.0", 'value = "7978"', "mass.curb_kg.value", "expected float"),
        ("sigma = 250.0, ", "sigma = 250.0, tolerance = 1, ", "mass.curb_kg", "unknown field(s) tolerance"),
    ],
)
def test_bad_installation_names_file_and_field(tmp_path, old, new, field, problem):
    text = _shipped_text()
    assert old in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    with pytest.raises(InputError) as caught:
        load_installation(path)
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: {field}" if field else f"{path}: ")
    assert problem in message


def test_unknown_vehicle_lists_the_known():
    with pytest.raises(InputError, match=r"--vehicle: no installation 'bike' \(known: class8, lmtv, mrap\)"):
        load_installation("bike")


def _replay(log: Path, estimates: Path, *options: str) -> subprocess.CompletedProcess:
    extra = (*options, "--no-zenoh", "--quiet")
    return subprocess.run(
        [sys.executable, "-m", "fume_agent.cli", "replay", str(log), "--estimates", str(estimates), *extra],
        capture_output=True,
        text=True,
        timeout=600,
    )


def _final_mass(estimates: Path) -> float:
    return [s.value for s in read_jsonl(estimates) if s.name == "mass_kg"][-1]


def test_replay_uses_a_custom_installation_file(tmp_path):
    log = tmp_path / "run.blf"
    record_afap(log, "--vehicle", "lmtv", "--cycle", "hhddt_transient", "--duration", "300", "--seed", "3")
    shipped_run = _replay(log, tmp_path / "shipped.jsonl")
    assert shipped_run.returncode == 0, shipped_run.stderr

    # The same truck, its driveline 10 % less efficient: the tractive force and so the mass scale with it.
    custom = tmp_path / "my_lmtv.toml"
    custom.write_text(_shipped_text().replace("value = 0.86,", "value = 0.774,", 1), encoding="utf-8")
    custom_run = _replay(log, tmp_path / "custom.jsonl", "--installation", str(custom))
    assert custom_run.returncode == 0, custom_run.stderr
    ratio = _final_mass(tmp_path / "custom.jsonl") / _final_mass(tmp_path / "shipped.jsonl")
    assert 0.86 < ratio < 0.94, ratio

    bad = tmp_path / "bad.toml"
    bad.write_text(_shipped_text().replace("wheels = 4", "wheels = 0"), encoding="utf-8")
    refused = _replay(log, tmp_path / "refused.jsonl", "--installation", str(bad))
    assert refused.returncode == 2
    assert refused.stderr.strip().splitlines() == [
        f"fume-agent: error: {bad}: tyre.wheels: 0 is outside 2..26"
    ]
    assert not (tmp_path / "refused.jsonl").exists()


def test_the_health_settings_come_from_the_installation(tmp_path):
    from fume_agent.health import HealthConfig

    shipped_health = HealthConfig.of(load_installation("lmtv").agent_config())
    assert (shipped_health.coolant_regulated_min_c, shipped_health.coolant_regulated_max_c) == (82.0, 96.0)
    text = _shipped_text().replace("opens_c = { value = 82.0", "opens_c = { value = 80.5")
    text = text.replace("idle_brake_pct = { value = 5.2", "idle_brake_pct = { value = 12.0")
    path = tmp_path / "my_lmtv.toml"
    path.write_text(text, encoding="utf-8")
    health = HealthConfig.of(load_installation(path).agent_config())
    assert health.coolant_regulated_min_c == 80.5 and health.idle_brake_pct == 12.0
    below = text.replace("engages_c = { value = 95.0, low = 93.0", "engages_c = { value = 76.0, low = 70.0")
    path.write_text(below, encoding="utf-8")
    with pytest.raises(InputError, match=r"health.fan_engages_c: is not above thermostat_opens_c"):
        load_installation(path)


def test_an_engine_make_longer_than_component_identification_allows_is_refused(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(_shipped_text().replace('make = "CAT"', 'make = "Caterpillar"'), encoding="utf-8")
    with pytest.raises(InputError, match=r"engine.make: 'Caterpillar' is longer than CI's 5-character make"):
        load_installation(path)
