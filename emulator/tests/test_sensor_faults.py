"""A scenario's sensor faults and dropouts, as the agent would see them: decoded from the bus."""

from __future__ import annotations

import numpy as np
import pytest

from emulator.tests.test_scenarios import _trace

# Pull away to 40 km/h and hold it; faults begin at 15 s.
CRUISE = _trace((0, 0), (2, 0), (14, 40), (30, 40))


def _event(kind: str, field: str, value: str, extra: str = "") -> str:
    return f'[[events]]\nkind = "{kind}"\nat_s = 15\n{field} = {value}\n{extra}\n'


def _mean(rows, signal: str, t0: float, t1: float) -> float:
    return float(np.mean([d[signal] for t, d in rows if t0 <= t < t1]))


def test_accelerometer_offset_shows_in_vdc2(run_scenario, decode) -> None:
    truth, bus, _ = run_scenario(CRUISE, _event("accel_offset", "offset_mps2", "0.5"))
    vdc2 = decode(bus, "VDC2")
    # Holding speed the true acceleration is ~0: the sensor reads its offset (noise sigma 0.08 m/s²).
    before = _mean(vdc2, "LongitudinalAcceleration", 10.0, 15.0) - _true_accel(truth, 10.0, 15.0)
    after = _mean(vdc2, "LongitudinalAcceleration", 18.0, 30.0) - _true_accel(truth, 18.0, 30.0)
    assert abs(before) < 0.05
    assert after == pytest.approx(0.5, abs=0.05)
    assert truth["fault/accel_offset"][0].extra == {"kind": "accel_offset", "onset_s": 15.0}


def _true_accel(truth, t0: float, t1: float) -> float:
    return float(np.mean([s.value for s in truth["accel_mps2"] if t0 <= s.t_sim < t1]))


def test_speed_scale_error_shows_in_wheel_based_speed(run_scenario, decode) -> None:
    truth, bus, _ = run_scenario(CRUISE, _event("speed_scale", "scale_error", "0.05"))
    ccvs1 = decode(bus, "CCVS1")
    true_kmh = 3.6 * float(np.mean([s.value for s in truth["speed_mps"] if 20.0 <= s.t_sim < 30.0]))
    assert _mean(ccvs1, "WheelBasedVehicleSpeed", 20.0, 30.0) == pytest.approx(1.05 * true_kmh, abs=0.1)
    before = 3.6 * float(np.mean([s.value for s in truth["speed_mps"] if 10.0 <= s.t_sim < 14.0]))
    assert _mean(ccvs1, "WheelBasedVehicleSpeed", 10.0, 14.0) == pytest.approx(before, abs=0.2)
    # The wheel-speed sensors on the hubs (HRW, if sent) and the engine's own speed are not affected.
    eec1 = decode(bus, "EEC1")
    assert eec1 and all(d["EngineSpeed"] < 2600 for _, d in eec1)


def test_dropout_keeps_its_groups_off_the_bus_for_its_span(run_scenario) -> None:
    scenario = _event("dropout", "duration_s", "5", 'groups = ["VDC2", "CCVS1"]\nname = "abs_connector"')
    truth, bus, summary = run_scenario(CRUISE, scenario)

    def times(pgn: int) -> np.ndarray:
        return np.array([t for t, i, _ in bus if (i >> 8) & 0x3FFFF == pgn])

    for pgn, period in ((0xF009, 0.01), (0xFEF1, 0.1)):  # VDC2, CCVS1
        sent = times(pgn)
        gap = np.diff(sent).max()
        assert gap == pytest.approx(5.0 + period, abs=0.02)
        assert 15.0 - period <= sent[np.argmax(np.diff(sent))] < 15.0
    assert np.diff(times(0xF004)).max() < 0.03  # EEC1 goes on
    assert summary.network.counters["silenced"] == 500 + 50
    state = {round(s.t_sim, 1): s.value for s in truth["fault/abs_connector"]}
    assert state[15.0] == 1.0 and state[19.9] == 1.0 and state[20.0] == 0.0 and state[30.0] == 0.0


def test_a_bus_profile_without_the_sensor_or_group_is_refused(tmp_path) -> None:
    import dataclasses

    from bus_profiles import load_bus_profile
    from emulator.scenarios import load_scenario
    from fume_hil.errors import InputError

    bus = load_bus_profile("lmtv")
    path = tmp_path / "s.toml"
    path.write_text(_event("accel_offset", "offset_mps2", "0.5"))
    no_vdc2 = dataclasses.replace(bus, messages={k: v for k, v in bus.messages.items() if k != "VDC2"})
    with pytest.raises(InputError, match=r"events\[0\].kind: accel_offset acts on LongitudinalAcceleration"):
        load_scenario(str(path)).check(2268.0, no_vdc2)
    path.write_text(_event("dropout", "duration_s", "5", 'groups = ["SSI"]'))
    with pytest.raises(InputError, match=r"events\[0\].groups: bus_profiles/lmtv.toml sends no group 'SSI'"):
        load_scenario(str(path)).check(2268.0, bus)
