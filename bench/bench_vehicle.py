"""Cost of ``wheel_states``: one 4-wheel call (the node's per-sample call) and a vectorised
call over many samples (the replay), with clean inputs, with lifted wheels (the lift-off
re-solve) and with bad samples (the status path).

    python bench/bench_vehicle.py [--samples 1000000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from common import best_of, per_call_us  # noqa: E402

from tyre_ros.core.vehicle import Vehicle, wheel_states  # noqa: E402


def _states(n: int, seed: int, ay_max: float) -> dict[str, np.ndarray]:
    """Random body motion of the default car: speeds to 40 m/s, |ay| up to ``ay_max``."""
    rng = np.random.default_rng(seed)
    vx = rng.uniform(-5.0, 40.0, n)
    return {'vx': vx, 'vy': rng.uniform(-1.0, 1.0, n), 'yaw_rate': rng.uniform(-0.5, 0.5, n),
            'ax': rng.uniform(-8.0, 4.0, n), 'ay': rng.uniform(-ay_max, ay_max, n),
            'wheel_speed': (vx[:, np.newaxis] / 0.31) * rng.uniform(0.9, 1.1, (n, 4)),
            'steer': np.repeat(rng.uniform(-0.4, 0.4, (n, 1)), 4, axis=1)
            * np.array([1.0, 1.0, 0.0, 0.0])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--samples', type=int, default=1_000_000)
    parser.add_argument('--repeat', type=int, default=5)
    args = parser.parse_args()
    car = Vehicle()
    n = args.samples
    print(f'wheel_states, default car (4 wheels); {n} samples vectorised')
    print(f'{"case":42s} {"us per 4-wheel call":>20s} {"s per batch (median)":>21s} '
          f'{"(best)":>8s} {"M samples/s":>12s}')
    cases = (('clean, |ay| <= 8 m/s^2', 8.0, False),
             ('lift-off/tipping, |ay| <= 18', 18.0, False),
             ('clean + 1 % NaN wheel speeds', 8.0, True))
    for name, ay_max, with_nan in cases:
        big = _states(n, 0, ay_max)
        if with_nan:
            big['wheel_speed'][::100, 1] = np.nan
        lifted = float(np.mean(np.any(wheel_states(car, **big).fz == 0.0, axis=1)))
        best, med = best_of(lambda b=big: wheel_states(car, **b), args.repeat)
        # one sample as the node passes it: floats for the body, arrays for the wheels
        one = _states(64, 1, ay_max)
        if with_nan:
            one['wheel_speed'][:, 1] = np.nan
        if ay_max > 8.0:     # a sample with a lifted wheel
            one['ay'][:] = 12.5
        k = 0

        def single(s: dict[str, np.ndarray] = one) -> object:
            nonlocal k
            k = (k + 1) % 64
            return wheel_states(car, vx=float(s['vx'][k]), vy=float(s['vy'][k]),
                                yaw_rate=float(s['yaw_rate'][k]), ax=float(s['ax'][k]),
                                ay=float(s['ay'][k]), wheel_speed=s['wheel_speed'][k],
                                steer=s['steer'][k])

        us = per_call_us(single, calls=2000)
        label = f'{name} ({lifted:.0%} lifted)'
        print(f'{label:42s} {us:20.1f} {med:21.3f} {best:8.3f} {n / med / 1e6:12.2f}')


if __name__ == '__main__':
    main()
