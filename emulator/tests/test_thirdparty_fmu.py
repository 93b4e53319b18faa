"""The plant seam with an FMU the project did not write in C: built here with pythonfmu, bound by a
mapping file, driven through the whole emulator onto a bus log."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from emulator.cycles import load_cycle
from fume_agent.bus_input import recorded_frames
from fume_agent.decoder import J1939Decoder

HERE = Path(__file__).parent / "thirdparty"


@pytest.fixture(scope="module")
def mapping(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("thirdparty")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pythonfmu",
            "build",
            "-f",
            str(HERE / "point_mass_truck.py"),
            "-d",
            str(folder),
        ],
        check=True,
        capture_output=True,
    )
    shutil.copy(HERE / "point_mass_truck.toml", folder)
    return folder / "point_mass_truck.toml"


def _emulate(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "emulator.cli", "run", "--no-zenoh", "--quiet", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_a_pythonfmu_truck_drives_the_cycle_onto_the_bus(mapping, tmp_path):
    log = tmp_path / "run.blf"
    result = _emulate("--plant", f"mapping:{mapping}", "--duration", "120", "--afap", "--record", str(log))
    assert result.returncode == 0, result.stderr
    decoder = J1939Decoder()
    speeds, torques, coolant = [], [], []
    for frame in recorded_frames(log):
        group = decoder.feed(frame)
        if group is None:
            continue
        if group.name == "CCVS1":
            speeds.append((group.timestamp, group.values["WheelBasedVehicleSpeed"]))
        elif group.name == "EEC1":
            torques.append(group.values["ActualEnginePctTorque"])
        elif group.name == "ET1":
            coolant.append(group.values["EngineCoolantTemperature"])
    t, v = np.array(speeds).T
    cycle = load_cycle("hhddt_transient")
    error = v - 3.6 * np.array([cycle.speed_at(x) for x in t])
    assert np.sqrt(np.mean(error**2)) < 2.0  # km/h: the driver follows the trace with this model too
    assert max(torques) > 5  # the model's own torque reaches the bus
    assert coolant and all(c is None for c in coolant)  # a model without thermal states: not available


def test_a_mapping_that_lacks_an_output_is_refused_in_one_line(mapping, tmp_path):
    broken = tmp_path / "broken.toml"
    shutil.copy(mapping.parent / "PointMassTruck.fmu", tmp_path)
    broken.write_text(mapping.read_text().replace('speed_mps = "v"\n', ""))
    result = _emulate(
        "--plant", f"mapping:{broken}", "--duration", "1", "--afap", "--record", str(tmp_path / "x.blf")
    )
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0
    assert "broken.toml: outputs: missing speed_mps" in result.stderr
    assert not (tmp_path / "x.blf").exists()  # nothing half-written
