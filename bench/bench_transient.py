"""Cost of one 4-wheel ``step_transient`` call (issue 8 targets: <= 30 us brush, <= 70 us
Magic Formula), beside the steady ``TyreModel.evaluate`` of the same wheels measured in the
same run (the dynamics' own share is the difference), and a per-part breakdown.

The call is the node's: Python lists of 4 floats, ``path='auto'`` (scalar path). Rounds
alternate between the candidates; each figure is the best round's CPU time of this process
per call (``time.process_time``: on a shared machine, time spent waiting for a core is not
counted), with the median round's wall time beside it.

    python bench/bench_transient.py [--calls 20000] [--rounds 7]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from pathlib import Path

from tyre_ros.core.models import TyreModel  # noqa: E402
from tyre_ros.core.params import BrushParams  # noqa: E402
from tyre_ros.core.tir import load_tir  # noqa: E402
from tyre_ros.core.transient import (  # noqa: E402
    TransientState,
    _model_sigma,
    brush_slip_stiffness,
    step_transient,
)

TIR = Path(__file__).resolve().parents[1] / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir'


def timings(fns: list[Callable[[], object]], calls: int, rounds: int
            ) -> list[tuple[float, float]]:
    """(best CPU, median wall) microseconds per call for each function, rounds interleaved."""
    cpu: list[list[float]] = [[] for _ in fns]
    wall: list[list[float]] = [[] for _ in fns]
    for _ in range(rounds):
        for k, fn in enumerate(fns):
            c0, w0 = time.process_time(), time.perf_counter()
            for _ in range(calls):
                fn()
            cpu[k].append((time.process_time() - c0) / calls * 1e6)
            wall[k].append((time.perf_counter() - w0) / calls * 1e6)
    return [(min(c), statistics.median(w)) for c, w in zip(cpu, wall, strict=True)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--calls', type=int, default=20000)
    parser.add_argument('--rounds', type=int, default=7)
    args = parser.parse_args()
    inputs = {'vx': [20.0, 20.1, 19.9, 20.0], 'slip': [0.01, 0.03, -0.02, 0.0],
              'alpha': [0.01, 0.02, -0.03, 0.05], 'fz': [4000.0, 3800.0, 4200.0, 4100.0],
              'camber': [0.0, 0.0, -0.01, 0.01]}
    dt = [0.002] * 4
    models = (TyreModel('brush', BrushParams()),
              TyreModel('magic_formula', BrushParams(), load_tir(TIR)))
    targets = {'brush': 30.0, 'magic_formula': 70.0}

    print(f'one 4-wheel call (lists of 4 floats), microseconds per call; best CPU of '
          f'{args.rounds} rounds of {args.calls} calls (median wall in parentheses)')
    print(f'{"model":14s} {"step_transient":>18s} {"steady evaluate":>18s} '
          f'{"dynamics share":>15s} {"target":>7s}')
    for model in models:
        # a state in the middle of a manoeuvre (partial sliding for the larger slips)
        _, state = step_transient(model, TransientState.rest(4), dt=[0.05] * 4, **inputs)
        (step, step_w), (steady, steady_w) = timings(
            [lambda m=model, s=state: step_transient(m, s, dt=dt, **inputs),
             lambda m=model: m.evaluate(**inputs)], args.calls, args.rounds)
        print(f'{model.kind:14s} {step:8.1f} ({step_w:6.1f}) {steady:8.1f} ({steady_w:6.1f}) '
              f'{step - steady:15.1f} {targets[model.kind]:7.0f}')
    sigma_b = _model_sigma(models[0])[0]
    sigma_m = _model_sigma(models[1])[0]
    p = models[0].brush
    parts = timings([lambda: brush_slip_stiffness(p, 20.0, 0.02, 0.02, 4000.0),
                     lambda: sigma_b(20.0, 0.02, 0.02, 4000.0, 0.0, 0.0),
                     lambda: sigma_m(20.0, 0.02, 0.02, 4000.0, 0.0, 2.2e5)],
                    args.calls, args.rounds)
    print('parts, one wheel (best CPU us):')
    for name, (cpu, _) in zip(('brush slip stiffnesses, closed form (public wrapper)',
                               'brush sigma (stiffness, floor; the hot path)',
                               'Magic Formula sigma'), parts, strict=True):
        print(f'  {name:52s} {cpu:6.2f}')


if __name__ == '__main__':
    main()
