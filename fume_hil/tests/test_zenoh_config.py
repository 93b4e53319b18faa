"""``--zenoh-config``: the shipped secure files load, bad files get one line and exit status 2."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from fume_hil.errors import InputError
from fume_hil.secure_zenoh import PASSWORD_PLACEHOLDER, ROLES, config_path
from fume_hil.streams import load_zenoh_config


@pytest.mark.parametrize("name", ["router", *ROLES])
def test_shipped_files_load_with_scouting_off(name):
    config = load_zenoh_config(config_path(name))
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    expected_mode = "router" if name == "router" else "client"
    assert json.loads(config.get_json("mode")) == expected_mode


def test_the_shipped_placeholder_password_is_warned_of_and_a_real_one_is_not(tmp_path, capsys):
    load_zenoh_config(config_path("agent"))
    warning = capsys.readouterr().err.strip().splitlines()
    assert len(warning) == 1 and "placeholder password" in warning[0] and "agent.json5" in warning[0]
    own = tmp_path / "agent.json5"
    own.write_text(config_path("agent").read_text().replace(PASSWORD_PLACEHOLDER, "3f9a0c51e2"))
    load_zenoh_config(own)
    load_zenoh_config(config_path("router"))  # no password of its own: the users' are in its dictionary
    assert capsys.readouterr().err == ""


def test_password_dictionary_is_read_beside_the_file(tmp_path):
    config = load_zenoh_config(config_path("router"))
    dictionary = json.loads(config.get_json("transport/auth/usrpwd/dictionary_file"))
    assert dictionary == str(config_path("router").resolve().parent / "credentials.txt")
    access = json.loads(config.get_json("access_control"))
    assert access["enabled"] is True and access["default_permission"] == "deny"


def test_malformed_file_is_named(tmp_path):
    bad = tmp_path / "bad.json5"
    bad.write_text("{mode: 'peer', listen: [")
    with pytest.raises(InputError, match=r"bad\.json5: not a zenoh configuration"):
        load_zenoh_config(bad)


@pytest.mark.parametrize("problem", ["missing", "no credentials file"])
def test_programs_exit_2_with_one_line(tmp_path, problem):
    if problem == "missing":
        config = tmp_path / "absent.json5"
    else:  # the router's file copied without the credentials.txt it names
        config = tmp_path / "router.json5"
        config.write_text(config_path("router").read_text())
    command = [sys.executable, "-m", "fume_agent.cli", "run", "--bus", "virtual:cfg", "--duration", "1"]
    result = subprocess.run(
        [*command, "--zenoh-config", str(config), "--quiet"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and str(config) in lines[0], result.stderr
