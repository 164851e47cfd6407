"""Helpers shared by the benchmarks: timing and random wheel states."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np


def random_states(n: int, seed: int = 0, slip_range: float = 1.0) -> dict[str, np.ndarray]:
    """Random valid wheel states: speed, slip, slip angle and load (SI, MODEL.md §1)."""
    rng = np.random.default_rng(seed)
    return {'vx': rng.uniform(1.0, 40.0, n), 'slip': rng.uniform(-slip_range, slip_range, n),
            'alpha': rng.uniform(-0.3, 0.3, n), 'fz': rng.uniform(500.0, 8000.0, n)}


def best_of(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """(best, median) wall time in seconds over ``repeat`` calls."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times)


def per_call_us(fn: Callable[[], object], calls: int = 20000, rounds: int = 5) -> float:
    """Median over ``rounds`` of the mean time of one call, in microseconds."""
    results = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        results.append((time.perf_counter() - t0) / calls * 1e6)
    return statistics.median(results)
