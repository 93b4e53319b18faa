"""Benchmark: TVR differentiation on 100,000 samples (10 Hz speed, 0.05 m/s noise).

Figures, each against a baseline measured in the same run:
- the time of ``tvr_diff`` (floor: 0.3 s), and per iteration against the same lagged-diffusivity
  iteration written with dense matrices (on a size the dense one can handle);
- the RMS error of its derivative against the true derivative, next to that of the exact minimiser
  of the same functional, found by an independent solver: Newton's method with the exact Hessian
  (pentadiagonal too) and a backtracking line search, run to machine precision (floor: within 5 %).

Times are this process's CPU seconds (all its threads), so other work on a shared machine does not
count against the code.

    python -m tools.benchmarks.tvr_speed
"""

from __future__ import annotations

import sys
import time

import numpy as np
from scipy.linalg import solveh_banded

from fume_agent.tvr import DEFAULT_ALPHA, DEFAULT_EPS, tvr_diff

N = 100_000
DT = 0.1
NOISE = 0.05
DENSE_N = 2_000


def _signal(n: int, seed: int = 4) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    # Piecewise-constant acceleration, a new level every 5-30 s, within ±1 m/s².
    edges = np.cumsum(rng.uniform(5, 30, n // 50 + 2))
    levels = rng.uniform(-1, 1, edges.size)
    accel = levels[np.searchsorted(edges, t)]
    speed = 15 + np.cumsum(accel) * DT
    return accel, speed + rng.normal(0, NOISE, n)


def _objective(s: np.ndarray, y: np.ndarray, c: float, e: float) -> float:
    d2 = s[2:] - 2 * s[1:-1] + s[:-2]
    return 0.5 * float((s - y) @ (s - y)) + c * float(np.sqrt(d2 * d2 + e).sum())


def _exact_minimiser(y: np.ndarray, dt: float, alpha: float, eps: float) -> np.ndarray:
    """Newton's method on ½‖s − y‖² + (α/dt²) Σ sqrt((D2 s)² + ε dt⁴): gradient and Hessian exact."""
    c, e = alpha / dt**2, eps * dt**4
    s = y.copy()
    for _ in range(200):
        d2 = s[2:] - 2 * s[1:-1] + s[:-2]
        root = np.sqrt(d2 * d2 + e)
        w1 = c * d2 / root  # derivative of each sqrt term
        grad = s - y
        grad[:-2] += w1
        grad[1:-1] -= 2 * w1
        grad[2:] += w1
        w2 = c * e / root**3  # its second derivative
        ab = np.zeros((3, y.size))
        ab[0] = 1.0
        ab[0, :-2] += w2
        ab[0, 1:-1] += 4 * w2
        ab[0, 2:] += w2
        ab[1, :-2] -= 2 * w2
        ab[1, 1:-1] -= 2 * w2
        ab[2, :-2] = w2
        step = solveh_banded(ab, -grad, lower=True)
        decrement = -float(grad @ step)
        if decrement < 1e-20:
            break
        current, length = _objective(s, y, c, e), 1.0
        while _objective(s + length * step, y, c, e) > current - 0.25 * length * decrement and length > 1e-8:
            length *= 0.5
        s = s + length * step
    return s


def _dense_iterations(y: np.ndarray, dt: float, alpha: float, eps: float, iterations: int) -> float:
    """The same lagged-diffusivity iteration with dense matrices: seconds per iteration."""
    n = y.size
    d2 = np.zeros((n - 2, n))
    for j in range(n - 2):
        d2[j, j : j + 3] = (1.0, -2.0, 1.0)
    c, e = alpha / dt**2, eps * dt**4
    s = y.copy()
    started = time.process_time()
    for _ in range(iterations):
        w = c / np.sqrt((d2 @ s) ** 2 + e)
        s = np.linalg.solve(np.eye(n) + d2.T @ (w[:, None] * d2), y)
    return (time.process_time() - started) / iterations


def main() -> int:
    accel, y = _signal(N)
    started = time.process_time()
    result = tvr_diff(y, DT)
    elapsed = time.process_time() - started
    print(
        f"  tvr_diff, {N:,} samples: {elapsed:.3f} s, {result.iterations} iterations, "
        f"converged {result.converged}"
    )
    exact = _exact_minimiser(y, DT, DEFAULT_ALPHA, DEFAULT_EPS)
    rms = float(np.sqrt(np.mean((result.derivative - accel) ** 2)))
    rms_exact = float(np.sqrt(np.mean((np.gradient(exact, DT, edge_order=2) - accel) ** 2)))
    rms_fd = float(np.sqrt(np.mean((np.gradient(y, DT) - accel) ** 2)))
    print(
        f"  derivative RMS error: TVR {rms:.4f}, exact minimiser {rms_exact:.4f}, "
        f"finite differences {rms_fd:.4f} m/s²"
    )
    _, y_small = _signal(DENSE_N)
    small = tvr_diff(y_small, DT)
    banded_per_iteration = 0.0
    repeats = 5
    for _ in range(repeats):
        started = time.process_time()
        tvr_diff(y_small, DT, max_iter=small.iterations, tol=1e-300)
        banded_per_iteration += (time.process_time() - started) / small.iterations / repeats
    dense_per_iteration = _dense_iterations(y_small, DT, DEFAULT_ALPHA, DEFAULT_EPS, 3)
    print(
        f"TVR on {N:,} samples in {elapsed:.3f} s (floor 0.3 s: {elapsed / 0.3:.2f} of it); "
        f"RMS error {rms / rms_exact:.3f} x the exact minimiser's; at n = {DENSE_N:,} one banded iteration "
        f"takes {1e3 * banded_per_iteration:.2f} ms against {1e3 * dense_per_iteration:.0f} ms dense "
        f"({dense_per_iteration / banded_per_iteration:.0f}x)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
