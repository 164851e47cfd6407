"""Throughput and small-call latency of ``evaluate_brush``, beside a naive numpy
transcription of MODEL.md measured in the same run.

    python bench/bench_brush.py [--points 1000000]
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from common import best_of, per_call_us, random_states  # noqa: E402
from naive_brush import naive_brush  # noqa: E402

from tyre_ros.core import BrushParams, evaluate_brush  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--points', type=int, default=1_000_000)
    parser.add_argument('--repeat', type=int, default=7)
    args = parser.parse_args()
    p = BrushParams()
    big = random_states(args.points)
    ours = evaluate_brush(p, **big)
    ref = naive_brush(p, **big)
    agree = max(float(np.max(np.abs(o - r))) for o, r in zip((ours.fx, ours.fy, ours.mz), ref,
                                                             strict=True))
    four = {k: v[:4].copy() for k, v in random_states(4, seed=1).items()}
    rows = []
    for name, fn in (('evaluate_brush', lambda s: evaluate_brush(p, **s)),
                     ('naive numpy', lambda s: naive_brush(p, **s))):
        best, med = best_of(lambda f=fn: f(big), args.repeat)
        rows.append((name, args.points / med / 1e6, args.points / best / 1e6,
                     per_call_us(lambda f=fn: f(four), calls=5000)))
    print(f'brush model, {args.points} random points; 4-wheel call = 4 samples per call')
    print(f'{"":16s} {"M points/s (median)":>20s} {"(best)":>8s} {"us per 4-wheel call":>20s}')
    for name, med, best, us in rows:
        print(f'{name:16s} {med:20.2f} {best:8.2f} {us:20.1f}')
    print(f'max |difference| fx, fy, mz vs naive: {agree:.3g} N (N*m)')


if __name__ == '__main__':
    main()
