"""Benchmarks: each prints its figures with a ratio against a baseline measured in the same run."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed


def run_cases(
    label: str, work: Callable[..., dict[str, float | str]], cases: list[tuple], folder: str, jobs: int
) -> list[dict[str, float | str]]:
    """``work(*case, folder)`` for every case, ``jobs`` at a time, a progress line per case as it
    finishes; a case whose subprocess fails is reported and left out. Results sorted by case."""
    results = []
    started = time.perf_counter()
    with ProcessPoolExecutor(jobs) as pool:
        futures = {pool.submit(work, *case, folder): case for case in cases}
        for done, future in enumerate(as_completed(futures), 1):
            try:
                results.append(future.result())
                name = results[-1]["case"]
            except subprocess.CalledProcessError as err:  # one broken case must not hide the others
                # record_afap captures text, a bare subprocess.run bytes
                stderr = err.stderr.decode(errors="replace") if isinstance(err.stderr, bytes) else err.stderr
                name = f"{futures[future]} FAILED: {(stderr or '').strip()[-300:]}"
            elapsed = time.perf_counter() - started
            print(f"  {label} [{done}/{len(cases)}] {name}  ({elapsed:.0f} s)", file=sys.stderr, flush=True)
    return sorted(results, key=lambda r: str(r["case"]))
