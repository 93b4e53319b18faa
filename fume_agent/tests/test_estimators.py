import math

import numpy as np
import pytest

from fume_agent.estimators.grade import (
    grade_filter_init,
    grade_filter_update,
    grade_trend_init,
    grade_trend_update,
)
from fume_agent.estimators.joint_grade import (
    JOINT_GRADE_DRIFT,
    JointSamples,
    Level,
    force_steps,
    inv_mass_bounds,
    joint_grade_update,
)
from fume_agent.estimators.mass import (
    kalman_update,
    parameter_prior,
    physical,
    regressor,
    rls_update,
)
from fume_agent.estimators.offset import (
    InclinometerOffset,
    OrientationCheck,
    inclinometer_update,
    misoriented,
    offset_from_rolling_resistance,
    orientation_update,
)
from fume_agent.estimators.payload import PayloadAwareFilter
from fume_agent.signals import FrictionCurve

G = 9.80665


def _drive(seed: int, mass=12_000.0, c1=1100.0, c2=15.0, c3=3.5, seconds=400, grade_known=True, noise=0.05):
    """Synthetic regression data from the exact acceleration balance, with noisy acceleration."""
    rng = np.random.default_rng(seed)
    t = np.arange(0, seconds, 0.1)
    speed = 12 + 8 * np.sin(t / 23) + 2 * np.sin(t / 5.1)
    grade = 0.03 * np.sin(t / 37)
    force = 6000 + 5000 * np.sin(t / 7.3) + 3000 * np.sin(t / 2.9)
    sin_grade = np.sin(np.arctan(grade))
    accel = (force - c1 - c2 * speed - c3 * speed**2) / mass - G * sin_grade
    phi = regressor(force, speed, sin_grade if grade_known else None)
    return phi, accel + rng.normal(0, noise, t.size)


def test_rls_recovers_mass_resistance_and_g():
    phi, accel = _drive(3)
    _, state = rls_update(phi, accel, np.ones(len(accel), bool), parameter_prior(prior_mass_kg=9000))
    estimate = physical(state)
    assert abs(estimate.mass_kg / 12_000 - 1) < 0.01
    assert abs(estimate.c1_n / 1100 - 1) < 0.1
    assert abs(estimate.c3_n_per_mps2 / 3.5 - 1) < 0.1
    assert abs(estimate.g_mps2 - G) < 0.1
    low, high = estimate.mass_ci95
    assert low < 12_000 < high and high - low < 600


def test_rls_is_streamable_in_chunks_and_skips_invalid_samples():
    phi, accel = _drive(4, seconds=100)
    valid = np.arange(len(accel)) % 3 != 0
    whole, state_whole = rls_update(phi, accel, valid, parameter_prior())
    state = parameter_prior()
    pieces = []
    for chunk in np.array_split(np.arange(len(accel)), 7):
        track, state = rls_update(phi[chunk], accel[chunk], valid[chunk], state)
        pieces.append(track)
    assert np.allclose(np.vstack(pieces), whole)
    assert state.accepted == valid.sum() == state_whole.accepted
    _, untouched = rls_update(phi, accel, np.zeros(len(accel), bool), parameter_prior())
    assert np.array_equal(untouched.theta, parameter_prior().theta)


def test_kalman_filter_recovers_mass_resistance_and_g():
    phi, accel = _drive(3)
    _, state = kalman_update(phi, accel, np.ones(len(accel), bool), parameter_prior(prior_mass_kg=9000))
    estimate = physical(state)
    assert abs(estimate.mass_kg / 12_000 - 1) < 0.01
    assert abs(estimate.c3_n_per_mps2 / 3.5 - 1) < 0.1
    assert abs(estimate.g_mps2 - G) < 0.1
    low, high = estimate.mass_ci95
    assert low < 12_000 < high
    assert (
        estimate.c3_n_per_mps2 - estimate.c3_half_width
        < 3.5
        < estimate.c3_n_per_mps2 + estimate.c3_half_width
    )


def _joint(phi, accel, level, bounds=(6000, 20_000), prior_mass_kg=9000.0, known=None) -> JointSamples:
    """Levels as given, force steps wherever the force is known (everywhere unless ``known``)."""
    t = np.arange(len(accel)) * 0.1
    known = np.ones(len(accel), bool) if known is None else known
    step_phi, step_accel = force_steps(t, phi, accel, known, prior_mass_kg)
    return JointSamples(np.asarray(level), inv_mass_bounds(*bounds), step_phi, step_accel)


def test_joint_grade_without_accelerometer_recovers_mass_and_follows_the_road():
    # The speed derivative's error on the tractor's bus: 0.02-0.026 m/s² RMS. (With 0.05 white the force
    # steps' response gate lets noise choose the steps, and the mass comes out 17 % light.)
    phi, accel = _drive(6, seconds=600, grade_known=False, noise=0.02)
    prior = parameter_prior(prior_mass_kg=9000, prior_crr=1100 / 12_000 / G, joint_grade=True)
    joint = _joint(phi, accel, np.full(len(accel), Level.ROAD_LOAD))
    track, state = joint_grade_update(phi, accel, joint, prior, JOINT_GRADE_DRIFT)
    estimate = physical(state)
    assert abs(estimate.mass_kg / 12_000 - 1) < 0.04  # from 25 % off (−2.1 % with this seed)
    assert estimate.mass_ci95[0] < 12_000 < estimate.mass_ci95[1]
    t = np.arange(0, 600, 0.1)
    true_sin = np.sin(np.arctan(0.03 * np.sin(t / 37)))
    late = t > 100
    # the random walk fast enough for real hills passes some of this white 0.05 m/s² noise
    assert math.sqrt(np.mean((track[late, 4] / G - true_sin[late]) ** 2)) < 0.006


def _cruise(seconds: float, mass: float = 12_000.0, seed: int = 9) -> tuple[np.ndarray, np.ndarray]:
    """Flat constant-speed cruise: the force just balances the road load, nothing excites the mass."""
    rng = np.random.default_rng(seed)
    n = int(seconds * 10)
    speed = np.full(n, 28.0)
    force = 1100 + 15 * speed + 3.5 * speed**2 + rng.normal(0, 30, n)
    accel = (force - 1100 - 15 * speed - 3.5 * speed**2) / mass + rng.normal(0, 0.05, n)
    return regressor(force, speed, None), accel


def test_joint_grade_on_a_flat_cruise_holds_the_prior_and_widens_never_null():
    phi, accel = _cruise(1800)
    joint = _joint(phi, accel, np.full(len(accel), Level.ROAD_LOAD))
    assert not np.isfinite(joint.step_accel).any()  # a steady cruise has no force step
    prior = parameter_prior(prior_mass_kg=9000, prior_crr=1100 / 12_000 / G, joint_grade=True)
    _, early = joint_grade_update(phi[:100], accel[:100], _slice(joint, 0, 100), prior, JOINT_GRADE_DRIFT)
    _, state = joint_grade_update(phi[100:], accel[100:], _slice(joint, 100, None), early, JOINT_GRADE_DRIFT)
    estimate = physical(state)
    assert estimate.mass_kg == pytest.approx(9000, rel=1e-9)  # held: the cruise taught it nothing
    before, after = physical(early).mass_ci95, estimate.mass_ci95
    assert math.isfinite(after[1]) and after[1] - after[0] >= before[1] - before[0]
    assert after[0] < 12_000 < after[1]  # the prior's interval, honest still


def _slice(joint: JointSamples, start: int, stop: int | None) -> JointSamples:
    return JointSamples(
        joint.level[start:stop], joint.bounds, joint.step_phi[start:stop], joint.step_accel[start:stop]
    )


def test_joint_grade_on_a_rolling_road_where_the_driver_holds_speed_keeps_an_honest_interval():
    """The force follows the grade (F = R + m·g·sin α) and the truck hardly accelerates: force changes
    that are not steps of the mass. The mass must not move toward "heavier" and its interval must keep
    the truth (the earlier filter, learning at every force step, went +15 % with a ±10 % interval)."""
    rng = np.random.default_rng(4)
    t = np.arange(0, 900, 0.1)
    speed = np.full(t.size, 20.0)
    sin_grade = 0.03 * np.sin(t / 4.0)  # a 1 %/s rolling road
    force = 1100 + 15 * speed + 3.5 * speed**2 + 12_000 * G * sin_grade
    accel = rng.normal(0, 0.02, t.size)
    phi = regressor(force, speed, None)
    prior = parameter_prior(prior_mass_kg=9000, prior_crr=1100 / 12_000 / G, joint_grade=True)
    joint = _joint(phi, accel, np.full(t.size, Level.ROAD_LOAD))
    _, state = joint_grade_update(phi, accel, joint, prior, JOINT_GRADE_DRIFT)
    low, high = physical(state).mass_ci95
    assert low < 12_000 < high and physical(state).mass_kg < 12_000


def test_joint_grade_forced_to_learn_from_nothing_stays_bounded():
    """Every noise-sized force change of the cruise let into the mass (the old filter's case, which went
    to 713 t and then null): 1/m stays in the plausible range and the interval finite throughout."""
    phi, accel = _cruise(3600)
    prior = parameter_prior(prior_mass_kg=9000, joint_grade=True)  # rolling resistance 25 % off
    step_phi, step_accel = np.full(phi.shape, np.nan), np.full(accel.shape, np.nan)
    step_phi[10:], step_accel[10:] = phi[10:] - phi[:-10], accel[10:] - accel[:-10]
    level = np.full(len(accel), Level.ROAD_LOAD)
    joint = JointSamples(level, inv_mass_bounds(6000, 20_000), step_phi, step_accel)
    track, state = joint_grade_update(phi, accel, joint, prior, JOINT_GRADE_DRIFT)
    masses = 1 / track[:, 0]
    assert np.all((masses >= 6000 - 1e-6) & (masses <= 20_000 + 1e-6))
    low, high = physical(state).mass_ci95
    assert low > 0 and math.isfinite(high) and high <= 2 * 20_000 + 1


def test_joint_grade_holds_a_learned_mass_through_driving_that_cannot_teach_it():
    phi, accel = _drive(6, seconds=600, grade_known=False)
    prior = parameter_prior(prior_mass_kg=9000, prior_crr=1100 / 12_000 / G, joint_grade=True)
    joint = _joint(phi, accel, np.full(len(accel), Level.ROAD_LOAD))
    _, learned = joint_grade_update(phi, accel, joint, prior, JOINT_GRADE_DRIFT)
    cruise_phi, cruise_accel = _cruise(1800)
    nothing = np.full(cruise_phi.shape, np.nan)
    cruise = JointSamples(np.full(len(cruise_accel), Level.GRADE), joint.bounds, nothing, nothing[:, 0])
    _, held = joint_grade_update(cruise_phi, cruise_accel, cruise, learned, JOINT_GRADE_DRIFT)
    assert physical(held).mass_kg == pytest.approx(physical(learned).mass_kg, rel=1e-9)
    width = [ci[1] - ci[0] for ci in (physical(learned).mass_ci95, physical(held).mass_ci95)]
    assert width[1] > width[0] and math.isfinite(width[1])


def test_a_pedal_step_is_a_force_step_and_a_gap_a_shift_or_a_grade_response_are_not():
    t = np.arange(30) * 0.1
    force = np.where(t < 1.0, 4000.0, 6000.0)
    accel = np.where(t < 1.0, 0.0, 2000.0 / 9000)  # the truck answers the pedal
    phi = regressor(force, np.full(30, 15.0), None)
    known = np.ones(30, bool)
    step_phi, step_accel = force_steps(t, phi, accel, known, 9000)
    stepped = np.isfinite(step_accel)
    assert stepped.sum() == 10  # the samples 0.1 to 1 s after the step
    assert step_phi[stepped, 0] == pytest.approx(2000.0)
    assert step_accel[stepped] == pytest.approx(2000.0 / 9000)
    gapped = t + np.where(t < 1.0, 0.0, 5.0)  # the step happened during a 5 s dropout
    assert not np.isfinite(force_steps(gapped, phi, accel, known, 9000)[1][10:20]).any()
    shifted = known & ~((t > 1.4) & (t < 1.6))  # the force unknown for a moment between the two ends
    assert not np.isfinite(force_steps(t, phi, accel, shifted, 9000)[1][15:25]).any()
    # The driver answering a hill: the force rises, the truck does not accelerate.
    assert not np.isfinite(force_steps(t, phi, np.zeros(30), known, 9000)[1]).any()


def test_payload_change_after_a_stop_is_adopted_and_an_unchanged_one_is_not():
    before_phi, before_accel = _drive(7, mass=12_000.0)
    valid = np.ones(len(before_accel), bool)
    for kind in ("kalman", "rls"):
        unchanged = PayloadAwareFilter(kind, parameter_prior(prior_mass_kg=12_000))
        changed = PayloadAwareFilter(kind, parameter_prior(prior_mass_kg=12_000))
        for f in (unchanged, changed):
            f.update(before_phi, before_accel, valid)
            f.parked()
        same_phi, same_accel = _drive(8, mass=12_000.0, seconds=200)
        unchanged.update(same_phi, same_accel, valid[: len(same_accel)])
        heavy_phi, heavy_accel = _drive(8, mass=16_000.0, seconds=200)
        changed.update(heavy_phi[:300], heavy_accel[:300], valid[:300])  # 30 s of excitation
        assert unchanged.changes == 0 and unchanged.candidate is None, kind
        assert changed.changes == 1, kind
        assert abs(physical(changed.state).mass_kg / 16_000 - 1) < 0.03, kind
        assert abs(physical(unchanged.state).mass_kg / 12_000 - 1) < 0.01, kind


def test_grade_filter_tracks_a_hill_through_acceleration_steps():
    rng = np.random.default_rng(5)
    t_acc = np.arange(0, 120, 0.01)
    grade = 0.04 * np.clip((t_acc - 30) / 20, 0, 1)  # flat, then up to 4 % over 20 s
    accel = np.where((t_acc // 10) % 2 == 0, 0.6, -0.3)  # sharp steps every 10 s
    speed = 10 + np.cumsum(accel) * 0.01
    specific = accel + G * np.sin(np.arctan(grade)) + rng.normal(0, 0.08, t_acc.size)
    specific = np.round(specific / 0.1) * 0.1  # VDC2 resolution
    speed_idx = np.arange(0, t_acc.size, 10)
    noisy_kmh = (speed[speed_idx] + rng.normal(0, 0.02, speed_idx.size)) * 3.6
    measured_speed = np.round(noisy_kmh * 256) / 256 / 3.6  # CCVS1 resolution
    times = np.concatenate([t_acc, t_acc[speed_idx] + 1e-6])
    values = np.concatenate([specific, measured_speed])
    is_speed = np.concatenate([np.zeros(t_acc.size, bool), np.ones(speed_idx.size, bool)])
    order = np.argsort(times, kind="stable")
    state = grade_filter_init()
    t_out, estimate, sigma, _ = grade_filter_update(times[order], values[order], is_speed[order], state)
    assert 0.0003 < sigma[-1] < 0.003  # the filter's own uncertainty is of the size of its error
    true = np.interp(t_out, t_acc, grade)
    settled = t_out > 10
    error = estimate[settled] - np.interp(t_out[settled] - 1.0, t_acc, grade)  # read one second late
    assert math.sqrt(np.mean(error**2)) < 0.002  # 0.2 % grade RMS through the steps
    assert abs(estimate[-1] - true[-1]) < 0.002


def test_the_grade_trend_filter_follows_a_ramp_without_the_plain_filters_lag():
    """Read as it runs, at the instant it is published: the trend filter is nearer the road on a ramp."""
    rng = np.random.default_rng(9)
    t_acc = np.arange(0, 90, 0.01)
    grade = 0.08 * np.clip((t_acc - 30) / 30, 0, 1)  # up to 8 % over 30 s, as into a tactical hill
    accel = np.where((t_acc // 8) % 2 == 0, 0.4, -0.2)
    speed = 8 + np.cumsum(accel) * 0.01
    specific = np.round((accel + G * np.sin(np.arctan(grade)) + rng.normal(0, 0.08, t_acc.size)) / 0.1) * 0.1
    speed_idx = np.arange(0, t_acc.size, 10)
    measured = np.round((speed[speed_idx] + rng.normal(0, 0.02, speed_idx.size)) * 3.6 * 256) / 256 / 3.6
    times = np.concatenate([t_acc, t_acc[speed_idx] + 1e-6])
    order = np.argsort(times, kind="stable")
    values = np.concatenate([specific, measured])[order]
    is_speed = np.concatenate([np.zeros(t_acc.size, bool), np.ones(speed_idx.size, bool)])[order]
    t_out, plain, _, _ = grade_filter_update(times[order], values, is_speed, grade_filter_init())
    _, trend, sigma, _ = grade_trend_update(times[order], values, is_speed, grade_trend_init())
    ramp = (t_out > 35) & (t_out < 60)
    true = np.interp(t_out[ramp], t_acc, grade)
    plain_rms = math.sqrt(np.mean((plain[ramp] - true) ** 2))
    trend_rms = math.sqrt(np.mean((trend[ramp] - true) ** 2))
    assert trend_rms < 0.5 * plain_rms and trend_rms < 0.003
    assert np.all(np.isfinite(sigma[t_out > 1])) and sigma[-1] < 0.01


def test_friction_curve_interpolates_between_whole_percent_steps():
    curve = FrictionCurve()
    rpm = np.linspace(700, 2500, 60)
    exact = 5.0 + 0.004 * (rpm - 700)
    for r, f in zip(rpm, np.round(exact), strict=True):
        curve.add(float(r), float(f))
    assert abs(curve.at(1234.0) - (5.0 + 0.004 * 534)) < 0.15  # far finer than the 1 % reports


def test_inclinometer_offset_converges_to_the_mounting_offset():
    rng = np.random.default_rng(9)
    state = InclinometerOffset()
    for i in range(3000):  # 300 s at 10 Hz over a rolling road
        t = 0.1 * i
        pitch = 2.0 * math.sin(t / 40)
        specific = G * math.sin(math.radians(pitch)) + 0.12 + rng.normal(0, 0.02)
        state = inclinometer_update(state, t, specific, pitch + rng.normal(0, 0.05))
    assert abs(state.offset_mps2 - 0.12) < 0.005


def test_rolling_resistance_reference_splits_offset_from_drag():
    crr = 0.010
    offset, sigma = offset_from_rolling_resistance(crr * G - 0.08, 1e-6, crr, 0.0005)
    assert abs(offset - 0.08) < 0.003 and sigma < 0.006
    # An uncertain C1/m says less about the offset: the estimate stays nearer its prior of zero.
    vague, vague_sigma = offset_from_rolling_resistance(crr * G - 0.08, 0.1**2, crr, 0.002)
    assert abs(vague) < 0.5 * 0.08 and vague_sigma > 3 * sigma


def test_orientation_check_flags_a_backwards_accelerometer_only():
    rng = np.random.default_rng(11)
    accel = rng.normal(0, 0.5, 2000)
    grade_part = G * 0.03 * np.sin(np.arange(2000) / 300)
    for sign, expected in ((1.0, False), (-1.0, True)):
        state = OrientationCheck()
        for a, g in zip(accel, grade_part, strict=True):
            state = orientation_update(state, float(a), sign * float(a + g) + rng.normal(0, 0.1))
        assert misoriented(state) is expected


def test_a_tractive_gain_scales_the_mass_and_its_uncertainty_widens_the_interval():
    state = parameter_prior(prior_mass_kg=10_000.0, mass_uncertainty=0.01)
    plain = physical(state)
    scaled = physical(state, gain=1.1)
    assert scaled.mass_kg == pytest.approx(1.1 * plain.mass_kg)
    assert scaled.c1_n == pytest.approx(1.1 * plain.c1_n)
    unsure = physical(state, gain=1.1, gain_sigma=0.05)
    assert unsure.mass_kg == pytest.approx(scaled.mass_kg)
    low, high = unsure.mass_ci95
    # ±1.96 of the two relative sigmas (1 % and 5 %) in quadrature
    assert high / unsure.mass_kg - 1 > 0.1 > 1 - low / unsure.mass_kg > 0.08
    assert scaled.mass_ci95[1] / scaled.mass_kg - 1 < 0.03
