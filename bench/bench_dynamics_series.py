"""Throughput of ``WheelDynamics.evaluate_series`` (issue 11: the replay's relaxation path),
beside the node's call it reproduces, ``WheelDynamics.evaluate`` with one ``Sample`` per
computation (the Samples built beforehand, so the figure is the call alone).

One wheel, a 500 Hz drive (vx 20-30 m/s, slip and slip angle sweeping into partial sliding,
load and camber varying), evaluated whole and in windows (as a stream hands them). For the
Magic Formula also the same drive with 10 % of the samples out of the file's range in
stretches of 20 (its status, which decides whether the state is kept, then changes
200 times per 20000 samples: the speculative back-end calls are redone from there), and
with every other sample out of range (the worst case). Samples per second: best of
``--rounds`` rounds of CPU time (``time.process_time``), the machine being shared.

    python bench/bench_dynamics_series.py [--samples 20000] [--rounds 3]
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from pathlib import Path

from tyre_ros.core.dynamics_state import WheelDynamics
from tyre_ros.core.models import TyreModel
from tyre_ros.core.params import BrushParams
from tyre_ros.core.sync import Sample
from tyre_ros.core.tir import load_tir

TIR = Path(__file__).resolve().parents[1] / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir'
T0 = 1_700_000_000 * 10**9
Drive = dict[str, list]


def drive(n: int, out_of_range: str = '') -> Drive:
    """n samples of one wheel at 500 Hz; ``out_of_range``: '' none, 'stretches' 10 % of the
    samples in stretches of 20 with a camber beyond the file's range, 'alternate' every
    other sample."""
    d: Drive = {k: [] for k in 'tvsafc'}
    for i in range(n):
        x = i * 0.002
        camber = 0.02 * math.sin(0.3 * x)
        if (out_of_range == 'stretches' and i % 200 < 20) or (
                out_of_range == 'alternate' and i % 2):
            camber = 0.25
        for key, value in zip('tvsafc', (
                T0 + i * 2_000_000, 25.0 + 5.0 * math.sin(0.1 * x),
                0.08 * math.sin(1.3 * x), 0.09 * math.sin(0.7 * x + 0.5),
                4000.0 + 1500.0 * math.sin(2.1 * x), camber), strict=True):
            d[key].append(value)
    return d


def rate(fn: Callable[[], object], n: int, rounds: int) -> float:
    """Samples per second: the best round's CPU time."""
    best = math.inf
    for _ in range(rounds):
        c0 = time.process_time()
        fn()
        best = min(best, time.process_time() - c0)
    return n / best


def series(model: TyreModel, d: Drive, window: int) -> Callable[[], object]:
    def run() -> None:
        dyn = WheelDynamics(['fl'], 'relaxation')
        n = len(d['t'])
        for lo in range(0, n, window):
            hi = min(n, lo + window)
            dyn.evaluate_series(model, 'fl', d['t'][lo:hi], d['v'][lo:hi], d['s'][lo:hi],
                                d['a'][lo:hi], d['f'][lo:hi], d['c'][lo:hi])
    return run


def one_by_one(model: TyreModel, d: Drive) -> Callable[[], object]:
    samples = [[Sample('fl', *values)] for values in zip(
        d['t'], d['v'], d['s'], d['a'], d['f'], d['c'], strict=True)]

    def run() -> None:
        dyn = WheelDynamics(['fl'], 'relaxation')
        for batch in samples:
            dyn.evaluate(model, batch)
    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--samples', type=int, default=20000)
    parser.add_argument('--rounds', type=int, default=3)
    args = parser.parse_args()
    n, rounds = args.samples, args.rounds
    models = {'brush': TyreModel('brush', BrushParams()),
              'magic_formula': TyreModel('magic_formula', BrushParams(), load_tir(TIR))}
    print(f'one wheel, {n} samples at 500 Hz; samples/s, best CPU of {rounds} rounds')
    print(f'{"model":14s} {"drive":22s} {"series whole":>13s} {"windows 500":>12s} '
          f'{"windows 50":>11s} {"evaluate x n":>13s} {"gain":>6s}')
    cases = [('brush', ''), ('magic_formula', ''), ('magic_formula', 'stretches'),
             ('magic_formula', 'alternate')]
    for kind, oor in cases:
        model = models[kind]
        d = drive(n, oor)
        whole = rate(series(model, d, n), n, rounds)
        w500 = rate(series(model, d, 500), n, rounds)
        w50 = rate(series(model, d, 50), n, rounds)
        single = rate(one_by_one(model, d), n, rounds)
        label = {'': 'in range', 'stretches': '10 % out of range',
                 'alternate': 'every other out of range'}[oor]
        print(f'{kind:14s} {label:22s} {whole:13,.0f} {w500:12,.0f} {w50:11,.0f} '
              f'{single:13,.0f} {whole / single:5.1f}x')


if __name__ == '__main__':
    main()
