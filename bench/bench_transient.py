"""Cost of one 4-wheel ``step_transient`` call (issue 8 targets: <= 30 us brush, <= 70 us
Magic Formula), beside the steady ``TyreModel.evaluate`` of the same wheels measured in the
same run (the dynamics' own share is the difference), and a per-part breakdown.

The call is the node's: Python lists of 4 floats, ``path='auto'`` (scalar path).

    python bench/bench_transient.py [--calls 20000] [--rounds 7]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))
from common import per_call_us  # noqa: E402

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

    def us(fn: object) -> float:
        return per_call_us(fn, calls=args.calls, rounds=args.rounds)  # type: ignore[arg-type]

    print('one 4-wheel call (lists of 4 floats), microseconds, median of '
          f'{args.rounds} rounds of {args.calls} calls')
    print(f'{"model":14s} {"step_transient":>15s} {"steady evaluate":>16s} '
          f'{"dynamics share":>15s} {"target":>7s}')
    for model in models:
        # a state in the middle of a manoeuvre (partial sliding for the larger slips)
        _, state = step_transient(model, TransientState.rest(4), dt=[0.05] * 4, **inputs)
        step = us(lambda m=model, s=state: step_transient(m, s, dt=dt, **inputs))
        steady = us(lambda m=model: m.evaluate(**inputs))
        print(f'{model.kind:14s} {step:15.1f} {steady:16.1f} {step - steady:15.1f} '
              f'{targets[model.kind]:7.0f}')
    sigma_b = _model_sigma(models[0])[0]
    sigma_m = _model_sigma(models[1])[0]
    p = models[0].brush
    print('parts, one wheel:')
    print(f'  brush slip stiffnesses (closed form)  '
          f'{us(lambda: brush_slip_stiffness(p, 20.0, 0.02, 0.02, 4000.0)):6.2f}')
    print(f'  brush sigma (stiffness, floor)         '
          f'{us(lambda: sigma_b(20.0, 0.02, 0.02, 4000.0, 0.0, 0.0)):6.2f}')
    print(f'  Magic Formula sigma                    '
          f'{us(lambda: sigma_m(20.0, 0.02, 0.02, 4000.0, 0.0, 2.2e5)):6.2f}')


if __name__ == '__main__':
    main()
