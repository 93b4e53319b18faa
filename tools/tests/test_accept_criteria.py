"""Each criterion on synthetic streams: values, verdicts and what is not measured."""

import math
from pathlib import Path

from fume_hil.streams import Sample, StreamPublisher, read_jsonl
from tools.accept.criteria import FAIL, NOT_MEASURED, PASS, CaseData, Criterion, judge
from tools.scoring import by_name

T = [0.1 * i for i in range(3001)]  # 300 s at 10 Hz


def _stream(name, values, times=T, **extra):
    return [
        Sample(name, v, t, 1e9 + t, i, dict(extra, t_ref=t))
        for i, (t, v) in enumerate(zip(times, values, strict=True))
    ]


def _truth(mass=10_000.0, change_at=None, faults=()):
    stopped = [0.0 if change_at is not None and change_at - 20 <= t < change_at + 10 else 10.0 for t in T]
    masses = [mass if change_at is None or t < change_at else mass - 2000 for t in T]
    truth = {
        "mass_kg": _stream("mass_kg", masses),
        "grade": _stream("grade", [0.02] * len(T)),
        "speed_mps": _stream("speed_mps", stopped),
    }
    for name, onset in faults:
        times = [t for t in T if t >= onset]
        truth[f"fault/{name}"] = _stream(f"fault/{name}", [1.0] * len(times), times, onset_s=onset)
    return truth


def _estimates(mass_error=0.01, grade_error=0.001):
    return {
        "mass_kg": _stream("mass_kg", [10_000 * (1 + mass_error)] * len(T)),
        "grade": _stream("grade", [0.02 + grade_error] * len(T)),
        "valid_excitation_s": _stream("valid_excitation_s", [t / 2 for t in T]),  # 150 s by the end
    }


def _data(truth=None, estimates=None, health=None, frames=(100, 100), latency=None):
    truth = truth or _truth()
    return CaseData(truth, estimates or _estimates(), health, *frames, latency)


def _judge(name, limit, data, **options):
    return judge(Criterion(name, limit, options), data)


def test_mass_error_at_excitation_and_final():
    data = _data(estimates=_estimates(mass_error=-0.015))
    verdict = _judge("mass_error_pct", 2.0, data, at_excitation_s=120)
    assert verdict.status == PASS and math.isclose(verdict.value, -1.5)
    assert "at 120 s of valid excitation" in verdict.describe()
    assert _judge("mass_error_pct", 1.0, data).status == FAIL  # the final estimate, on its magnitude
    short = _judge("mass_error_pct", 2.0, data, at_excitation_s=200)
    assert short.status == FAIL and "valid excitation reached only 150 s of 200 s" in short.describe()


def test_grade_rms_and_its_failure_message():
    data = _data(estimates=_estimates(grade_error=0.001))
    assert math.isclose(_judge("grade_rms_pct", 0.3, data).value, 0.1)
    failed = _judge("grade_rms_pct", 0.0001, data)
    assert failed.status == FAIL and failed.describe() == "grade_rms_pct 0.100 % > 0.0001 %"


def test_lost_frames_and_latency():
    assert _judge("lost_frames", 0, _data(frames=(100, 100))).status == PASS
    lost = _judge("lost_frames", 0, _data(frames=(100, 97)))
    assert lost.status == FAIL and lost.value == 3 and "100 sent, 97 decoded" in lost.describe()
    assert _judge("lost_frames", 0, _data(frames=(100, None))).status == NOT_MEASURED
    assert _judge("latency_p99_ms", 50, _data()).status == NOT_MEASURED
    assert _judge("latency_p99_ms", 50, _data(latency=80.0)).status == FAIL


def test_payload_reacquisition():
    truth = _truth(change_at=150.0)
    # The estimate keeps the old mass for 30 s after moving off at 160 s, then has the new one.
    masses = [10_000.0 if t < 190 else 8_000.0 for t in T]
    estimates = _estimates() | {"mass_kg": _stream("mass_kg", masses)}
    verdict = _judge("payload_reacquire_s", 60, _data(truth, estimates))
    assert verdict.status == PASS and math.isclose(verdict.value, 30.0, abs_tol=0.2), verdict
    assert _judge("payload_reacquire_s", 20, _data(truth, estimates)).status == FAIL
    assert _judge("payload_reacquire_s", 60, _data()).status == NOT_MEASURED


def _health(tmp_path: Path, raises: dict[str, list[tuple[float, float]]]):
    """Health samples as the agent's --health file carries them: alarm 1 while raised, and other figures."""
    publisher = StreamPublisher("lmtv", "health", jsonl=tmp_path / "health.jsonl")
    publisher.publish("residual/force_balance", 0.3, 5.0, t_ref=5.0)
    for name, spans in raises.items():
        publisher.publish(name, 0.0, 1.0, t_ref=1.0)
        for start, end in spans:
            publisher.publish(name, 1.0, start + 1.5, t_ref=start)
            publisher.publish(name, 0.0, end + 1.5, t_ref=end)
    publisher.close()
    return by_name(read_jsonl(tmp_path / "health.jsonl"))


def test_false_alarms_count_raises_before_the_first_fault(tmp_path):
    truth = _truth(faults=[("wear", 200.0)])
    health = _health(tmp_path, {"force_balance": [(50, 60), (90, 95), (210, 300)], "oil_pressure": []})
    verdict = _judge("false_alarms", 0, _data(truth, health=health))
    assert verdict.status == FAIL and verdict.value == 2
    assert "before the first fault at 200 s: force_balance x2" in verdict.describe()
    assert _judge("false_alarms", 0, _data(truth, health=health), alarms=["oil_pressure"]).status == PASS
    assert _judge("false_alarms", 0, _data(truth)).status == NOT_MEASURED


def test_detection_delay_from_the_fault_onset(tmp_path):
    truth = _truth(faults=[("wear", 200.0), ("later", 250.0)])
    health = _health(tmp_path, {"force_balance": [(50, 60), (242, 300)], "engine_friction": [(275, 280)]})
    verdict = _judge("detection_delay_s", 60, _data(truth, health=health))
    assert verdict.status == PASS and math.isclose(verdict.value, 42.0)
    assert "force_balance after wear at 200 s" in verdict.describe()
    named = _judge(
        "detection_delay_s", 60, _data(truth, health=health), fault="later", alarms=["engine_friction"]
    )
    assert math.isclose(named.value, 25.0)
    missing = _judge("detection_delay_s", 60, _data(truth, health=health), alarms=["oil_pressure"])
    assert missing.status == FAIL and missing.value == math.inf and "no alarm raised" in missing.describe()
    never = _judge("detection_delay_s", 60, _data(truth, health=health), fault="unload")
    assert never.status == FAIL and "fault unload never began" in never.describe()
    assert _judge("detection_delay_s", 60, _data(_truth(), health=health)).status == NOT_MEASURED
    assert _judge("detection_delay_s", 60, _data(truth)).status == NOT_MEASURED
