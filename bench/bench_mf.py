"""Throughput and 4-wheel latency of ``evaluate_mf`` (and of the brush model, when it is
importable, measured in the same run for comparison).

    python bench/bench_mf.py [--points 1000000] [--tir config/tyres/pacejka2012_205_60R15.tir]

Throughput: median and best wall time of one call on ``--points`` random valid states
(vx 1..40 m/s, slip -0.3..0.3, alpha -0.3..0.3 rad, fz 500..8000 N), reported as million
points per second, once with camber and pressure as scalars (the usual case: one value
for the batch) and once with every input an array. Latency: median over rounds of the mean
time of one 4-sample call (one car), in microseconds. Targets: >= 2 M points/s, <= 50 us.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from common import best_of, per_call_us, random_states  # noqa: E402

from tyre_ros.core.magic_formula import evaluate_mf  # noqa: E402
from tyre_ros.core.tir import load_tir  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DEFAULT_TIR = REPO / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir'


def _states(n: int, seed: int) -> dict[str, Any]:
    return random_states(n, seed, slip_range=0.3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--points', type=int, default=1_000_000)
    parser.add_argument('--repeat', type=int, default=5)
    parser.add_argument('--calls', type=int, default=5000)
    parser.add_argument('--rounds', type=int, default=9)
    parser.add_argument('--tir', type=Path, default=DEFAULT_TIR)
    args = parser.parse_args()

    tyre = load_tir(args.tir)
    big = _states(args.points, seed=0)
    camber = np.random.default_rng(2).uniform(-0.05, 0.05, args.points)
    pressure = np.full(args.points, tyre['INFLPRES'] or 2.2e5)
    four = _states(4, seed=1)
    rows: list[tuple[str, float, float, float]] = []

    best, med = best_of(lambda: evaluate_mf(tyre, **big), args.repeat)
    us = per_call_us(lambda: evaluate_mf(tyre, **four), args.calls, args.rounds)
    rows.append(('evaluate_mf (camber, pressure scalar)', args.points / med / 1e6,
                 args.points / best / 1e6, us))
    best, med = best_of(lambda: evaluate_mf(tyre, camber=camber, pressure=pressure, **big),
                      args.repeat)
    four_c: dict[str, Any] = dict(four, camber=np.full(4, 0.01), pressure=np.full(4, pressure[0]))
    us = per_call_us(lambda: evaluate_mf(tyre, **four_c), args.calls, args.rounds)
    rows.append(('evaluate_mf (every input an array)', args.points / med / 1e6,
                 args.points / best / 1e6, us))
    try:
        from tyre_ros.core import BrushParams, evaluate_brush
    except ImportError:
        note = 'brush model not importable: skipped'
    else:
        params = BrushParams()
        best, med = best_of(lambda: evaluate_brush(params, **big), args.repeat)
        us = per_call_us(lambda: evaluate_brush(params, **four), args.calls, args.rounds)
        rows.append(('evaluate_brush (same states)', args.points / med / 1e6,
                     args.points / best / 1e6, us))
        note = ''
    print(f'Magic Formula {tyre.version} ({args.tir.name}), {args.points} random points; '
          '4-wheel call = 4 samples per call')
    print(f'{"model":42s} {"M pts/s (median)":>17s} {"M pts/s (best)":>15s} '
          f'{"4-wheel us":>11s}')
    for name, median, top, latency in rows:
        print(f'{name:42s} {median:17.2f} {top:15.2f} {latency:11.1f}')
    if note:
        print(note)


if __name__ == '__main__':
    main()
