"""Real recordings through the real agent: clean traffic of every bus profile (several senders of one
group included) gives no security report, and each attack woven into the tractor's traffic is
reported on the security stream with its time, address and NAME, with mass still estimated where the
real engine keeps its address; a burst at full bus load on a live bus is read frame for frame."""

from __future__ import annotations

import random
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest

from fume_agent.bus_input import recorded_frames
from fume_hil.bus import open_bus
from fume_hil.j1939 import frame_id
from fume_hil.j1939.ids import NULL_ADDRESS, PGN_ADDRESS_CLAIMED, PGN_REQUEST
from fume_hil.streams import read_jsonl
from tools.processes import BUS_PROFILE_VEHICLES, record_afap, running, stop, wait_for_output

PROFILES = BUS_PROFILE_VEHICLES
CCVS1_STOPPED = bytes([0xFF, 0x00, 0x00, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF])  # 0 km/h
CLAIM_ID = frame_id(PGN_ADDRESS_CLAIMED, 0x00, 6)
TAKEOVER_T, INTERLEAVE_T, TSC1_T, REQUESTS_T = 40.0, 50.0, 70.0, 80.0


def _message(t: float, arbitration_id: int, data: bytes, **flags: bool) -> can.Message:
    flags.setdefault("is_extended_id", True)
    return can.Message(timestamp=t, arbitration_id=arbitration_id, data=data, **flags)


def _write(path: Path, messages: list[can.Message]) -> None:
    with can.BLFWriter(str(path)) as writer:
        for message in messages:
            writer.on_message_received(message)


def _replay(log: Path, tmp_path: Path, vehicle: str) -> tuple[str, list, list]:
    estimates, security = tmp_path / f"{log.stem}.estimates.jsonl", tmp_path / f"{log.stem}.security.jsonl"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "fume_agent.cli",
            "replay",
            str(log),
            "--vehicle",
            vehicle,
            "--estimates",
            str(estimates),
            "--security",
            str(security),
            "--no-zenoh",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    return done.stderr, list(read_jsonl(estimates)), list(read_jsonl(security))


def _figure(summary: str, name: str) -> int:
    return int(re.search(rf"\b{name}[ =](\d+)", summary).group(1))


@pytest.mark.parametrize("profile", sorted(PROFILES))
def test_clean_traffic_of_every_bus_profile_is_not_suspicious(profile, tmp_path):
    log = tmp_path / f"{profile}.blf"
    record_afap(
        log, "--vehicle", PROFILES[profile], "--bus-profile", profile, "--cycle", "hhddt_transient",
        "--duration", "90", "--seed", "6", realism="typical",
    )  # fmt: skip
    summary, estimates, security = _replay(log, tmp_path, PROFILES[profile])
    print(summary)
    assert security == [] and _figure(summary, "suspicious") == 0
    assert "security: nothing suspicious" in summary
    assert "frames missing by schedule 0 " in summary  # every group kept its schedule
    assert any(e.name == "mass_kg" for e in estimates)


@pytest.fixture(scope="module")
def tractor(tmp_path_factory) -> tuple[list[can.Message], int]:
    """120 s of the tractor's bus (typical realism), its frames and the engine's NAME."""
    log = tmp_path_factory.mktemp("tractor") / "clean.blf"
    cycle = ("--cycle", "vecto_regional", "--duration", "120")
    record_afap(log, "--vehicle", "class8", *cycle, realism="typical")
    frames = list(recorded_frames(log))
    engine = next(f for f in frames if f.arbitration_id == 0x18EEFF00)
    return frames, int.from_bytes(engine.data, "little")


def test_each_attack_is_reported_with_its_address_and_name_and_mass_is_still_estimated(tractor, tmp_path):
    frames, engine = tractor
    start = frames[0].timestamp
    rival = engine + 1  # a lower-priority NAME: the engine defends its address and keeps sending
    extra = [
        _message(start + 30.0, CLAIM_ID, rival.to_bytes(8, "little")),
        _message(start + 30.001, CLAIM_ID, engine.to_bytes(8, "little")),
    ]
    # A second CCVS1 stream at the engine's address, 7 ms after each of the engine's, for 10 s.
    extra += [
        _message(f.timestamp + 0.007, 0x18FEF100, CCVS1_STOPPED)
        for f in frames
        if f.arbitration_id & 0x03FFFFFF == 0x00FEF100 and 0 <= f.timestamp - start - INTERLEAVE_T < 10
    ]
    # TSC1 to the engine from 0x2A (no claim, no preferred function that commands engines), 2 s at 10 ms.
    extra += [_message(start + TSC1_T + k * 0.01, frame_id(0, 0x2A, 3, 0x00), bytes(8)) for k in range(200)]
    # 30 Requests in 0.3 s from a tool at 0xF9.
    extra += [
        _message(start + REQUESTS_T + k * 0.01, frame_id(PGN_REQUEST, 0xF9, 6), bytes([0xE3, 0xFE, 0]))
        for k in range(30)
    ]
    hostile = tmp_path / "hostile.blf"
    _write(hostile, sorted(frames + extra, key=lambda m: m.timestamp))
    summary, estimates, security = _replay(hostile, tmp_path, "class8")
    print(summary)
    reports = {(s.name, s.extra["address"]): s for s in security}
    assert len(security) == 4 and _figure(summary, "suspicious") == 4, [s.name for s in security]
    contested = reports["address_contested", "0x00"]
    assert contested.t_sim == pytest.approx(start + 30.0, abs=1e-3)
    assert contested.extra["names"] == [f"0x{engine:016x}", f"0x{rival:016x}"]
    interleaved = reports["interleaved_stream", "0x00"]
    assert interleaved.extra["group"] == "CCVS1" and interleaved.extra["names"] == [f"0x{engine:016x}"]
    assert start + INTERLEAVE_T < interleaved.t_sim <= start + INTERLEAVE_T + 15
    tsc1 = reports["foreign_tsc1", "0x2a"]
    assert tsc1.t_sim == pytest.approx(start + TSC1_T, abs=1e-3) and tsc1.extra["destination"] == "0x00"
    assert start + REQUESTS_T < reports["request_burst", "0xf9"].t_sim < start + REQUESTS_T + 0.3
    # The engine kept its address: mass is estimated to the end.
    masses = [e for e in estimates if e.name == "mass_kg"]
    assert masses and masses[-1].t_sim > start + 110


def test_a_takeover_names_who_took_the_engines_address_and_what_was_lost(tractor, tmp_path):
    frames, engine = tractor
    start = frames[0].timestamp
    at = start + TAKEOVER_T
    # As the emulator's engine does (fume_hil.j1939.claim): a claim with a lower NAME wins, the engine
    # answers with Cannot Claim from the null address and sends nothing more.
    kept = [f for f in frames if f.timestamp < at or f.arbitration_id & 0xFF != 0x00]
    attack = [
        _message(at, CLAIM_ID, bytes(8)),
        _message(at + 0.001, frame_id(PGN_ADDRESS_CLAIMED, NULL_ADDRESS, 6), engine.to_bytes(8, "little")),
    ]
    hostile = tmp_path / "takeover.blf"
    _write(hostile, sorted(kept + attack, key=lambda m: m.timestamp))
    summary, _, security = _replay(hostile, tmp_path, "class8")
    print(summary)
    assert [s.name for s in security] == ["address_contested", "address_takeover"]
    takeover = security[1]
    assert takeover.extra["address"] == "0x00" and takeover.t_sim == pytest.approx(at + 0.001, abs=1e-3)
    assert takeover.extra["taken_by"] == f"0x{0:016x}" and takeover.extra["gave_up"] == f"0x{engine:016x}"
    assert {"EEC1", "EEC2", "EEC3", "CCVS1", "LFE1"} <= set(takeover.extra["lost_groups"])
    assert "address_takeover" in summary


GARBAGE_DATAGRAMS = 5


def _send_garbage(spec: str, count: int) -> None:
    """Datagrams on the bus's multicast group that python-can cannot unpack into a frame."""
    _, group, port = spec.split(":")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
        for k in range(count):
            sock.sendto(b"\xc1 not a packed frame " + bytes([k]), (group, int(port)))


def test_a_burst_at_full_bus_load_reaches_the_live_agent_frame_for_frame(bench, tmp_path):
    # 250 kbit/s carries about 1,900 extended 8-byte frames a second; two seconds of them, a quarter
    # broken, in bursts of 190 every 0.1 s.
    rng = random.Random(5)
    burst = []
    for k in range(3800):
        good = _message(0.0, 0x18FEF100, bytes([0xFF, 0, k % 200, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF]))
        broken = rng.choice(
            [
                _message(0.0, 0x0CF00400 | 1 << 25, bytes(8)),  # reserved data page
                _message(0.0, 0x123, bytes(8), is_extended_id=False),
                _message(0.0, 0x18FEF100, b"", is_remote_frame=True),
                _message(0.0, frame_id(0xEB00, 0x30, 7), rng.randbytes(8)),  # transport data, no session
            ]
        )
        burst.append(broken if k % 4 == 3 else good)
    args = ["run", "--bus", bench.bus, "--vehicle", "lmtv", "--no-zenoh"]
    with running("fume_agent.cli", args, log=tmp_path / "agent.log") as agent:
        wait_for_output(tmp_path / "agent.log", "listening on")
        bus = open_bus(bench.bus)
        try:
            started = time.perf_counter()
            for k in range(0, len(burst), 190):
                for message in burst[k : k + 190]:
                    bus.send(message)
                time.sleep(max(0.0, started + (k + 190) / 1900 - time.perf_counter()))
            _send_garbage(bench.bus, GARBAGE_DATAGRAMS)  # crashed the agent once: no packed frame
        finally:
            bus.shutdown()
        time.sleep(1.0)  # what is in flight is read before the agent is told to stop
        assert stop(agent) == 0
    summary = (tmp_path / "agent.log").read_text()
    print(summary)
    assert _figure(summary, "frames") == len(burst)
    assert f"bus: {GARBAGE_DATAGRAMS} messages were no CAN frame (skipped)" in summary
    good = sum(1 for m in burst if m.arbitration_id == 0x18FEF100 and not m.is_remote_frame)
    assert _figure(summary, "decoded") == good
    assert _figure(summary, "malformed") == len(burst) - good
