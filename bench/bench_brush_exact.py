"""Throughput of ``core.brush_exact.evaluate_scalar_exact`` (the replay's bit-exact brush
path), per call size, with every column and with the wrench only (``angles=False``), on:
valid random wheel states; a mixed set (1 % airborne, 0.1 % NaN inputs, 0.1 % beyond the
domain: the detailed-status path); held inputs (each state repeated 4 times, as where a node
evaluates 4 times per input update: libm is then called once a run). The scalar path (what
the node computes) is timed on a slice for comparison. Best of ``--repeat`` runs; 1 M
samples per figure by default.

    python bench/bench_brush_exact.py [--points 1000000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import inspect
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from common import random_states  # noqa: E402

from tyre_ros.core import BrushParams, evaluate_brush  # noqa: E402
from tyre_ros.core.brush_exact import evaluate_scalar_exact  # noqa: E402

SIZES = (16_384, 65_536, 250_000)


def _mixed(n: int) -> dict[str, np.ndarray]:
    states = random_states(n, seed=5)
    rng = np.random.default_rng(6)
    states['fz'][rng.random(n) < 0.01] = -10.0
    states['slip'][rng.random(n) < 0.001] = np.nan
    states['vx'][rng.random(n) < 0.001] = 2e3
    return states


def _held(n: int) -> dict[str, np.ndarray]:
    states = random_states((n + 3) // 4, seed=7)
    return {k: np.repeat(v, 4)[:n] for k, v in states.items()}


def _run(p: BrushParams, states: dict[str, np.ndarray], size: int, kwargs: dict[str, bool],
         repeat: int) -> tuple[float, float]:
    """Best wall and best CPU time in seconds to evaluate all of ``states`` in calls of
    ``size`` (the CPU time of this process: less disturbed by other load on the machine)."""
    n = states['vx'].size
    calls = [tuple(states[k][lo:lo + size] for k in ('vx', 'slip', 'alpha', 'fz'))
             for lo in range(0, n, size)]
    wall = cpu = float('inf')
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        for c in calls:
            if evaluate_scalar_exact(p, *c, **kwargs) is None:
                raise SystemExit('evaluate_scalar_exact returned None')
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return wall, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--points', type=int, default=1_000_000)
    parser.add_argument('--repeat', type=int, default=3)
    args = parser.parse_args()
    p = BrushParams()
    has_angles = 'angles' in inspect.signature(evaluate_scalar_exact).parameters
    modes = [('all columns', {})]
    if has_angles:
        modes.append(('wrench only (angles=False)', {'angles': False}))
    print(f'evaluate_scalar_exact, {args.points} samples per figure, best of {args.repeat}: '
          's per 1 M samples, wall (CPU); load average '
          f'{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs')
    for label, states in (('valid', random_states(args.points)),
                          ('mixed', _mixed(args.points)), ('held', _held(args.points))):
        for mode, kwargs in modes:
            cells = []
            for size in SIZES:
                wall, cpu = (x * 1e6 / args.points
                             for x in _run(p, states, size, kwargs, args.repeat))
                cells.append(f'{size // 1000:>3}k/call {wall:5.3f} ({cpu:5.3f})')
            print(f'  {label:<5} {mode:<26} ' + '  '.join(cells))
    few = {k: v[:20_000] for k, v in random_states(20_000).items()}
    t0 = time.perf_counter()
    evaluate_brush(p, **few, path='scalar')
    t = (time.perf_counter() - t0) * 1e6 / 20_000
    print(f'  scalar path (what the node computes; 20k samples): {t:.3f} s per 1 M samples')


if __name__ == '__main__':
    main()
