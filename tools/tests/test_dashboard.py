"""``fume dashboard`` end to end: a recording in, an .rrd out, read back with Rerun's own reader."""

from __future__ import annotations

import subprocess
import sys
from collections import Counter

import can
import pytest

from bus_profiles import load_database
from fume_agent.bus_input import recorded_frames
from fume_agent.decoder import J1939Decoder
from fume_hil.dashboard import blueprint
from fume_hil.streams import read_jsonl
from tools.processes import record_afap
from tools.rrd import entity_rows

DURATION_S = 20


def _dashboard(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "tools.cli", "dashboard", *args], capture_output=True, text=True, timeout=600
    )


def _signal_counts(log) -> Counter[str]:
    """Samples the dashboard must draw: one per decoded signal value that is not 'not available'."""
    decoder, counts = J1939Decoder(), Counter()
    for frame in recorded_frames(log):
        decoded = decoder.feed(frame)
        if decoded is not None:
            counts.update(
                f"/bus/{decoded.name}/{name}" for name, value in decoded.values.items() if value is not None
            )
    return counts


def test_blueprint_builds_with_a_plot_per_group(tmp_path):
    import rerun as rr

    groups = [message.name for message in load_database().messages]
    layout = blueprint(groups)
    recording = rr.RecordingStream("fume_test")
    recording.save(str(tmp_path / "blueprint.rrd"))
    recording.send_blueprint(layout)
    recording.flush()
    recording.disconnect()
    assert (tmp_path / "blueprint.rrd").stat().st_size > 0


@pytest.fixture(scope="module")
def afap_recording(tmp_path_factory):
    folder = tmp_path_factory.mktemp("afap")
    log = folder / "run.blf"
    record_afap(
        log, "--vehicle", "lmtv", "--duration", str(DURATION_S), "--truth", str(folder / "run.truth.jsonl")
    )
    return log


def test_dashboard_of_an_afap_recording_holds_signals_truth_and_estimates(afap_recording, tmp_path):
    out = tmp_path / "dash.rrd"
    result = _dashboard(str(afap_recording), "--rerun-save", str(out))
    assert result.returncode == 0, result.stderr
    rows = entity_rows(out)
    expected = _signal_counts(afap_recording)
    for entity in (
        "/bus/CCVS1/WheelBasedVehicleSpeed",
        "/bus/EEC1/EngineSpeed",
        "/bus/VDC2/LongitudinalAcceleration",
    ):
        assert rows.get(entity) == expected[entity], entity
    assert expected["/bus/CCVS1/WheelBasedVehicleSpeed"] >= 10 * DURATION_S - 2
    assert {entity for entity in rows if entity.startswith("/bus/") and "/stats/" not in entity} == set(
        expected
    )
    truth = Counter(sample.name for sample in read_jsonl(afap_recording.with_name("run.truth.jsonl")))
    assert rows["/truth/speed_mps"] == truth["speed_mps"] >= 10 * DURATION_S
    assert rows["/truth/mass_kg"] == truth["mass_kg"]
    assert rows["/bus/stats/load_pct"] == pytest.approx(DURATION_S, abs=1)
    assert rows.get("/estimate/speed_mps", 0) >= 5 * DURATION_S  # 10 Hz, less the TVR's start-up window
    assert rows.get("/estimate/mass_kg", 0) > 0
    assert (
        rows["/estimate/mass_kg/ci95/low"] == rows["/estimate/mass_kg/ci95/high"] == rows["/estimate/mass_kg"]
    )
    assert rows.get("/engine/operating_point", 0) == pytest.approx(DURATION_S, abs=1)


def test_dashboard_of_a_foreign_asc_draws_what_the_dbc_knows_and_counts_the_rest(tmp_path):
    database = load_database()
    ccvs1 = database.get_message_by_name("CCVS1")
    log = tmp_path / "truck.asc"
    writer = can.ASCWriter(str(log))
    frames = 200
    for i in range(frames):
        t = 1000.0 + 0.1 * i  # a logger's own clock, not starting at zero
        values = {signal.name: 0 for signal in ccvs1.signals} | {"WheelBasedVehicleSpeed": 0.5 * i}
        data = ccvs1.encode(values, padding=True)
        writer.on_message_received(can.Message(timestamp=t, arbitration_id=ccvs1.frame_id, data=data))
        writer.on_message_received(  # an OEM's proprietary group no DBC here knows
            can.Message(timestamp=t + 0.01, arbitration_id=0x18FFAA21, data=bytes(8))
        )
        writer.on_message_received(  # an 11-bit frame: not J1939 at all
            can.Message(timestamp=t + 0.02, arbitration_id=0x123, is_extended_id=False, data=b"\x01\x02")
        )
    writer.stop()
    out = tmp_path / "truck.rrd"
    result = _dashboard(str(log), "--rerun-save", str(out))
    assert result.returncode == 0, result.stderr
    rows = entity_rows(out)
    assert rows["/bus/CCVS1/WheelBasedVehicleSpeed"] == frames
    assert f"{3 * frames} frames, {frames} decoded" in result.stderr
    assert f"not_j1939 {frames}" in result.stderr and f"unknown_pgn {frames}" in result.stderr
    assert not any(entity.startswith("/truth/") for entity in rows)


@pytest.mark.parametrize(
    ("args", "names"),
    [(["missing.blf", "--rerun-save", "x.rrd"], "missing.blf"), (["{log}"], "--rerun-save")],
)
def test_bad_input_is_one_line_and_exit_2(args, names, tmp_path):
    log = tmp_path / "empty.asc"
    writer = can.ASCWriter(str(log))
    writer.stop()
    result = subprocess.run(
        [sys.executable, "-m", "tools.cli", "dashboard", *(arg.format(log=log) for arg in args)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1 and names in result.stderr
