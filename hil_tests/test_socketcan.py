"""On a real SocketCAN ``vcan0``: the emulator and the agent as two processes, with the Linux kernel's own
J1939 stack as a peer nobody here wrote, and candump logging the wire.

The run happens once per module (:mod:`tools.socketcan_bench`): on this kernel's vcan where it has one,
else in Debian's kernel under QEMU (:mod:`tools.vcan_vm`); without either the tests skip and say why.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import can
import pytest

from bus_profiles import load_bus_profile
from fume_hil.j1939.dm1 import decode_dm1
from fume_hil.j1939.ids import PGN_ADDRESS_CLAIMED, PGN_DM1, PGN_TP_CM, PGN_TP_DT, split_id
from fume_hil.j1939.name import Name
from fume_hil.j1939.transport import BamReceiver
from fume_hil.streams import read_jsonl
from hil_tests.test_live_run import assert_live_estimates_meet_floors
from tools import socketcan_bench, vcan_vm
from tools.ideal_world import IDEAL, agent_installation_args
from tools.processes import prior_mass_args
from tools.scoring import by_name, score

pytestmark = pytest.mark.socketcan

CYCLE_S = 90.0
PGN_EC1 = 0xFEE3
EC1_PERIOD_S = 5.0
ENGINE = 0x00
OIL_PRESSURE_DTCS = {(100, 18), (100, 1)}  # SPN 100 below normal: moderately severe, most severe
PACE_P50_MS = 20.0  # the emulator's schedule lateness that still counts as real time
PACE_P99_MS = 500.0
# The kernel ties a NAME to an address once the claim has stood uncontested a while, and a message
# reassembled from a BAM that began before then carries none: EC1's BAM takes up to about a second.
NAME_SETTLE_S = 1.5

Message = tuple[int, int, bytes]  # (PGN, source address, data) as one J1939 message


@dataclass(frozen=True)
class VcanRun:
    out: Path
    where: str  # "native" or "vm"
    elapsed_s: float

    def status(self, program: str) -> int:
        return int((self.out / f"{program}.status").read_text())

    def summary(self) -> dict:
        return json.loads((self.out / "emulator.json").read_text())

    def kernel_messages(self) -> list[dict]:
        """What the kernel's J1939 stack delivered to its promiscuous socket, in order."""
        lines = (self.out / "j1939.jsonl").read_text().splitlines()
        return [json.loads(line) for line in lines]

    def wire(self) -> list[can.Message]:
        """Every frame candump logged on vcan0."""
        return list(can.LogReader(str(self.out / "candump.log")))


@pytest.fixture(scope="module")
def vcan_run(tmp_path_factory: pytest.TempPathFactory) -> VcanRun:
    reason = vcan_vm.unavailable_reason()
    if reason is not None:
        pytest.skip(reason)
    subprocess.run([sys.executable, "-m", "emulator.cli", "build-fmu"], check=True, capture_output=True)
    out = tmp_path_factory.mktemp("socketcan")
    started = time.monotonic()
    where = socketcan_bench.run(out, socketcan_bench.Workload(CYCLE_S))
    run = VcanRun(out, where, time.monotonic() - started)
    print(f"socketcan run ({where}): {run.elapsed_s:.0f} s wall for {CYCLE_S:.0f} s of cycle")
    return run


def messages_on_the_wire(frames: list[can.Message]) -> list[Message]:
    """The J1939 messages the frames carry: single frames as they are, BAM sessions reassembled (by the
    project's own transport code), the transport frames themselves left out as a J1939 stack consumes them.

    What the emulator meant to send, whatever the timing: on a host too loaded for CPU emulation its BAM
    packets can leave more than T1 (750 ms) apart, which a receiver is entitled to drop and the kernel's
    stack (here) did not; so the reassembly here is given one instant for every frame."""
    receiver, messages = BamReceiver(), []
    for frame in frames:
        fid = split_id(frame.arbitration_id)
        data = bytes(frame.data)
        if fid.pgn == PGN_TP_CM:
            receiver.on_cm(fid.source, fid.destination, data, 0.0)
        elif fid.pgn == PGN_TP_DT:
            done = receiver.on_dt(fid.source, data, 0.0)
            if done is not None:
                messages.append((done.pgn, done.source, done.data))
        else:
            messages.append((fid.pgn, fid.source, data))
    return messages


def as_messages(kernel: list[dict]) -> list[Message]:
    return [(row["pgn"], row["source"], bytes.fromhex(row["data"])) for row in kernel]


def skip_unless_real_time(summary: dict) -> None:
    """Accuracy presumes a real-time bus: frames stamped as the plant ran. When a host too loaded for CPU
    emulation made the emulator fall behind its deadlines, frames went out stretched in time, so the
    accuracy floors would judge the host, not the agent; say so instead."""
    late_p50, late_p99 = summary["lateness_p50_ms"], summary["lateness_p99_ms"]
    if late_p50 > PACE_P50_MS or late_p99 > PACE_P99_MS:
        pytest.skip(
            f"the emulator fell behind real time (lateness p50 {late_p50:.0f} ms, p99 {late_p99:.0f} ms; "
            f"{summary['wall_time_s']:.0f} s for {summary['sim_time_s']:.0f} s): host too loaded"
        )


def test_programs_ran_on_socketcan(vcan_run: VcanRun) -> None:
    for program in ("emulator", "agent", "candump", "peer"):
        assert vcan_run.status(program) == 0, (vcan_run.out / f"{program}.log").read_text()[-2000:]
    summary = vcan_run.summary()
    print(json.dumps(summary))
    assert summary["sim_time_s"] == pytest.approx(CYCLE_S)
    assert summary["send_errors"] == 0
    assert len(vcan_run.wire()) == summary["frames"], "candump saw every frame the emulator sent"
    agent_log = (vcan_run.out / "agent.log").read_text()
    agent_frames = int(re.search(r"^frames (\d+),", agent_log, re.M)[1])
    assert agent_frames == summary["frames"], "the agent read every frame"
    # The interface's own drop counters were read, and they agree.
    assert "bus: the kernel dropped 0 frames before the agent read them" in agent_log


def test_agent_on_socketcan_meets_accuracy_floors(vcan_run: VcanRun) -> None:
    skip_unless_real_time(vcan_run.summary())
    truth = by_name(read_jsonl(vcan_run.out / "truth.jsonl"))
    estimates = by_name(read_jsonl(vcan_run.out / "estimates.jsonl"))
    print((vcan_run.out / "agent.log").read_text())
    assert_live_estimates_meet_floors(truth, estimates, CYCLE_S)


def test_kernel_j1939_stack_received_what_the_emulator_sent(vcan_run: VcanRun) -> None:
    wire = vcan_run.wire()
    sent = messages_on_the_wire(wire)
    received = as_messages(vcan_run.kernel_messages())
    transport = sum(split_id(frame.arbitration_id).pgn in (PGN_TP_CM, PGN_TP_DT) for frame in wire)
    long_ones = Counter(pgn for pgn, _, data in received if len(data) > 8)
    print(
        f"{len(wire)} frames on vcan0 ({transport} of them transport protocol) carried {len(sent)} J1939 "
        f"messages; the kernel's stack delivered {len(received)}, reassembled: "
        + ", ".join(f"PGN {pgn:#06x} x{count}" for pgn, count in sorted(long_ones.items()))
    )
    assert Counter(received) == Counter(sent)

    ec1 = [data for pgn, source, data in received if (pgn, source) == (PGN_EC1, ENGINE)]
    assert ec1 == [data for pgn, source, data in sent if (pgn, source) == (PGN_EC1, ENGINE)]
    assert len(ec1) >= CYCLE_S / EC1_PERIOD_S - 1
    assert all(len(data) == 40 for data in ec1), "EC1 reassembled from its BAM by the kernel"

    dm1 = [data for pgn, source, data in received if (pgn, source) == (PGN_DM1, ENGINE) and len(data) > 8]
    assert dm1, "the engine's two-DTC DM1 (by BAM) reached the kernel's stack"
    assert dm1 == [d for pgn, source, d in sent if (pgn, source) == (PGN_DM1, ENGINE) and len(d) > 8]
    _, dtcs = decode_dm1(dm1[-1])
    assert {(dtc.spn, dtc.fmi) for dtc in dtcs} == OIL_PRESSURE_DTCS


def test_kernel_saw_every_address_claim(vcan_run: VcanRun) -> None:
    profile = load_bus_profile(str(vcan_run.out / "lmtv_reduced.toml"))
    kernel = vcan_run.kernel_messages()
    claims = {row["source"]: row for row in kernel if row["pgn"] == PGN_ADDRESS_CLAIMED}
    assert set(claims) == {ecu.address for ecu in profile.ecus.values()}
    for ecu in profile.ecus.values():
        claim = claims[ecu.address]
        name = Name.from_bytes(bytes.fromhex(claim["data"]))
        assert (name.function, name.identity_number) == (ecu.function, ecu.identity), ecu.name
        # The kernel's own address table agrees: later messages from that address carry the claimed NAME.
        later = [
            row for row in kernel if row["source"] == ecu.address and row["t"] > claim["t"] + NAME_SETTLE_S
        ]
        assert later, ecu.name
        assert {row["source_name"] for row in later} == {name.value}, ecu.name


def test_candump_log_decodes_through_the_agent(vcan_run: VcanRun, tmp_path: Path) -> None:
    replayed = tmp_path / "replayed.jsonl"
    log = vcan_run.out / "candump.log"
    agent = [sys.executable, "-m", "fume_agent.cli", "replay", str(log), "--estimates", str(replayed)]
    agent += agent_installation_args("lmtv", IDEAL, vcan_run.out)  # as the live agent had it
    agent += prior_mass_args("lmtv", socketcan_bench.Workload(CYCLE_S).payload_kg)
    done = subprocess.run([*agent, "--no-zenoh"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    print(done.stderr)
    assert int(re.search(r"^frames (\d+),", done.stdout + done.stderr, re.M)[1]) == len(vcan_run.wire())
    # candump and the live agent had the kernel's receive time of each frame, so the estimates agree (up
    # to where the live agent's smoothing windows fell): at the end, and at the last instant both estimated.
    live = by_name(read_jsonl(vcan_run.out / "estimates.jsonl"))
    offline = by_name(read_jsonl(replayed))
    assert offline["mass_kg"][-1].value == pytest.approx(live["mass_kg"][-1].value, rel=0.01)
    for name, tolerance in (("grade", 0.002), ("speed_mps", 0.01)):
        at = {sample.extra["t_ref"]: sample.value for sample in offline[name]}
        both = [(s.extra["t_ref"], s.value) for s in live[name] if s.extra["t_ref"] in at]
        assert both[-1][0] >= live[name][-1].extra["t_ref"] - 5.0, name
        assert at[both[-1][0]] == pytest.approx(both[-1][1], abs=tolerance), name

    skip_unless_real_time(vcan_run.summary())
    truth = by_name(read_jsonl(vcan_run.out / "truth.jsonl"))
    # candump stamps frames with the clock the truth's wall times come from, so they align as live.
    result = score(truth, offline, live=True)
    print(result.describe())
    assert abs(result.final_mass_error_pct) <= 5.0
    assert result.grade_rms_pct <= 1.0
