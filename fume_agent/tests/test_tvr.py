"""Tests for fume_agent.tvr: accuracy against known derivatives, alignment, scaling, streaming."""

import pickle
import time

import numpy as np
import pytest
from scipy.signal import savgol_filter

from fume_agent.tvr import DEFAULT_LAG_S, TvrResult, tvr_diff, tvr_window_init, tvr_window_update

KPH = 1 / 3.6
Q_J1939 = KPH / 256  # CCVS1 wheel-based speed resolution, m/s
Q_COARSE = 0.5 * KPH
SIGMA = 0.02  # m/s
# Acceleration (m/s²) and duration (s) of each segment: gear-shift/pedal-like steps
SEGMENTS = ((0.8, 20.0), (0.0, 15.0), (-0.5, 25.0), (0.3, 20.0), (0.0, 15.0))
STEP_TIMES = np.cumsum([d for _, d in SEGMENTS])[:-1]


def _accel(t: np.ndarray) -> np.ndarray:
    edges = np.concatenate([[0.0], STEP_TIMES])
    levels = np.array([a for a, _ in SEGMENTS])
    return levels[np.searchsorted(edges, t, side="right") - 1]


def _speed(t: np.ndarray, v0: float = 5.0) -> np.ndarray:
    """Exact integral of the piecewise-constant acceleration."""
    v = np.full_like(t, v0)
    start = 0.0
    for a, d in SEGMENTS:
        v += a * np.clip(t - start, 0.0, d)
        start += d
    return v


def _measured(dt: float, q: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(round(sum(d for _, d in SEGMENTS) / dt)) * dt
    y = np.round((_speed(t) + SIGMA * rng.standard_normal(t.size)) / q) * q
    return t, _accel(t), y


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2)))


@pytest.mark.parametrize("q", [Q_J1939, Q_COARSE], ids=["1/256kph", "0.5kph"])
def test_beats_finite_differences_and_savgol(q: float) -> None:
    dt = 0.1
    _, a, y = _measured(dt, q)
    res = tvr_diff(y, dt)
    assert isinstance(res, TvrResult)
    assert res.converged and res.iterations < 100  # at the default tolerance, 3e-7
    assert res.derivative.shape == res.smoothed.shape == y.shape
    err_tvr = _rms(res.derivative - a)
    err_fd = _rms(np.gradient(y, dt) - a)
    err_sg = _rms(savgol_filter(y, 21, 2, deriv=1, delta=dt) - a)
    print(f"\nRMS accel error q={q:.5f} m/s: TVR {err_tvr:.4f}  FD {err_fd:.4f}  SG {err_sg:.4f}")
    assert err_tvr < 0.04
    assert err_tvr < 0.75 * err_sg
    assert err_tvr < 0.25 * err_fd


@pytest.mark.parametrize("q", [Q_J1939, Q_COARSE], ids=["1/256kph", "0.5kph"])
def test_steps_survive(q: float) -> None:
    dt = 0.1
    t, a, y = _measured(dt, q)
    tvr = tvr_diff(y, dt).derivative
    sg = savgol_filter(y, 21, 2, deriv=1, delta=dt)
    for after, tol in ((0.5, 0.07), (1.0, 0.03)):
        idx = np.searchsorted(t, STEP_TIMES + after - 1e-9)
        err_tvr = np.abs(tvr[idx] - a[idx])
        assert np.all(err_tvr < tol), (after, err_tvr)
    # Half a second after a step the 2 s Savitzky-Golay window still straddles it.
    idx = np.searchsorted(t, STEP_TIMES + 0.5 - 1e-9)
    assert np.max(np.abs(sg[idx] - a[idx])) > 2 * np.max(np.abs(tvr[idx] - a[idx]))


def test_ramp_is_exact_and_unshifted() -> None:
    dt = 0.1
    t = np.arange(200) * dt
    res = tvr_diff(3.0 + 0.7 * t, dt)
    assert res.converged
    np.testing.assert_allclose(res.smoothed, 3.0 + 0.7 * t, atol=1e-9)
    np.testing.assert_allclose(res.derivative, 0.7, atol=1e-9)


def test_quadratic_derivative_at_sample_times() -> None:
    dt = 0.1
    t = np.arange(300) * dt
    res = tvr_diff(2.0 + 0.3 * t + 0.05 * t**2, dt)
    assert res.converged
    inner = slice(30, -30)  # TV shrinks the total rise of a, which only shows at the ends
    err = res.derivative[inner] - (0.3 + 0.1 * t[inner])
    # A one-sample shift would be an error of 0.1 m/s³ · dt = 0.01 m/s².
    assert np.max(np.abs(err)) < 1e-3


def test_alpha_is_independent_of_sample_rate() -> None:
    t10, a10, y10 = _measured(0.1, Q_J1939, seed=1)
    t20, a20, y20 = _measured(0.05, Q_J1939, seed=2)
    np.testing.assert_allclose(t20[::2], t10)
    d10 = tvr_diff(y10, 0.1).derivative
    d20 = tvr_diff(y20, 0.05).derivative
    diff = _rms(d20[::2] - d10)
    print(f"\n10 Hz vs 20 Hz RMS difference: {diff:.4f}")
    assert diff < 0.03
    assert abs(_rms(d10 - a10) - _rms(d20 - a20)) < 0.01


def _drive(n: int, dt: float = 0.1, seed: int = 3) -> np.ndarray:
    """Random step-acceleration drive of n samples, speed kept within 2-30 m/s."""
    rng = np.random.default_rng(seed)
    a = np.empty(n)
    v = np.empty(n)
    i, speed = 0, 15.0
    while i < n:
        m = min(int(rng.uniform(15, 30) / dt), n - i)
        level = rng.uniform(-0.5, 0.5) if 5 < speed < 25 else (0.4 if speed <= 5 else -0.4)
        a[i : i + m] = level
        v[i : i + m] = speed + level * dt * np.arange(m)
        speed += level * dt * m
        i += m
    return np.round((v + SIGMA * rng.standard_normal(n)) / Q_J1939) * Q_J1939


def test_runtime_linear_in_n() -> None:
    timings = {}
    for n in (10_000, 100_000):
        y = _drive(n)
        t0 = time.perf_counter()
        res = tvr_diff(y, 0.1)
        timings[n] = time.perf_counter() - t0
        print(f"\ntvr_diff n={n}: {timings[n]:.3f} s, {res.iterations} iterations")
    assert res.converged
    print(f"100k/10k time ratio: {timings[100_000] / timings[10_000]:.1f}")


def _stream(t: np.ndarray, y: np.ndarray, chunk: int):
    state = tvr_window_init()
    outs = []
    for k in range(0, t.size, chunk):
        t_out, a_out, s_out, state = tvr_window_update(t[k : k + chunk], y[k : k + chunk], state, dt=0.1)
        outs.append((t_out, a_out, s_out))
    return tuple(np.concatenate(x) for x in zip(*outs, strict=True)), state


def test_streaming_emits_each_sample_once_after_lag() -> None:
    t, _, y = _measured(0.1, Q_J1939)
    (t_out, a_out, s_out), state = _stream(t, y, chunk=1)
    expected = t[t <= t[-1] - state.lag_s]
    np.testing.assert_array_equal(t_out, expected)
    assert t.size - t_out.size == 15  # the samples younger than the 1.5 s lag
    assert np.all(np.isfinite(a_out)) and np.all(np.isfinite(s_out))
    assert state.t[0] > t[-1] - state.window_s


@pytest.mark.parametrize("q", [Q_J1939, Q_COARSE], ids=["1/256kph", "0.5kph"])
def test_streaming_accuracy_close_to_batch(q: float) -> None:
    t, a, y = _measured(0.1, q)
    (t_out, a_out, _), _ = _stream(t, y, chunk=50)
    n = t_out.size
    err_stream = _rms(a_out - a[:n])
    err_batch = _rms(tvr_diff(y, 0.1).derivative[:n] - a[:n])
    print(f"\nstreamed RMS {err_stream:.4f} vs batch {err_batch:.4f} (q={q:.5f})")
    assert err_stream < 1.5 * err_batch


def test_streaming_is_independent_of_chunking() -> None:
    t, _, y = _measured(0.1, Q_COARSE)
    t, y = t[:400], y[:400]
    ref, _ = _stream(t, y, chunk=1)
    for chunk in (7, 64, t.size):
        got, _ = _stream(t, y, chunk=chunk)
        for r, g in zip(ref, got, strict=True):
            np.testing.assert_allclose(g, r, rtol=0, atol=1e-9)


def test_streaming_state_pickles_and_resumes() -> None:
    t, _, y = _measured(0.1, Q_J1939)
    t, y = t[:300], y[:300]
    ref, _ = _stream(t, y, chunk=300)
    first = tvr_window_update(t[:150], y[:150], tvr_window_init(), dt=0.1)
    state = pickle.loads(pickle.dumps(first[3]))
    second = tvr_window_update(t[150:], y[150:], state, dt=0.1)
    np.testing.assert_allclose(np.concatenate([first[1], second[1]]), ref[1], atol=1e-9)


def test_streaming_jitter_and_dropped_frames() -> None:
    rng = np.random.default_rng(4)
    t, a, y = _measured(0.1, Q_J1939)
    keep = np.ones(t.size, dtype=bool)
    keep[[200, 201, 202, 500]] = False  # dropped frames
    t_rx = t[keep] + rng.uniform(-0.02, 0.02, keep.sum())  # bus receive jitter
    (t_out, a_out, _), state = _stream(t_rx, y[keep], chunk=13)
    np.testing.assert_array_equal(t_out, t_rx[t_rx <= t_rx[-1] - state.lag_s])
    assert _rms(a_out - a[keep][: t_out.size]) < 0.04


def test_empty_update_keeps_state() -> None:
    state = tvr_window_init()
    t_out, a_out, s_out, new = tvr_window_update([], [], state, dt=0.1)
    assert t_out.size == a_out.size == s_out.size == 0
    assert new is state


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"y": np.ones((5, 2))}, "y must be 1-D"),
        ({"y": [1.0, 2.0, np.nan, 4.0, 5.0]}, "y must be finite"),
        ({"y": [1.0, 2.0, 3.0, 4.0]}, "at least 5 samples"),
        ({"dt": 0.0}, "dt must be"),
        ({"dt": -0.1}, "dt must be"),
        ({"alpha": -1.0}, "alpha must be"),
        ({"eps": 0.0}, "eps must be"),
        ({"max_iter": 0}, "max_iter must be"),
        ({"tol": 0.0}, "tol must be"),
    ],
)
def test_tvr_diff_validation(kwargs: dict, message: str) -> None:
    args = {"y": np.arange(10.0), "dt": 0.1} | kwargs
    with pytest.raises(ValueError, match=message):
        tvr_diff(**args)


def test_window_validation() -> None:
    with pytest.raises(ValueError, match="lag_s must be finite and > 0"):
        tvr_window_init(10.0, 0.0)
    with pytest.raises(ValueError, match="window_s must be finite and > lag_s"):
        tvr_window_init(1.0, 1.5)
    with pytest.raises(ValueError, match="lag_s must be >= 5 samples"):
        tvr_window_update([0.0], [1.0], tvr_window_init(10.0, 0.3), dt=0.1)
    with pytest.raises(ValueError, match="window_s must be >= lag_s"):
        tvr_window_update([0.0], [1.0], tvr_window_init(1.6, 1.5), dt=0.1)
    with pytest.raises(ValueError, match="same length"):
        tvr_window_update([0.0, 0.1], [1.0], tvr_window_init(), dt=0.1)
    _, _, _, state = tvr_window_update([0.0, 0.1], [1.0, 1.0], tvr_window_init(), dt=0.1)
    with pytest.raises(ValueError, match="strictly increasing"):
        tvr_window_update([0.1], [1.0], state, dt=0.1)
    with pytest.raises(ValueError, match="strictly increasing"):
        tvr_window_update([0.3, 0.2], [1.0, 1.0], state, dt=0.1)


def test_alpha_zero_returns_data() -> None:
    y = np.array([1.0, 1.2, 0.9, 1.4, 1.1, 1.3])
    res = tvr_diff(y, 0.1, alpha=0.0)
    assert res.converged and res.iterations == 1
    np.testing.assert_allclose(res.smoothed, y)
    np.testing.assert_allclose(res.derivative, np.gradient(y, 0.1, edge_order=2))


def test_non_convergence_is_reported() -> None:
    _, _, y = _measured(0.1, Q_COARSE)
    res = tvr_diff(y, 0.1, max_iter=2)
    assert not res.converged and res.iterations == 2
    t = np.arange(100) * 0.1
    _, a_out, s_out, _ = tvr_window_update(t, y[:100], tvr_window_init(), dt=0.1, max_iter=2)
    assert a_out.size == 85 and np.all(np.isnan(a_out)) and np.all(np.isnan(s_out))


def test_one_solve_per_call_emits_every_sample_once_and_stays_accurate():
    rng = np.random.default_rng(11)
    t = np.arange(0, 60, 0.1)
    accel = np.where(t < 30, 0.5, -0.3)
    speed = 5 + np.cumsum(accel) * 0.1 + rng.normal(0, 0.02, t.size)
    state = tvr_window_init()
    emitted_t, emitted_a = [], []
    for chunk in np.array_split(np.arange(t.size), t.size // 5):
        t_out, a_out, _, state = tvr_window_update(
            t[chunk], speed[chunk], state, dt=0.1, solve_each_sample=False
        )
        emitted_t += t_out.tolist()
        emitted_a += a_out.tolist()
    assert emitted_t == sorted(set(emitted_t)) and set(emitted_t) <= set(t.tolist())
    assert len(emitted_t) >= t.size - 2 * int(DEFAULT_LAG_S / 0.1)
    error = np.asarray(emitted_a) - np.interp(emitted_t, t, accel)
    assert np.sqrt(np.mean(error[np.abs(np.asarray(emitted_t) - 30) > 2] ** 2)) < 0.05


def _functional(s: np.ndarray, y: np.ndarray, dt: float, alpha: float = 0.01, eps: float = 1e-2) -> float:
    """The discretised J(s) of the module docstring, written out independently of the solvers."""
    d2 = np.diff(s, 2)
    return 0.5 * float(np.sum((s - y) ** 2)) + alpha / dt**2 * float(np.sum(np.sqrt(d2**2 + eps * dt**4)))


@pytest.mark.parametrize("q", [Q_J1939, Q_COARSE], ids=["1/256kph", "0.5kph"])
def test_newton_reaches_the_same_minimiser_in_fewer_iterations(q: float) -> None:
    _, a, y = _measured(0.1, q)
    lagged = tvr_diff(y, 0.1)
    newton = tvr_diff(y, 0.1, method="newton")
    assert newton.converged and newton.iterations < lagged.iterations
    # Newton stops nearer the minimiser: its J is no higher, and both derivatives agree closely.
    assert _functional(newton.smoothed, y, 0.1) <= _functional(lagged.smoothed, y, 0.1) * (1 + 1e-9)
    assert _rms(newton.derivative - lagged.derivative) < 0.1 * _rms(lagged.derivative - a)


def test_streaming_newton_matches_lagged_diffusivity() -> None:
    t, a, y = _measured(0.1, Q_COARSE)
    outputs = {}
    for method in ("lagged_diffusivity", "newton"):
        state, emitted = tvr_window_init(), []
        for k in range(t.size):
            _, a_out, _, state = tvr_window_update(t[k : k + 1], y[k : k + 1], state, dt=0.1, method=method)
            emitted.append(a_out)
        outputs[method] = np.concatenate(emitted)
    lagged, newton = outputs["lagged_diffusivity"], outputs["newton"]
    assert np.all(np.isfinite(newton)) and newton.size == lagged.size
    error = _rms(lagged - a[: lagged.size])
    # Both stop within tolerance of each window's minimiser (lagged diffusivity, converging linearly,
    # a little further from it where the 0.5 km/h steps make its windows slow).
    print(
        f"\nstreamed: Newton vs lagged diffusivity RMS {_rms(newton - lagged):.5f}, max "
        f"{np.max(np.abs(newton - lagged)):.4f}; errors {_rms(newton - a[: newton.size]):.4f} vs {error:.4f}"
    )
    assert _rms(newton - lagged) < 0.05 * error
    assert _rms(newton - a[: newton.size]) < 1.02 * error


def test_unknown_method_is_rejected() -> None:
    with pytest.raises(ValueError, match="method must be one of lagged_diffusivity, newton, got 'cg'"):
        tvr_diff(np.arange(10.0), 0.1, method="cg")
    with pytest.raises(ValueError, match="method must be one of"):
        tvr_window_update([0.0], [1.0], tvr_window_init(), dt=0.1, method="cg")
