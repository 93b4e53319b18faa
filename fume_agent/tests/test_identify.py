"""Which truck this is: the shipped buses identify as their vehicles, a mismatch is refused or warned of,
and what cannot be told apart is said."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import can
import pytest

from fume_agent.bus_input import recorded_frames
from fume_agent.identify import WINDOW_S, BusIdentity, Component, IdentityListener, check, choose
from fume_agent.installations import load_installation, shipped
from fume_hil.errors import InputError
from fume_hil.j1939.ids import frame_id
from fume_hil.j1939.transport import bam_frames
from tools.processes import BUS_PROFILE_VEHICLES, record_afap

SHIPPED = [load_installation(v) for v in shipped()]


@pytest.fixture(scope="module")
def recordings(tmp_path_factory) -> dict[str, Path]:
    """15 s of each shipped bus profile, under the vehicle it runs with, in the typical world."""
    folder = tmp_path_factory.mktemp("buses")
    runs = BUS_PROFILE_VEHICLES
    logs = {}
    for profile, vehicle in runs.items():
        logs[profile] = folder / f"{profile}.blf"
        args = ("--vehicle", vehicle, "--bus-profile", profile, "--cycle", "hhddt_transient")
        record_afap(logs[profile], *args, "--duration", "15", "--seed", "4", realism="typical")
    return logs


@pytest.mark.parametrize(
    "profile, vehicle",
    [
        ("lmtv", "lmtv"),
        ("lmtv_legacy", "lmtv"),
        ("mrap", "mrap"),
        ("mrap_stress", "mrap"),
        ("class8", "class8"),
        ("class8_tractor", "class8"),
    ],
)
def test_each_shipped_bus_identifies_its_vehicle(recordings, profile, vehicle):
    listener = IdentityListener()
    frames = listener.listen(recorded_frames(recordings[profile]), SHIPPED)
    heard = listener.identity
    assert choose(heard, SHIPPED).vehicle == vehicle, heard.describe()
    assert heard.heard_s < 10.0  # decided once enough was heard, well inside the window
    assert heard.engine_reference_torque_nm is not None
    # Every frame still goes on to the agent, the ones read to decide included.
    assert sum(1 for _ in frames) == sum(1 for _ in recorded_frames(recordings[profile]))


def test_the_engine_answers_requests_for_its_identification(recordings):
    listener = IdentityListener()
    for frame in recorded_frames(recordings["lmtv"]):
        listener.feed(frame)
    heard = listener.identity
    assert heard.engine == Component("CAT", "C7", "C7L04417", "LMTV0001")
    assert heard.components[0x03].make == "ALSN"  # the transmission answers the cluster's request too
    assert heard.vin == "FUMELMTV000000001"
    assert heard.engine_address == 0x00  # from the claims: the NAME with the engine's function


def _replay(log: Path, tmp_path: Path, *options: str) -> subprocess.CompletedProcess:
    outputs = ("--estimates", str(tmp_path / "e.jsonl"), "--health", str(tmp_path / "h.jsonl"))
    return subprocess.run(
        [sys.executable, "-m", "fume_agent.cli", "replay", str(log), *outputs, "--no-zenoh", *options],
        capture_output=True,
        text=True,
        timeout=300,
    )


def _identity_samples(path: Path) -> list[dict]:
    lines = path.read_text().splitlines()
    return [s for s in map(json.loads, lines) if s["name"] == "vehicle_identity"]


def test_a_class8_recording_is_identified_refused_or_warned_of(recordings, tmp_path):
    log = recordings["class8_tractor"]
    identified = _replay(log, tmp_path, "--quiet")
    assert identified.returncode == 0, identified.stderr
    (sample,) = _identity_samples(tmp_path / "h.jsonl")
    assert sample["value"] == 1.0 and sample["installation"].endswith("class8.toml")

    (tmp_path / "e.jsonl").unlink()
    (tmp_path / "h.jsonl").unlink()
    refused = _replay(log, tmp_path, "--vehicle", "lmtv")
    assert refused.returncode == 2
    (line,) = refused.stderr.strip().splitlines()
    assert line.startswith("fume-agent: error: --vehicle lmtv: not this truck: reference torque 2500 N·m")
    assert not (tmp_path / "e.jsonl").exists() and not (tmp_path / "h.jsonl").exists()

    warned = _replay(log, tmp_path, "--vehicle", "lmtv", "--identity-mismatch", "warn", "--quiet")
    assert warned.returncode == 0, warned.stderr
    (sample,) = _identity_samples(tmp_path / "h.jsonl")
    assert sample["value"] == -1.0 and sample["status"] == "mismatch"
    assert "reference torque 2500" in sample["reasons"][0]


def test_a_bus_that_says_nothing_is_refused_without_a_vehicle_and_unconfirmed_with_one(tmp_path):
    log = tmp_path / "quiet.asc"
    with can.Logger(str(log)) as logger:
        for k in range(200):
            logger.on_message_received(
                can.Message(timestamp=k * 0.01, arbitration_id=0x18FEF100, data=bytes(8), is_extended_id=True)
            )
    unnamed = _replay(log, tmp_path)
    assert unnamed.returncode == 2
    assert unnamed.stderr.strip().splitlines() == [
        "fume-agent: error: --vehicle: heard nothing that identifies the truck in 2 s of bus (no component "
        "identification, no EC1 reference torque): give --vehicle or --installation"
    ]
    named = _replay(log, tmp_path, "--vehicle", "mrap", "--quiet")
    assert named.returncode == 0, named.stderr
    (sample,) = _identity_samples(tmp_path / "h.jsonl")
    assert sample["value"] == 0.0 and sample["status"] == "unconfirmed"


def _identity(make: str | None = None, model: str = "", torque: float | None = None) -> BusIdentity:
    heard = BusIdentity(first_t=0.0, last_t=WINDOW_S)
    if make is not None:
        heard.components[0x00] = Component(make, model, "1", "1")
    if torque is not None:
        heard.reference_torque_nm[0x00] = torque
    return heard


def test_what_cannot_be_told_apart_is_named():
    # Both military trucks have a Cat C7: make and model alone fit both.
    with pytest.raises(InputError, match=r"fits lmtv, mrap: cannot tell them apart; give --vehicle"):
        choose(_identity("CAT", "C7"), SHIPPED)
    assert choose(_identity("CAT", "C7", 1424.0), SHIPPED).vehicle == "mrap"
    with pytest.raises(InputError, match=r"matches no shipped installation"):
        choose(_identity("CAT", "C7", 1900.0), SHIPPED)


def test_each_disagreement_is_a_mismatch():
    lmtv = load_installation("lmtv")
    assert check(_identity("CAT", "C7 ACERT", 1108.0), lmtv).status == "match"
    wrong_make = check(_identity("CMMNS", "C7", 1108.0), lmtv)
    assert wrong_make.status == "mismatch" and "engine make 'CMMNS'" in wrong_make.reasons[0]
    assert check(_identity("CAT", "3116", 1108.0), lmtv).status == "mismatch"
    assert check(_identity(torque=1250.0), lmtv).status == "mismatch"
    assert check(_identity(), lmtv).status == "unconfirmed"


def test_a_single_frame_identification_from_any_sender_is_read():
    listener = IdentityListener()
    claim = (0x1F003 | (3 << 40) | (1 << 60)).to_bytes(8, "little")  # a transmission's NAME
    frames = [can.Message(timestamp=0.0, arbitration_id=frame_id(0xEE00, 0x03, 6), data=claim)]
    frames.append(can.Message(timestamp=0.1, arbitration_id=frame_id(65259, 0x03, 6), data=b"ALSN*A*"))
    for k, tf in enumerate(bam_frames(65259, b"CMMNS*X15*123*T1*", 0x00, 6)):
        frames.append(can.Message(timestamp=0.2 + 0.05 * k, arbitration_id=tf.arbitration_id, data=tf.data))
    for frame in frames:
        listener.feed(frame)
    heard = listener.identity
    assert heard.components[0x03] == Component("ALSN", "A", "", "")
    assert heard.engine == Component("CMMNS", "X15", "123", "T1")  # no claim from 0x00: the preferred address
