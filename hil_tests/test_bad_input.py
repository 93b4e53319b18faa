"""The bad-input catalogue: every kind of file the programs read, broken in every way we could think of.

Each case runs a real command line (in this process, through the same ``main`` the console scripts
call; three of them also as real processes) on a real broken file, with every output option pointed
into an empty folder. Each must end with exit status 2 and exactly one line on stderr that names the
file (or option), the field or line, and what is wrong, and leave no output behind, not even a
temporary one.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import subprocess
import sys
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import can
import pytest

import emulator.cli
import fume_agent.cli
import tools.cli
from emulator.plant.builtin.build import build_fmu
from fume_hil.errors import MAX_TEXT_BYTES
from hil_tests.catalogue_page import PAGE, as_catalogued, catalogue

PROGRAMS: dict[str, Callable[[list[str]], int]] = {
    "fume-emulator": emulator.cli.main,
    "fume-agent": fume_agent.cli.main,
    "fume": tools.cli.main,
}
CYCLE_HEADER = "time_s,speed_mps,grade\n"


def _shipped(package: str, name: str) -> str:
    return resources.files(package).joinpath(name).read_text(encoding="utf-8")


def _set(toml: str, key: str, value: str) -> str:
    """The TOML text with the first ``key = ...`` line's value replaced."""
    changed, count = re.subn(rf"(?m)^({re.escape(key)}\s*=\s*)[^#\n]*", rf"\g<1>{value}", toml, count=1)
    assert count == 1, key
    return changed


def _touch(path: Path) -> Path:
    path.touch()
    return path


def _blf(path: Path, frames: int = 400) -> None:
    """A real BLF log, written by python-can, of CCVS1 frames."""
    with can.BLFWriter(str(path)) as writer:
        for k in range(frames):
            writer.on_message_received(
                can.Message(timestamp=k * 0.1, arbitration_id=0x18FEF100, data=bytes(8), is_extended_id=True)
            )


def _truncated_blf(path: Path) -> None:
    full = path.with_name("full.blf")
    _blf(full, frames=6_000)  # three log containers, so the cut falls inside the data
    data = full.read_bytes()
    full.unlink()
    path.write_bytes(data[: len(data) // 2])


def _cut_text_log(path: Path) -> None:
    """A real text log (python-can's writer for the suffix), cut in the middle of a line."""
    full = path.with_name(f"full{path.suffix}")
    with can.Logger(str(full)) as writer:
        for k in range(400):
            writer.on_message_received(
                can.Message(timestamp=k * 0.1, arbitration_id=0x18FEF100, data=bytes(8), is_extended_id=True)
            )
    text = full.read_text()
    full.unlink()
    cut = text.index("\n", len(text) // 2) - 5  # within a frame's data bytes: the line still parses
    path.write_text(text[:cut])


def _clock_reset(path: Path) -> None:
    """A real BLF log whose clock is set back an hour half-way (its second half was silently missing;
    BLF counts ticks from the first frame, so the reset reads as a step back to the start)."""
    with can.BLFWriter(str(path)) as writer:
        for k in range(400):
            t = 3600.0 + k * 0.1 - (3600.0 if k >= 200 else 0.0)
            writer.on_message_received(
                can.Message(timestamp=t, arbitration_id=0x18FEF100, data=bytes(8), is_extended_id=True)
            )


def _recording_with_truth(truth: bytes) -> Callable[[Path], None]:
    def make(folder: Path) -> None:
        folder.mkdir()
        _blf(folder / "bus.blf")
        (folder / "truth.jsonl").write_bytes(truth)

    return make


def _truncated_fmu(path: Path) -> None:
    data = build_fmu().read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _fmu_without_description(path: Path) -> None:
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("binaries/readme.txt", "no modelDescription.xml here")


@dataclass(frozen=True)
class Case:
    id: str
    program: str
    args: tuple[str, ...]  # {in} is the broken input's path, {out} the output folder
    content: str | bytes | Callable[[Path], None] | None  # None: the input does not exist
    expect: tuple[str, ...]  # what the one line must mention (besides the input's path)
    name: str = "input"
    names_file: bool = True  # False: the broken input is an option's value, which ``expect`` names


EMULATOR_OUTPUTS = (
    "--afap",
    "--record",
    "{out}/run.blf",
    "--truth",
    "{out}/truth.jsonl",
    "--summary-json",
    "{out}/summary.json",
    "--rerun-save",
    "{out}/run.rrd",
    "--no-zenoh",
    "--quiet",
)
AGENT_OUTPUTS = (
    "--estimates",
    "{out}/e.jsonl",
    "--advice",
    "{out}/a.jsonl",
    "--health",
    "{out}/h.jsonl",
    "--rerun-save",
    "{out}/agent.rrd",
    "--no-zenoh",
    "--quiet",
)


def emulator_case(id: str, option: str, name: str, content, *expect: str) -> Case:
    return Case(id, "fume-emulator", ("run", option, "{in}", *EMULATOR_OUTPUTS), content, expect, name)


def cycle(id: str, content, *expect: str) -> Case:
    return emulator_case(f"cycle-{id}", "--cycle", "cycle.csv", content, *expect)


VEHICLE = _shipped("emulator.vehicles", "lmtv.toml")
BUS = _shipped("bus_profiles", "lmtv.toml")
RAW_GROUPS = BUS.count("[[raw]]")  # a [[raw]] appended to the shipped profile's comes after them
SUITE = '[suite]\nname = "s"\n[criteria]\nlost_frames = 0\n[[cases]]\nvehicle = "lmtv"\ncycle = "epa_55mph"\n'
SCENARIO_EVENT = '[[events]]\nkind = "payload_change"\nat_s = 10\npayload_kg = 100\n'
MAPPING_PATH = Path(__file__).parents[1] / "emulator/tests/thirdparty/point_mass_truck.toml"


def vehicle(id: str, content, *expect: str) -> Case:
    return emulator_case(f"vehicle-{id}", "--vehicle", "truck.toml", content, *expect)


def bus_profile(id: str, content, *expect: str) -> Case:
    return emulator_case(f"bus-profile-{id}", "--bus-profile", "bus.toml", content, *expect)


def scenario(id: str, content, *expect: str) -> Case:
    return emulator_case(f"scenario-{id}", "--scenario", "faults.toml", content, *expect)


def suite(id: str, content, *expect: str) -> Case:
    return Case(
        f"suite-{id}", "fume", ("accept", "{in}", "--out", "{out}/acc"), content, expect, "suite.toml"
    )


def fmu(id: str, content, *expect: str) -> Case:
    return Case(
        f"fmu-{id}",
        "fume-emulator",
        ("run", "--plant", "fmu:{in}", *EMULATOR_OUTPUTS),
        content,
        expect,
        "x.fmu",
    )


def mapping(id: str, content, *expect: str) -> Case:
    args = ("run", "--plant", "mapping:{in}", *EMULATOR_OUTPUTS)
    return Case(f"mapping-{id}", "fume-emulator", args, content, expect, "mapping.toml")


def recording(id: str, name: str, content, *expect: str) -> Case:
    # The truck named: these recordings carry nothing that identifies it (fume_agent/identify.py).
    args = ("replay", "{in}", "--vehicle", "lmtv", *AGENT_OUTPUTS)
    return Case(f"recording-{id}", "fume-agent", args, content, expect, name)


def tvr_csv(id: str, content, *expect: str) -> Case:
    args = ("tvr", "{in}", "--column", "v", "--out", "{out}/smoothed.csv")
    return Case(f"tvr-csv-{id}", "fume", args, content, expect, "signal.csv")


def bus_spec(id: str, spec: str, *expect: str) -> Case:
    args = ("run", "--bus", spec, "--duration", "1", *AGENT_OUTPUTS)
    return Case(f"bus-spec-{id}", "fume-agent", args, "", (f"bus spec {spec!r}", *expect), names_file=False)


def option(id: str, program: str, args: tuple[str, ...], *expect: str) -> Case:
    """A numeric option that is no number for its job (issue 21): refused by the parser, before the run."""
    outputs = {"fume-emulator": EMULATOR_OUTPUTS, "fume-agent": AGENT_OUTPUTS}[program]
    return Case(f"option-{id}", program, (*args, *outputs), "", expect, names_file=False)


def agent_option(id: str, *args: str, expect: tuple[str, ...]) -> Case:
    return option(id, "fume-agent", ("replay", "{in}", "--vehicle", "lmtv", *args), *expect)


# The shipped mapping, bound to a file that exists (the loader checks the FMU only for existence).
MAPPING_FMU = re.search(r'(?m)^fmu\s*=\s*"([^"]+)"', MAPPING_PATH.read_text(encoding="utf-8"))
MAPPING = MAPPING_PATH.read_text(encoding="utf-8").replace(MAPPING_FMU.group(1), str(MAPPING_PATH))

NO_SUCH_CAN = "socketcan:fumenone0"
CASES = [
    # What each did before it was refused here: NaN estimates with exit 0; a ZeroDivisionError; a 65 t
    # mass for a 9.5 t truck with exit 0; a crash; an error that blamed --plant; the same.
    agent_option("prior-nan", "--prior-mass-kg", "nan", expect=("--prior-mass-kg", "not a finite number")),
    agent_option("prior-zero", "--prior-mass-kg", "0", expect=("--prior-mass-kg", "outside 500..100000")),
    agent_option("efficiency", "--driveline-efficiency", "5", expect=("--driveline-efficiency", "outside")),
    option(
        "agent-duration",
        "fume-agent",
        ("run", "--bus", "virtual:x", "--duration", "nan", "--vehicle", "lmtv"),
        *("--duration", "not a finite number"),
    ),
    # Output paths, checked before the run (issue 21, class 1): a missing folder was a traceback after
    # start-up; a directory as --record ran the whole simulation, then crashed at the rename.
    Case(
        "output-record-folder-missing",
        "fume-emulator",
        ("run", "--afap", "--record", "{out}/missing/r.blf", "--no-zenoh"),
        "",
        ("--record", "no folder", "missing"),
        names_file=False,
    ),
    Case(
        "output-record-is-a-directory",
        "fume-emulator",
        ("run", "--afap", "--record", "{in}", "--no-zenoh"),
        Path.mkdir,
        ("--record", "is a directory"),
        name="run.blf",
    ),
    agent_option(
        "estimates-folder", "--estimates", "{out}/missing/e.jsonl", expect=("--estimates", "no folder")
    ),
    agent_option(
        "checkpoint-folder", "--checkpoint", "{out}/missing/c.json", expect=("--checkpoint", "no folder")
    ),
    option("seed", "fume-emulator", ("run", "--seed", "-1"), *("--seed", "-1 is below 0")),
    option("payload", "fume-emulator", ("run", "--payload-kg", "nan"), *("--payload-kg", "not a finite")),
    option("duration", "fume-emulator", ("run", "--duration", "0"), *("--duration", "0 is not above 0")),
    cycle("missing", None, "cannot read"),
    cycle("empty", "", "empty"),
    cycle("header-only", CYCLE_HEADER, "at least 2 samples"),
    cycle("missing-column", "time_s,speed_mps\n0,0\n1,1\n", "missing column", "grade"),
    cycle("truncated", CYCLE_HEADER + "0,0,0\n1,2.5,0\n2,3", ":4", "2 fields", "header has 3"),
    cycle("extra-field", CYCLE_HEADER + "0,0,0\n1,2.5,0,7\n", ":3", "4 fields", "header has 3"),
    cycle("duplicate-column", "time_s,speed_mps,grade,speed_mps\n0,0,0,0\n1,1,0,1\n", ":1", "twice"),
    cycle("picoseconds", CYCLE_HEADER + "0,0,0\n2e-12,1,0\n", ":3", "time_s", "at least 0.01 s"),
    cycle("wrong-type", CYCLE_HEADER + "0,0,0\n1,fast,0\n", ":3", "speed_mps", "not a number"),
    cycle("nan", CYCLE_HEADER + "0,0,0\n1,nan,0\n2,1,0\n", ":3", "speed_mps", "nan"),
    cycle("infinite", CYCLE_HEADER + "0,0,0\n1,1,inf\n2,1,0\n", ":3", "grade", "inf"),
    cycle("time-backwards", CYCLE_HEADER + "0,0,0\n2,1,0\n1,1,0\n", ":4", "time_s", "does not increase"),
    cycle("time-repeated", CYCLE_HEADER + "0,0,0\n1,1,0\n1,1,0\n", ":4", "time_s", "does not increase"),
    cycle("negative-speed", CYCLE_HEADER + "0,0,0\n1,-1,0\n", ":3", "speed_mps", "negative"),
    cycle("impossible-speed", CYCLE_HEADER + "0,0,0\n1,88,0\n", ":3", "speed_mps", "beyond 50"),
    cycle("impossible-grade", CYCLE_HEADER + "0,0,0\n1,1,5\n", ":3", "grade", "beyond"),
    cycle("fifo", os.mkfifo, "not a regular file", "FIFO"),  # read, it hung without a word
    cycle("directory", Path.mkdir, "not a regular file", "directory"),
    cycle("huge", lambda path: os.truncate(_touch(path), MAX_TEXT_BYTES + 1), "larger than 64 MiB"),
    option("vehicle-device", "fume-emulator", ("run", "--vehicle", "/dev/zero"), "/dev/zero", "regular file"),
    recording("directory", "log.blf", Path.mkdir, "not a regular file", "directory"),
    recording("fifo", "log.asc", os.mkfifo, "not a regular file", "FIFO"),
    cycle("binary", b"\x00\x01\xff\xfe\x80" * 20, "not UTF-8"),
    vehicle("missing", None, "file"),
    vehicle("binary", b"\xff\xfe\x00garbage" * 8, "not UTF-8"),
    vehicle("empty", "", "[vehicle]", "missing"),
    vehicle("not-toml", "[vehicle\n", "toml"),
    vehicle("truncated", VEHICLE[: len(VEHICLE) // 2], "toml"),
    vehicle("wrong-type", _set(VEHICLE, "curb_mass_kg", '"heavy"'), "curb_mass_kg", "number"),
    vehicle("nan", _set(VEHICLE, "curb_mass_kg", "nan"), "curb_mass_kg", "finite"),
    vehicle("negative-mass", _set(VEHICLE, "curb_mass_kg", "-5"), "curb_mass_kg", "positive"),
    vehicle("idle-over-governed", _set(VEHICLE, "idle_rpm", "2700"), "governed_rpm", "not above", "idle_rpm"),
    vehicle("full-load-curve", _set(VEHICLE, "wot_rpm_3", "1000"), "wot_rpm_3", "not above", "wot_rpm_2"),
    vehicle("unknown-key", VEHICLE.replace("[plant]", "[plant]\nturbo_boost = 3", 1), "turbo_boost"),
    bus_profile("missing", None, "cannot read"),
    bus_profile("binary", b"\xff\xfe\x00garbage" * 8, "not UTF-8"),
    bus_profile("empty", "", "bitrate"),
    bus_profile("not-toml", "[bus\n", "not valid TOML"),
    # Cut where a message table's priority line starts, past the middle: that table is then incomplete.
    bus_profile("truncated", BUS[: BUS.index("\npriority", len(BUS) // 2)], "messages", "priority"),
    bus_profile("unknown-key", BUS + "\n[bogus]\nx = 1\n", "unknown field", "bogus"),
    bus_profile("wrong-type", _set(BUS, "period_ms", '"often"'), "period_ms", "expected int"),
    bus_profile("negative-period", _set(BUS, "period_ms", "-10"), "period_ms", "-10"),
    bus_profile("impossible-address", _set(BUS, "address", "0x1FF"), "address", "claimable"),
    bus_profile("impossible-bitrate", _set(BUS, "bitrate", "0"), "bitrate", "250000"),
    bus_profile(
        "unknown-group",
        BUS + '\n[messages.NOPE]\necu = "engine"\nperiod_ms = 100\npriority = 6\n',
        "messages.NOPE",
        "fume_j1939.dbc",
    ),
    bus_profile(
        "raw-not-hex",
        BUS + '\n[[raw]]\npgn = 0xFF48\necu = "engine"\nperiod_ms = 100\npriority = 6\ndata = "FF GG"\n',
        f"raw[{RAW_GROUPS}].data",
        "not hex",
    ),
    bus_profile(
        "raw-varying-past-data",
        BUS + '\n[[raw]]\npgn = 0xFF48\necu = "engine"\nperiod_ms = 100\npriority = 6\ndata = "FF 01"\n'
        "varying = [{ byte = 5, min = 0, max = 9 }]\n",
        f"raw[{RAW_GROUPS}].varying[0].byte",
        "outside the 2 data bytes",
    ),
    bus_profile(
        "request-no-pgns",
        BUS + '\n[[requests]]\necu = "engine"\nperiod_ms = 1000\ndestination = 0xFF\npgns = []\n',
        f"requests[{BUS.count('[[requests]]')}].pgns",  # after the profile's own requests
    ),
    bus_profile(
        "length-past-dbc", BUS.replace("period_ms = 5000", "period_ms = 5000\nlength = 41"), "length", "41"
    ),
    bus_profile(
        "same-sender-twice",
        BUS + '\n[[messages.TSC1]]\necu = "engine"\nperiod_ms = 10\npriority = 3\n'
        '[[messages.TSC1]]\necu = "engine"\nperiod_ms = 10\npriority = 3\n',
        "messages.TSC1[1].ecu",
        "twice",
    ),
    scenario("missing", None, "cannot read"),
    scenario("binary", b"\xff\xfe\x00garbage" * 8, "not UTF-8"),
    scenario("empty", "", "events", "at least one"),
    scenario("not-toml", "[[events]\n", "not valid TOML"),
    scenario("unknown-kind", SCENARIO_EVENT.replace("payload_change", "teleport"), "kind", "teleport"),
    scenario("unknown-key", SCENARIO_EVENT + "colour = 1\n", "events[0]", "colour"),
    scenario("wrong-type", SCENARIO_EVENT.replace("payload_kg = 100", 'payload_kg = "lots"'), "payload_kg"),
    scenario("nan", SCENARIO_EVENT.replace("at_s = 10", "at_s = nan"), "at_s"),
    scenario("negative-time", SCENARIO_EVENT.replace("at_s = 10", "at_s = -5"), "at_s"),
    scenario("impossible-payload", SCENARIO_EVENT.replace("100", "1e9"), "payload_kg"),
    scenario("two-triggers", SCENARIO_EVENT + "at_m = 100\n", "events[0]", "exactly one trigger"),
    suite("missing", None, "cannot read"),
    suite("binary", b"\xff\xfe\x00garbage" * 8, "not UTF-8"),
    suite("empty", "", "cases"),
    suite("not-toml", "[suite\n", "not valid TOML"),
    suite("unknown-key", SUITE + "bogus = 1\n", "bogus", "unknown field"),
    suite("wrong-type", SUITE.replace('"epa_55mph"', "55"), "cycle"),
    suite("unknown-criterion", SUITE.replace("lost_frames = 0", "happiness = 1"), "happiness"),
    suite("impossible-criterion", SUITE.replace("lost_frames = 0", "lost_frames = -1"), "lost_frames"),
    suite("unknown-vehicle", SUITE.replace('"lmtv"', '"bicycle"'), "bicycle"),
    fmu("missing", None, "no such file"),
    fmu("not-a-zip", "plain text", "not a readable FMU"),
    fmu("truncated", _truncated_fmu, "not a readable FMU"),
    fmu("no-model-description", _fmu_without_description, "not a readable FMU"),
    mapping("missing", None, "cannot read"),
    mapping("binary", b"\xff\xfe\x00garbage" * 8, "not UTF-8"),
    mapping("empty", "", "fmu"),
    mapping("not-toml", "fmu = \n", "not valid TOML"),
    mapping("unknown-key", "turbo = 1\n" + MAPPING, "turbo"),
    mapping("wrong-type", re.sub(r"(?m)^fmu\s*=.*$", "fmu = 3", MAPPING), "fmu"),
    mapping("fmu-missing", MAPPING.replace(str(MAPPING_PATH), "nowhere.fmu"), "fmu", "does not exist"),
    mapping("inputs-missing", re.sub(r"(?ms)^\[inputs\].*?(?=^\[)", "", MAPPING), "inputs"),
    recording("missing", "run.blf", None, "no such recording"),
    recording("empty-blf", "run.blf", "", "empty file"),
    recording("empty-asc", "run.asc", "", "empty file"),
    recording("not-blf", "run.blf", "garbage" * 100, "not a BLF file"),
    recording("cut-header", "run.blf", b"LOGG\x90\x00\x00\x00", "header is cut short"),
    recording("truncated-blf", "run.blf", _truncated_blf, "damaged after the readable part"),
    recording(
        "bad-asc-line",
        "run.asc",
        "date Mon\nbase hex\n0.1 1 xyz Rx d 8\n",
        "damaged",
    ),
    # Cut mid-line, a text log's last frame parsed with fewer data bytes and the replay said nothing.
    recording("truncated-log", "run.log", _cut_text_log, "damaged", "cut short"),
    recording("truncated-asc", "run.asc", _cut_text_log, "damaged", "cut short"),
    recording("truncated-csv", "run.csv", _cut_text_log, "damaged", "cut short"),
    recording("clock-reset", "run.blf", _clock_reset, "frame 200", "clock goes back", "split"),
    recording("wrong-suffix", "run.txt", "x", "unsupported bus log suffix"),
    Case(
        "recording-folder-without-log",
        "fume",
        ("dashboard", "{in}", "--rerun-save", "{out}/d.rrd"),
        lambda path: path.mkdir(),
        ("expected one bus",),
        "rec",
    ),
    Case(
        "recording-metadata-garbage",
        "fume",
        ("dashboard", "{in}", "--rerun-save", "{out}/d.rrd"),
        lambda path: (path.mkdir(), (path / "metadata.json").write_text("{not json")),
        ("bus_log",),
        "rec",
    ),
    Case(
        "recording-replay-empty",
        "fume",
        ("replay", "{in}", "--bus", "virtual:bad-input", "--afap"),
        "",
        ("empty file",),
        "run.blf",
    ),
    Case(
        "recording-truth-not-a-sample",
        "fume",
        ("dashboard", "{in}", "--rerun-save", "{out}/d.rrd"),
        _recording_with_truth(
            b'{"name": "mass_kg", "value": 1, "t_sim": 0, "t_wall": 0, "seq": 0}\n{"name": 3}\n'
        ),
        ("truth.jsonl:2", "not a stream sample"),
        "rec",
    ),
    Case(
        "recording-truth-binary",
        "fume",
        ("dashboard", "{in}", "--rerun-save", "{out}/d.rrd"),
        _recording_with_truth(b"\xff\xfe\x00" * 30),
        ("truth.jsonl", "not UTF-8"),
        "rec",
    ),
    tvr_csv("missing", None, "cannot read"),
    tvr_csv("empty", "", "no data rows"),
    tvr_csv("binary", b"\xff\xfe\x00" * 30, "not UTF-8"),
    tvr_csv("wrong-type", "t,v\n" + "".join(f"{k},1\n" for k in range(9)) + "9,x\n", ":11", "not a number"),
    tvr_csv("nan", "t,v\n" + "".join(f"{k},1\n" for k in range(9)) + "9,nan\n", ":11", "not finite"),
    tvr_csv("time-backwards", "t,v\n0,1\n2,1\n1,1\n3,1\n4,1\n5,1\n", ":4", "does not increase"),
    tvr_csv("unknown-column", "t,w\n0,1\n1,1\n", "v"),
    Case(
        "tvr-unknown-signal",
        "fume",
        ("tvr", "{in}", "--signal", "CCVS1.Nope", "--out", "{out}/smoothed.csv"),
        _blf,
        ("--signal", "Nope"),
        "run.blf",
        False,
    ),
    bus_spec("unknown-transport", "carrier-pigeon:1", "unknown transport"),
    bus_spec("bad-group", "udp_multicast:300.1.1.1", "not an IPv4 address"),
    bus_spec("bad-port", "udp_multicast:239.74.1.1:99999", "port"),
    # No SocketCAN in this kernel (no AF_CAN), or no such interface where there is: one line, not a
    # traceback; the emulator opens the bus before its log, so nothing is left behind.
    bus_spec("no-socketcan", NO_SUCH_CAN, "socketcan"),
    Case(
        "bus-spec-no-socketcan-emulator",
        "fume-emulator",
        ("run", "--bus", NO_SUCH_CAN, "--record", "{out}/r.blf", "--truth", "{out}/t.jsonl", "--no-zenoh"),
        "",
        (f"bus spec {NO_SUCH_CAN!r}",),
        names_file=False,
    ),
    Case(
        "secure-zenoh-folder-not-empty",
        "fume",
        ("secure-zenoh", "--out", "{in}"),
        lambda path: (path.mkdir(), (path / "ca.key").write_text("a bench's key")),
        ("not an empty folder",),
        "bench",
    ),
    # A TLS configuration naming a certificate that is not there: zenoh itself would only say "Unable to
    # connect" for a client.
    Case(
        "zenoh-config-missing-certificate",
        "fume-emulator",
        ("run", "--zenoh-config", "{in}", "--afap", "--record", "{out}/r.blf", "--truth", "{out}/t.jsonl"),
        '{mode: "client", connect: {endpoints: ["tls/127.0.0.1:7447"]},\n'
        ' transport: {link: {tls: {root_ca_certificate: "ca.pem"}}}}\n',
        ("transport/link/tls/root_ca_certificate", "no such file", "ca.pem"),
        "tls.json5",
    ),
    Case(
        "zenoh-connect",
        "fume-agent",
        (
            *("replay", "{in}", "--vehicle", "lmtv", "--zenoh-connect", "localhost:7447"),
            *("--estimates", "{out}/e.jsonl"),
        ),
        _blf,
        ("--zenoh-connect", "not a zenoh endpoint"),
        "run.blf",
        False,
    ),
    Case(
        "zenoh-listen",
        "fume-emulator",
        (
            "run",
            "--zenoh-listen",
            "tcp 127.0.0.1",
            "--record",
            "{out}/r.asc",  # written in this process, from the moment the log is opened
            "--truth",
            "{out}/t.jsonl",
        ),
        "",
        ("--zenoh-listen", "not a zenoh endpoint"),
        "unused",
        False,
    ),
]


def _run(case: Case, folder: Path) -> tuple[int, list[str], Path, Path]:
    inputs, outputs = folder / "in", folder / "out"
    inputs.mkdir()
    outputs.mkdir()
    path = inputs / case.name
    if isinstance(case.content, str):
        path.write_text(case.content, encoding="utf-8")
    elif isinstance(case.content, bytes):
        path.write_bytes(case.content)
    elif case.content is not None:
        case.content(path)
    args = [arg.replace("{in}", str(path)).replace("{out}", str(outputs)) for arg in case.args]
    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
        code = PROGRAMS[case.program](args)
    return code, stderr.getvalue().splitlines(), path, outputs


CATALOGUE = catalogue()


@pytest.mark.parametrize("case", CASES, ids=[case.id for case in CASES])
def test_bad_input_gets_one_line_exit_2_and_leaves_nothing_behind(case, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, lines, path, outputs = _run(case, tmp_path)
    assert code == 2 and len(lines) == 1, lines
    line = lines[0]
    assert line.startswith(f"{case.program}: error: "), line
    assert str(path) in line or not case.names_file, line
    for word in case.expect:
        assert word.lower() in line.lower(), (word, line)
    assert not [p for p in outputs.rglob("*") if p.is_file()], "an output was written"
    assert not list(tmp_path.glob("*.part*")), "a temporary file was left"
    # The reliability page lists the case with this very line (python -m hil_tests.catalogue_page).
    assert CATALOGUE.get(case.id) == as_catalogued(line, tmp_path), f"{PAGE} is out of date"


@pytest.mark.parametrize(
    "program, module, args",
    [
        ("fume-emulator", "emulator.cli", ["run", "--cycle", "{in}", "--afap", "--record", "{out}/r.blf"]),
        ("fume-agent", "fume_agent.cli", ["replay", "{in}", "--no-zenoh", "--estimates", "{out}/e.jsonl"]),
        ("fume", "tools.cli", ["accept", "{in}", "--out", "{out}/acc"]),
    ],
)
def test_the_programs_themselves_exit_with_status_2(program, module, args, tmp_path):
    broken = tmp_path / (
        "in.csv" if program == "fume-emulator" else "in.blf" if program == "fume-agent" else "in.toml"
    )
    broken.write_text("time_s,speed_mps,grade\n0,0,0\n1,-3,0\n" if program == "fume-emulator" else "")
    argv = [arg.replace("{in}", str(broken)).replace("{out}", str(tmp_path)) for arg in args]
    done = subprocess.run([sys.executable, "-m", module, *argv], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and done.stderr.startswith(f"{program}: error: {broken}"), done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == [broken.name]
