"""Hostile traffic on a real emulator's bus, through the real agent: spoofed groups, a node taking a
claimed address, broken frames and transport abuse change no estimate, are counted and reported; a
burst at full bus load on a live bus is read frame for frame."""

from __future__ import annotations

import random
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import can

from fume_agent.bus_input import recorded_frames
from fume_hil.bus import open_bus
from fume_hil.j1939 import frame_id
from fume_hil.j1939.transport import CM_ABORT, CM_RTS, bam_frames
from fume_hil.streams import read_jsonl
from tools.processes import record_afap, running, stop, wait_for_output

CCVS1_STOPPED = bytes([0xFF, 0x00, 0x00, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF])  # 0 km/h
EEC1_IDLE = bytes([0xFF, 0x7D, 0x7D, 0x00, 0x00, 0xFF, 0xFF, 0xFF])  # 0 % torque, 0 rpm
VDC2_STEEP = bytes([0xFF] * 7 + [0xFA])  # the largest longitudinal acceleration VDC2 carries


def _hostile(t: float, rng: random.Random) -> list[can.Message]:
    """A tenth of a second of an attacker and a broken node beside the trucks' ECUs."""

    def message(arbitration_id: int, data: bytes, dt: float = 0.0, **flags: bool) -> can.Message:
        flags.setdefault("is_extended_id", True)
        return can.Message(timestamp=t + dt, arbitration_id=arbitration_id, data=data, **flags)

    frames = [
        message(0x18FEF12A, CCVS1_STOPPED, 0.001),  # CCVS1 from a node that is not the engine
        message(0x0CF0042B, EEC1_IDLE, 0.002),
        message(0x18F0094C, VDC2_STEEP, 0.003),
        message(0x0CF00400, EEC1_IDLE[:5], 0.004),  # the engine's EEC1 cut short
        message(0x0CF00400 | 1 << 25, EEC1_IDLE, 0.005),  # reserved data page
        message(0x123, bytes(8), 0.006, is_extended_id=False),
        message(0x18FEF100, b"", 0.007, is_remote_frame=True),
        message(0, b"", 0.008, is_error_frame=True),
        message(frame_id(0xEB00, 0x30, 7), bytes([rng.randint(0, 9)]) + rng.randbytes(7), 0.009),
    ]
    tick = round(t * 10)
    if tick % 10 == 0:  # once a second: transport abuse and a second ECU-shaped claimant
        announce = bam_frames(0xFEE3, bytes(40), 0x31)[0].data
        frames += [
            message(frame_id(0xEC00, 0x31, 7), announce, 0.011),  # a BAM never followed by data
            message(frame_id(0xEC00, 0x32, 7), bytes([0x20, 0xFF, 0xFF, 0xFF, 0xFF, 0xE3, 0xFE, 0]), 0.012),
            message(
                frame_id(0xEC00, 0x33, 7, 0x00), bytes([CM_RTS, 0xF9, 6, 0xFF, 0xFF, 0xE3, 0xFE, 0]), 0.013
            ),
            message(frame_id(0xEC00, 0x34, 7), bytes([CM_ABORT, 3, 0xFF, 0xFF, 0xFF, 0xE3, 0xFE, 0]), 0.014),
            message(frame_id(0xEE00, 0x90, 6), rng.randbytes(8), 0.015),  # claims a spare address, again
        ]
        # EC1 by BAM from an impostor: a reference torque twice the engine's would double every force.
        frames += [
            message(f.arbitration_id, f.data, 0.02 + f.delay_s)
            for f in bam_frames(0xFEE3, bytes([0xFF] * 19 + [0x50, 0x11] + [0xFF] * 19), 0x2A)
        ]
    return frames


GARBAGE_DATAGRAMS = 5


def _send_garbage(spec: str, count: int) -> None:
    """Datagrams on the bus's multicast group that python-can cannot unpack into a frame."""
    _, group, port = spec.split(":")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
        for k in range(count):
            sock.sendto(b"\xc1 not a packed frame " + bytes([k]), (group, int(port)))


def _write(path: Path, messages: list[can.Message]) -> None:
    with can.BLFWriter(str(path)) as writer:
        for message in messages:
            writer.on_message_received(message)


def _interleave(recorded: Path, clean: Path, hostile: Path) -> int:
    """The recording rewritten as it is (so both logs share the writer's timestamp rounding), and with
    hostile traffic among its frames; returns how many frames were added."""
    rng = random.Random(8)
    frames = list(recorded_frames(recorded))
    # The attacker joins a running bus: by 6 s every ECU has sent each group at least once (EC1 is the
    # slowest, every 5 s), and the decoder knows each group's sender from then on.
    start, end = frames[0].timestamp + 6.0, frames[-1].timestamp
    extra = [m for k in range(int((end - start) * 10)) for m in _hostile(start + k / 10, rng)]
    _write(clean, frames)
    _write(hostile, sorted(frames + extra, key=lambda m: m.timestamp))  # stable: real frames first on ties
    return len(extra)


def _replay(log: Path, estimates: Path, *extra: str) -> str:
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "fume_agent.cli",
            "replay",
            str(log),
            "--estimates",
            str(estimates),
            "--no-zenoh",
            *extra,
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    return done.stderr


def _figure(summary: str, name: str) -> int:
    return int(re.search(rf"\b{name}[ =](\d+)", summary).group(1))


def test_spoofs_and_broken_frames_change_no_estimate_and_are_reported(tmp_path):
    recorded, clean, hostile = tmp_path / "run.blf", tmp_path / "clean.blf", tmp_path / "hostile.blf"
    record_afap(recorded, "--cycle", "hhddt_transient", "--duration", "120", "--seed", "3")
    injected = _interleave(recorded, clean, hostile)
    clean_summary = _replay(clean, tmp_path / "clean.jsonl")
    summary = _replay(hostile, tmp_path / "hostile.jsonl", "--health", str(tmp_path / "health.jsonl"))
    print(summary)

    def stream(path: Path) -> list[tuple]:
        return [(s.name, s.value, s.t_sim, s.seq, s.extra.get("ci95")) for s in read_jsonl(path)]

    expected = stream(tmp_path / "clean.jsonl")
    assert any(name == "mass_kg" for name, *_ in expected)
    assert stream(tmp_path / "hostile.jsonl") == expected  # not one estimate moved
    assert _figure(summary, "frames") == _figure(clean_summary, "frames") + injected
    assert _figure(summary, "decoded") == _figure(clean_summary, "decoded")
    for counter in ("spoofed_CCVS1_from_0x2a", "spoofed_EEC1_from_0x2b", "spoofed_VDC2_from_0x4c"):
        assert _figure(summary, counter) >= 1100, counter  # ten a second for 114 s
    for counter in ("spoofed_EC1_from_0x2a", "contested_0x90", "reserved_edp_bit", "error_frames"):
        assert _figure(summary, counter) >= 1, counter
    assert _figure(summary, "suspicious") > 3 * 1100 and _figure(summary, "malformed") > 4 * 1100
    # Flagged as it happens, too: a health sample per second per reason, counting the frames refused.
    flags = [s for s in read_jsonl(tmp_path / "health.jsonl") if s.name == "suspicious_traffic"]
    ccvs1 = [s for s in flags if s.extra["reason"] == "spoofed_CCVS1_from_0x2a"]
    assert len(ccvs1) >= 110 and ccvs1[-1].value <= _figure(summary, "spoofed_CCVS1_from_0x2a")
    assert [s.value for s in ccvs1] == sorted(s.value for s in ccvs1) and ccvs1[0].t_sim >= 6.0
    assert {s.extra["reason"] for s in flags} >= {"spoofed_EC1_from_0x2a", "contested_0x90"}


def test_a_burst_at_full_bus_load_reaches_the_live_agent_frame_for_frame(bench, tmp_path):
    # 250 kbit/s carries about 1,900 extended 8-byte frames a second; two seconds of them, a quarter
    # broken or spoofed, in bursts of 190 every 0.1 s.
    rng = random.Random(5)
    burst = []
    for k in range(3800):
        good = can.Message(
            arbitration_id=0x18FEF100, data=bytes([0xFF, 0, k % 200, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF])
        )
        burst.append(_hostile(k / 1900, rng)[k % 9] if k % 4 == 3 else good)
    args = ["run", "--bus", bench.bus, "--no-zenoh"]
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
    # The engine was heard first sending CCVS1 and EEC1 (a cut-short one), so those from 0x2A and 0x2B
    # are spoofs; VDC2 was first heard from the hostile 0x4C, which then owns it (first sender wins).
    ids = [m.arbitration_id for m in burst if not m.is_remote_frame and m.dlc == 8 and m.is_extended_id]
    assert _figure(summary, "decoded") == ids.count(0x18FEF100) + ids.count(0x18F0094C)
    assert _figure(summary, "spoofed_CCVS1_from_0x2a") == ids.count(0x18FEF12A)
    assert _figure(summary, "spoofed_EEC1_from_0x2b") == ids.count(0x0CF0042B)
