"""Total-variation regularized differentiation of vehicle speed (Chartrand's TVR).

The acceleration ``a = ds/dt`` of a denoised speed ``s`` is obtained from measured speed ``y``
(``n`` samples, period ``dt``) by minimising the continuous-time functional

    J(s) = 1/2 ∫ (s - y)² dt + α ∫ |da/dt| dt,

i.e. least-squares fidelity to the speed plus the total variation of the acceleration, so the
estimate is piecewise smooth but keeps steps (gear shifts, pedal steps).  Posing it on the
integrated signal (the speed) rather than on ``a`` makes each lagged-diffusivity step an exact
symmetric pentadiagonal solve, O(n) per iteration.  Discretised with the second difference
``D2`` (``D2 s ≈ dt² da/dt``) and divided by ``dt``:

    1/2 Σ (s_i - y_i)² + (α/dt²) Σ_j sqrt((D2 s)_j² + ε dt⁴),

and each iteration solves ``(I + (α/dt²) D2ᵀ W D2) s_{k+1} = y`` with
``W = diag(1/sqrt((D2 s_k)² + ε dt⁴))``.

Units: ``y``, ``s`` in m/s; ``dt`` in s; ``α`` in m·s (= (m/s)²·s per m/s² of acceleration
variation), so a given α means the same at any sample rate or record length; ``ε`` in (m/s³)²
(jerks well below sqrt(ε) are smoothed quadratically rather than as total variation).

Defaults, measured on the test signal of ``tests/test_tvr.py`` (acceleration steps
0.8/0/-0.5/0.3/0 m/s² over 95 s, 10 Hz, σ = 0.02 m/s noise; RMS derivative error in m/s²):

    quantisation   finite diff.   Savitzky-Golay 2 s, p2   TVR batch   TVR streamed (10 s, lag 1.5 s)
    1/256 km/h        0.141              0.047               0.027          0.027
    0.5 km/h          0.306              0.049               0.030          0.030

0.5 s after each step TVR is within 0.03-0.05 m/s² of the new level, Savitzky-Golay 0.06-0.14.
α = 0.01 m·s with ε = 1e-2 (m/s³)² is the compromise between pure steps and smooth
acceleration (0.8 m/s² sine, 30 s period, where TVR matches Savitzky-Golay: 0.007 / 0.014):
α = 0.003 is ~10 % better on steps at 1/256 km/h but ~55 % worse on the sine, α = 0.03 the
reverse (+20 % steps, -30 % sine); ε = 1e-3 gains ~10 % on steps, loses ~70 % on the sine and
needs more iterations (figures above at the earlier tolerance of 1e-6).  ``tvr_diff`` takes
≈ 0.2 s on 100 000 samples of a random step-acceleration drive at the default tolerance (23
iterations of ≈ 8 ms, 2-core dev machine; ``python -m tools.benchmarks.tvr_speed``).

Streaming RMS error versus lag (1/256 km/h; 0.5 km/h in brackets): 0.5 s → 0.039 (0.041),
1.0 s → 0.029 (0.032), 1.5 s → 0.027 (0.030), 2.0 s → 0.027 (0.030), identical for 10, 15 and
20 s windows.  Defaults: 10 s window, 1.5 s lag: a sample is emitted with the first sample that
is at least 1.5 s (data time) newer, so the latency is lag_s to lag_s + dt, at ≈ 1 ms of CPU
per 10 Hz sample.
"""

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import get_lapack_funcs

DEFAULT_ALPHA = 0.01  # m·s
DEFAULT_EPS = 1e-2  # (m/s³)²
# Lagged diffusivity converges linearly: stopping at a relative update of 1e-6 leaves the derivative
# 7 % (RMS) worse than the exact minimiser's on 100,000 samples of 10 Hz speed; 3e-7 is within 4 %
# in 23 iterations, 0.2 s (python -m tools.benchmarks.tvr_speed).
DEFAULT_TOL = 3e-7
ABSOLUTE_SCALE = 1.0  # in the unit of y (m/s for speed): the stopping rule's floor for signals near zero
DEFAULT_WINDOW_S = 10.0
DEFAULT_LAG_S = 1.5
Method = Literal["lagged_diffusivity", "newton"]
_MIN_SAMPLES = 5  # below this the second-order end formulas and D2 have nothing to act on


@dataclass(frozen=True)
class TvrResult:
    derivative: np.ndarray  # a (m/s²), same length as y, at the input sample instants
    smoothed: np.ndarray  # s (m/s)
    iterations: int
    converged: bool


def _check_params(dt: float, alpha: float, eps: float, max_iter: int, tol: float) -> None:
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite positive sample period in s, got {dt}")
    if not (np.isfinite(alpha) and alpha >= 0):
        raise ValueError(f"alpha must be finite and >= 0, got {alpha}")
    if not (np.isfinite(eps) and eps > 0):
        raise ValueError(f"eps must be finite and > 0, got {eps}")
    if max_iter < 1:
        raise ValueError(f"max_iter must be >= 1, got {max_iter}")
    if not tol > 0:
        raise ValueError(f"tol must be > 0, got {tol}")


def _check_method(method: str) -> None:
    if method not in _ITERATIONS:
        raise ValueError(f"method must be one of {', '.join(_ITERATIONS)}, got {method!r}")


def _gradient_at(s: np.ndarray, index: np.ndarray, dt: float) -> np.ndarray:
    """``np.gradient(s, dt, edge_order=2)[index]`` without computing the rest."""
    inner = np.clip(index, 1, s.size - 2)
    result = (s[inner + 1] - s[inner - 1]) / (2.0 * dt)
    first, last = index == 0, index == s.size - 1
    if first.any():
        result[first] = (-1.5 * s[0] + 2.0 * s[1] - 0.5 * s[2]) / dt
    if last.any():
        result[last] = (0.5 * s[-3] - 2.0 * s[-2] + 1.5 * s[-1]) / dt
    return result


def _as_signal(name: str, x: ArrayLike) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (no NaN/inf)")
    return arr


def tvr_diff(
    y: ArrayLike,
    dt: float,
    alpha: float = DEFAULT_ALPHA,
    eps: float = DEFAULT_EPS,
    max_iter: int = 200,
    tol: float = DEFAULT_TOL,
    initial: ArrayLike | None = None,
    progress: Callable[[int, float], None] | None = None,
    method: Method = "lagged_diffusivity",
) -> TvrResult:
    """TV-regularized derivative of uniformly sampled ``y`` (period ``dt`` s).

    Iterates from ``s_0 = initial`` (default ``y``; a previous window's solution is a far better
    start, which the streaming variant uses; ``progress(iteration, relative_change)`` is called after
    each iteration, for long batch runs) until ``‖s_{k+1} - s_k‖ <= tol ‖s_{k+1}‖`` or ``max_iter``;
    ``converged`` is False in the latter case and the last iterate is returned.  ``method``:

    - ``"lagged_diffusivity"`` (Chartrand's): each step solves ``(I + c D2ᵀ W D2) s = y``. Every step
      lowers J from any start, but convergence is linear, slow where the jerk is near sqrt(ε).
    - ``"newton"``: the same functional's exact Hessian ``I + c D2ᵀ W³ε D2`` (pentadiagonal too)
      with a backtracking line search. Quadratic near the minimiser: from a warm start it needs a
      tenth of the tail iterations of lagged diffusivity, at ~1.6 times the cost of each.

    The derivative is ``np.gradient(s, dt, edge_order=2)``: centred inside, second-order one-sided
    at the ends, so it is aligned with the input samples.
    """
    y = _as_signal("y", y)
    if y.size < _MIN_SAMPLES:
        raise ValueError(f"y needs at least {_MIN_SAMPLES} samples, got {y.size}")
    _check_params(dt, alpha, eps, max_iter, tol)
    _check_method(method)
    s = y if initial is None else _as_signal("initial", initial)
    if s.size != y.size:
        raise ValueError(f"initial must have the length of y ({y.size}), got {s.size}")
    s, iterations, converged = _ITERATIONS[method](y, s, alpha / dt**2, eps * dt**4, max_iter, tol, progress)
    return TvrResult(np.gradient(s, dt, edge_order=2), s, iterations, converged)


class _Pentadiagonal:
    """``I + D2ᵀ diag(w) D2`` in LAPACK's lower band storage, refilled in place for each new ``w``.

    D2ᵀ W D2 = Σ_j w_j v_j v_jᵀ with v_j = e_j - 2 e_{j+1} + e_{j+2}: diagonal 1 + w_i + 4 w_{i-1} +
    w_{i-2} (added in that order), first sub-diagonal -2 (w_i + w_{i-1}), second w_i. With ``w``
    padded by two zeros either side each band is a sum of whole shifted copies: fewer array
    operations on the short windows of the streaming variant than adding into slices, and bit for
    bit the same (adding a zero pad and scaling by a power of two are exact).
    """

    def __init__(self, y: np.ndarray) -> None:
        # LAPACK's banded Cholesky solver straight away: scipy's solveh_banded wrapper costs more
        # than the O(n) solve itself on short windows. Fortran order, or f2py copies ``ab`` each call.
        (self._pbsv,) = get_lapack_funcs(("pbsv",), (y,))
        self._ab = np.zeros((3, y.size), order="F")  # rows: diagonal, sub-diagonals (tails stay zero)
        self._padded = np.zeros(y.size + 2)
        self.w = self._padded[2:-2]  # write the weights here, then solve

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        padded, ab = self._padded, self._ab
        diagonal, first = ab[0], ab[1, :-1]
        np.add(padded[2:], 1.0, out=diagonal)
        diagonal += 4.0 * padded[1:-1]
        diagonal += padded[:-2]
        np.add(padded[2:-1], padded[1:-2], out=first)
        first *= -2.0
        ab[2, :-2] = self.w
        _, x, info = self._pbsv(ab, rhs, lower=1)
        if info != 0:  # cannot happen for an SPD matrix; guards against a NaN sneaking in
            raise np.linalg.LinAlgError(f"banded Cholesky failed (info={info})")
        return x


def _relative_change_sq(step_sq: float, s: np.ndarray) -> float:
    # Relative to the signal, but never to less than ABSOLUTE_SCALE per sample: a truck at rest has
    # s ≈ 0, where a purely relative rule could never be met. numpy's own reductions, not `@`:
    # OpenBLAS threads a long dot product, and its idle threads then spin through the single-threaded
    # banded solve, doubling the CPU time on 100k samples. (np.add.reduce, here and in the iterations,
    # skips the Python wrapper of ``.sum()``: a measurable share of a 100-sample window's solve.)
    return step_sq / max(np.add.reduce(np.square(s)), s.size * ABSOLUTE_SCALE**2)


_Iteration = Callable[
    [np.ndarray, np.ndarray, float, float, int, float, Callable[[int, float], None] | None],
    tuple[np.ndarray, int, bool],
]


def _lagged_diffusivity(
    y: np.ndarray,
    s: np.ndarray,
    c: float,
    e: float,
    max_iter: int,
    tol: float,
    progress: Callable[[int, float], None] | None,
) -> tuple[np.ndarray, int, bool]:
    matrix = _Pentadiagonal(y)
    for k in range(1, max_iter + 1):
        d2 = s[2:] - 2.0 * s[1:-1] + s[:-2]
        np.divide(c, np.sqrt(d2 * d2 + e), out=matrix.w)
        s_new = matrix.solve(y)
        change_sq = _relative_change_sq(np.add.reduce(np.square(s_new - s)), s_new)
        s = s_new
        if progress is not None:
            progress(k, change_sq**0.5)
        if change_sq <= tol * tol:
            return s, k, True
    return s, max_iter, False


_ARMIJO = 0.25  # accept a step that achieves this share of the decrease its slope promises
_MIN_STEP = 2.0**-30


def _newton(
    y: np.ndarray,
    s: np.ndarray,
    c: float,
    e: float,
    max_iter: int,
    tol: float,
    progress: Callable[[int, float], None] | None,
) -> tuple[np.ndarray, int, bool]:
    matrix = _Pentadiagonal(y)
    padded_q = np.zeros(y.size + 2)  # c·(D2 s)/r, padded as the weights are, for D2ᵀ q
    q = padded_q[2:-2]
    d2 = s[2:] - 2.0 * s[1:-1] + s[:-2]
    root = np.sqrt(d2 * d2 + e)
    objective = 0.5 * np.add.reduce(np.square(s - y)) + c * np.add.reduce(root)
    for k in range(1, max_iter + 1):
        np.divide(d2, root, out=q)
        q *= c
        gradient = s - y
        gradient += padded_q[2:]
        gradient -= 2.0 * padded_q[1:-1]
        gradient += padded_q[:-2]
        np.divide(c * e, root * root * root, out=matrix.w)
        step = matrix.solve(gradient)
        slope = np.add.reduce(gradient * step)  # the decrease a full step promises to first order
        length = 1.0
        while True:
            s_new = s - length * step
            d2_new = s_new[2:] - 2.0 * s_new[1:-1] + s_new[:-2]
            root_new = np.sqrt(d2_new * d2_new + e)
            objective_new = 0.5 * np.add.reduce(np.square(s_new - y)) + c * np.add.reduce(root_new)
            if objective_new <= objective - _ARMIJO * length * slope or length < _MIN_STEP:
                break
            length *= 0.5
        change_sq = _relative_change_sq(length * length * np.add.reduce(np.square(step)), s_new)
        s, d2, root, objective = s_new, d2_new, root_new, objective_new
        if progress is not None:
            progress(k, change_sq**0.5)
        if change_sq <= tol * tol:
            return s, k, True
    return s, max_iter, False


_ITERATIONS: dict[str, _Iteration] = {"lagged_diffusivity": _lagged_diffusivity, "newton": _newton}


@dataclass(frozen=True)
class TvrWindowState:
    """Sliding-window state: the last ``window_s`` seconds on the uniform grid.

    ``measured`` is False for grid points bridged over dropped frames; those are used in the
    solve but never emitted.  ``s`` holds the latest solve's smoothed speed at each grid point
    (NaN before the first), the warm start of the next solve.  ``t_emitted`` is the time of the
    last emitted sample.
    """

    window_s: float
    lag_s: float
    t: np.ndarray
    y: np.ndarray
    measured: np.ndarray
    s: np.ndarray
    t_emitted: float


def tvr_window_init(window_s: float = DEFAULT_WINDOW_S, lag_s: float = DEFAULT_LAG_S) -> TvrWindowState:
    """Empty streaming state; every sample will be emitted ``lag_s`` seconds after it arrives."""
    if not (np.isfinite(lag_s) and lag_s > 0):
        raise ValueError(f"lag_s must be finite and > 0, got {lag_s}")
    if not (np.isfinite(window_s) and window_s > lag_s):
        raise ValueError(f"window_s must be finite and > lag_s ({lag_s}), got {window_s}")
    empty = np.empty(0)
    return TvrWindowState(window_s, lag_s, empty, empty, np.empty(0, dtype=bool), empty, -np.inf)


def tvr_window_update(
    t: ArrayLike,
    y: ArrayLike,
    state: TvrWindowState,
    *,
    dt: float,
    alpha: float = DEFAULT_ALPHA,
    eps: float = DEFAULT_EPS,
    max_iter: int = 200,
    tol: float = DEFAULT_TOL,
    solve_each_sample: bool = True,
    method: Method = "lagged_diffusivity",
) -> tuple[np.ndarray, np.ndarray, np.ndarray, TvrWindowState]:
    """Append samples, return ``(t_out, a_out, s_out, new_state)`` for samples now ``lag_s`` old.

    Samples are placed on a uniform grid of period ``dt``: each one lands ``round(Δt/dt)``
    (at least 1) slots after its predecessor, so receive-time jitter below dt/2 is ignored (the
    ECU samples on its own schedule, bus jitter only delays the frame) and dropped frames are
    bridged by linear interpolation; this is meant for short dropouts, after a long outage start
    again from ``tvr_window_init``.  For every new grid point TVR is re-solved on the grid points
    of the preceding ``window_s`` seconds, and samples that have just become ``lag_s`` old are
    emitted from that solve, so the output depends only on the data, not on how it is chunked
    into calls.  ``t_out`` are the input times; a window whose solve did not converge emits NaN
    rather than an unconverged estimate.  Window solves are cheap, and a few (on 0.5 km/h
    quantisation ~15 %) need 50-65 iterations, hence the cap of 200.

    ``solve_each_sample=False`` solves once per call, on the window ending at its newest sample,
    and emits every sample due by then from that one solve: a call of k samples costs one solve
    instead of k, and each sample is emitted with at least ``lag_s`` (up to ``lag_s`` plus the
    call's span) of data after it. The output then depends on how samples are batched, which is
    deterministic for a caller that batches by count, as the agent does.

    ``method`` is ``tvr_diff``'s; ``"newton"`` bounds the tail of the solve time from these warm
    starts (p99 61 → 9 iterations on a live LMTV run, at the pipeline's α = 0.001).
    """
    t = _as_signal("t", t)
    y = _as_signal("y", y)
    if t.size != y.size:
        raise ValueError(f"t and y must have the same length, got {t.size} and {y.size}")
    _check_params(dt, alpha, eps, max_iter, tol)
    _check_method(method)
    # The lag must leave enough samples ahead of the first one for a solve, and the window must
    # still contain a sample when it becomes due (up to ~1.5 dt after its lag expired).
    if state.lag_s < _MIN_SAMPLES * dt:
        raise ValueError(f"lag_s must be >= {_MIN_SAMPLES} samples of dt={dt}, got {state.lag_s}")
    if state.window_s < state.lag_s + 2 * dt:
        raise ValueError(f"window_s must be >= lag_s + 2 dt = {state.lag_s + 2 * dt}, got {state.window_s}")
    if t.size == 0:
        return np.empty(0), np.empty(0), np.empty(0), state
    anchor_t = np.concatenate([state.t[-1:], t])
    if np.any(np.diff(anchor_t) <= 0):
        raise ValueError("t must be strictly increasing, also across calls")

    anchor_y = np.concatenate([state.y[-1:], y])
    slot = np.concatenate([[0], np.cumsum(np.maximum(np.rint(np.diff(anchor_t) / dt), 1))]).astype(int)
    grid = np.arange(slot[-1] + 1)
    grid_t = np.interp(grid, slot, anchor_t)
    grid_y = np.interp(grid, slot, anchor_y)
    grid_t[slot] = anchor_t  # emitted times must be the input times bit for bit
    grid_y[slot] = anchor_y
    measured = np.zeros(grid.size, dtype=bool)
    measured[slot] = True
    skip = int(state.t.size > 0)  # the anchor sample is already buffered
    buf_t = np.concatenate([state.t, grid_t[skip:]])
    buf_y = np.concatenate([state.y, grid_y[skip:]])
    buf_m = np.concatenate([state.measured, measured[skip:]])
    buf_s = np.concatenate([state.s, np.full(grid.size - skip, np.nan)])

    iterate, c, e = _ITERATIONS[method], alpha / dt**2, eps * dt**4
    out_t: list[np.ndarray] = []
    out_a: list[np.ndarray] = []
    out_s: list[np.ndarray] = []
    t_emitted = state.t_emitted
    # Every new grid point, bridged ones included, is an arrival: a sample pending before a
    # dropout is then still emitted from a window that contains it.
    arrivals = range(state.t.size, buf_t.size) if solve_each_sample else range(buf_t.size - 1, buf_t.size)
    for i in arrivals:
        t_now = buf_t[i]
        first = np.searchsorted(buf_t, t_emitted, side="right")
        stop = np.searchsorted(buf_t, t_now - state.lag_s, side="right")
        due = first + np.flatnonzero(buf_m[first:stop])
        if due.size == 0:
            continue
        lo = np.searchsorted(buf_t, t_now - state.window_s, side="right")
        window_y = buf_y[lo : i + 1]
        start = buf_s[lo : i + 1]
        # The iteration itself: the window's samples are checked already, and only the due samples'
        # derivatives are wanted (per-call overheads are most of a 100-sample solve's time).
        smoothed, _, converged = iterate(
            window_y, np.where(np.isnan(start), window_y, start), c, e, max_iter, tol, None
        )
        out_t.append(buf_t[due])
        if converged:
            buf_s[lo : i + 1] = smoothed
            out_a.append(_gradient_at(smoothed, due - lo, dt))
            out_s.append(smoothed[due - lo])
        else:
            out_a.append(np.full(due.size, np.nan))
            out_s.append(np.full(due.size, np.nan))
        t_emitted = buf_t[due[-1]]

    keep = buf_t > buf_t[-1] - state.window_s
    new_state = TvrWindowState(
        state.window_s, state.lag_s, buf_t[keep], buf_y[keep], buf_m[keep], buf_s[keep], t_emitted
    )
    if not out_t:
        return np.empty(0), np.empty(0), np.empty(0), new_state
    return np.concatenate(out_t), np.concatenate(out_a), np.concatenate(out_s), new_state
