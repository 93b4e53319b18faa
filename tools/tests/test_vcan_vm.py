"""The SocketCAN VM's pieces that need no VM: the reduced bus profile, the guest script, bad input."""

from __future__ import annotations

import subprocess
import sys
from importlib import resources
from pathlib import Path

import pytest

from bus_profiles import load_bus_profile
from tools import socketcan_bench, vcan_vm


def test_reduced_profile_slows_only_the_named_groups(tmp_path: Path) -> None:
    shipped_text = resources.files("bus_profiles").joinpath("lmtv.toml").read_text()
    path = tmp_path / "reduced.toml"
    path.write_text(socketcan_bench.reduced_profile(shipped_text, {"EEC1": 100, "VDC2": 50}))
    shipped, reduced = load_bus_profile("lmtv"), load_bus_profile(str(path))
    assert reduced.messages["EEC1"].period_s == pytest.approx(0.1)
    assert reduced.messages["VDC2"].period_s == pytest.approx(0.05)
    changed = {name for name, message in reduced.messages.items() if message != shipped.messages[name]}
    assert changed == {"EEC1", "VDC2"}
    assert reduced.ecus == shipped.ecus


def test_reduced_profile_names_a_group_the_profile_lacks() -> None:
    shipped_text = resources.files("bus_profiles").joinpath("lmtv.toml").read_text()
    with pytest.raises(ValueError, match=r"\[messages\.NOPE\]"):
        socketcan_bench.reduced_profile(shipped_text, {"NOPE": 100})


def test_guest_script_brings_vcan0_up_before_the_command(tmp_path: Path) -> None:
    kit = vcan_vm.VmKit(tmp_path / "vmlinuz-6.1.0-58-amd64", tmp_path / "busybox", tmp_path / "bin")
    assert kit.kernel_version == "6.1.0-58-amd64"
    lines = vcan_vm.guest_script(kit, "candump -n 1 vcan0", tmp_path, tmp_path / "status").splitlines()
    up = next(i for i, line in enumerate(lines) if "ip link set vcan0 up" in line)
    command = lines.index("candump -n 1 vcan0")
    assert all(f"modprobe {module}" in "\n".join(lines[:up]) for module in vcan_vm.GUEST_MODULES)
    assert up < command < len(lines) - 1 and "status" in lines[command + 1]


def test_cache_follows_the_environment(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FUME_VM_CACHE", str(tmp_path / "vm"))
    assert vcan_vm.cache_dir() == tmp_path / "vm"


def test_no_command_is_one_line_and_exit_status_2() -> None:
    done = subprocess.run([sys.executable, "-m", "tools.vcan_vm"], capture_output=True, text=True)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == ["vcan_vm: error: command: nothing to run (give it after --)"]
