"""Throughput of ``core.mf_exact.evaluate_mf_exact`` (the replay's bit-exact Magic Formula
path) against ``evaluate_mf(path='scalar')`` (what the node computes, timed on a slice) and
``evaluate_mf(path='vector')`` (numpy, ~1e-12 relative off), in samples per second, on:
valid random wheel states with a non-zero camber per sample; the same with camber 0.0 (the
usual replay: one group, fewer terms); a mixed set (1 % airborne, 5 % in the low-speed region,
0.1 % NaN inputs, 0.1 % beyond the domain); held inputs (each state repeated 4 times: one
evaluation a run). The three paths are timed interleaved, best of ``--repeat``, wall and
CPU time of this process; each exact result is checked bit for bit against the scalar path
on the slice.

    python bench/bench_mf_exact.py [--points 1000000] [--repeat 3] [--tir FILE]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from common import random_states  # noqa: E402

from tyre_ros.core.magic_formula import OUTPUT_FIELDS, evaluate_mf  # noqa: E402
from tyre_ros.core.mf_exact import evaluate_mf_exact  # noqa: E402
from tyre_ros.core.tir import load_tir  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DEFAULT_TIR = REPO / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir'
#: The scalar path is timed on this many samples (~11 us each).
SCALAR_SLICE = 20_000


def _cambered(n: int) -> dict[str, np.ndarray]:
    states = random_states(n, seed=1)
    states['camber'] = np.random.default_rng(2).uniform(-0.05, 0.05, n)
    return states


def _flat(n: int) -> dict[str, np.ndarray]:
    states = random_states(n, seed=3)
    states['camber'] = np.zeros(n)
    return states


def _mixed(n: int) -> dict[str, np.ndarray]:
    states = _cambered(n)
    rng = np.random.default_rng(6)
    states['fz'][rng.random(n) < 0.01] = -10.0
    low = rng.random(n) < 0.05
    states['vx'][low] = rng.uniform(-1.0, 1.0, int(low.sum()))
    states['slip'][rng.random(n) < 0.001] = np.nan
    states['vx'][rng.random(n) < 0.001] = 2e3
    return states


def _held(n: int) -> dict[str, np.ndarray]:
    states = _cambered((n + 3) // 4)
    return {k: np.repeat(v, 4)[:n] for k, v in states.items()}


def _cols(states: dict[str, np.ndarray], lo: int = 0, hi: int | None = None) -> list[Any]:
    return [states[k][lo:hi] for k in ('vx', 'slip', 'alpha', 'fz', 'camber')]


def _timed(fn: Callable[[], object]) -> tuple[float, float]:
    t0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t0, time.process_time() - c0


def _check(tyre: Any, states: dict[str, np.ndarray]) -> None:
    cols = _cols(states, 0, 5000)
    got = evaluate_mf_exact(tyre, *cols)
    ref = evaluate_mf(tyre, *cols, path='scalar')
    if got is None:
        raise SystemExit('evaluate_mf_exact returned None')
    for name in OUTPUT_FIELDS + ('status', 'out_of_range', 'clipped'):
        if np.asarray(getattr(got, name)).tobytes() != np.asarray(getattr(ref, name)).tobytes():
            raise SystemExit(f'evaluate_mf_exact differs from the scalar path in {name}')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--points', type=int, default=1_000_000)
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--tir', type=Path, default=DEFAULT_TIR)
    args = parser.parse_args()
    tyre = load_tir(args.tir)
    n = args.points
    print(f'{args.tir.name}: {n} samples per figure (scalar path: {SCALAR_SLICE}), best of '
          f'{args.repeat}, samples/s wall (CPU); load average {os.getloadavg()[0]:.1f} on '
          f'{os.cpu_count()} CPUs')
    print(f'{"inputs":10s} {"exact":>22s} {"scalar":>22s} {"vector":>22s} {"exact/scalar":>13s}')
    for label, make in (('cambered', _cambered), ('camber 0', _flat), ('mixed', _mixed),
                        ('held x4', _held)):
        states = make(n)
        _check(tyre, states)
        cols, part = _cols(states), _cols(states, 0, SCALAR_SLICE)
        best: dict[str, list[float]] = {k: [np.inf, np.inf] for k in ('e', 's', 'v')}
        for _ in range(args.repeat):         # interleaved: the load changes alike for all
            for key, fn, size in (
                    ('e', lambda c=cols: evaluate_mf_exact(tyre, *c), n),
                    ('s', lambda c=part: evaluate_mf(tyre, *c, path='scalar'), SCALAR_SLICE),
                    ('v', lambda c=cols: evaluate_mf(tyre, *c, path='vector'), n)):
                wall, cpu = _timed(fn)
                best[key][0] = min(best[key][0], wall / size)
                best[key][1] = min(best[key][1], cpu / size)
        cells = [f'{1 / w:>10.3g} ({1 / c:>9.3g})' for w, c in best.values()]
        ratio = best['s'][0] / best['e'][0]
        print(f'{label:10s} {cells[0]:>22s} {cells[1]:>22s} {cells[2]:>22s} {ratio:>12.1f}x')


if __name__ == '__main__':
    main()
