"""``tyre-ros demo``: the main job on built-in defaults.

For now: evaluate the default brush tyre over a slip / slip-angle grid and print a table.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from tyre_ros.core import BrushParams, evaluate_brush, regime_text


def register(sub: Any) -> None:
    parser = sub.add_parser('demo', help='run the demo on built-in defaults')
    parser.add_argument('--fz', type=float, default=4000.0, help='load [N] (default 4000)')
    parser.add_argument('--vx', type=float, default=20.0, help='speed [m/s] (default 20)')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    p = BrushParams()
    slips = np.array([-1.0, -0.2, -0.1, -0.05, -0.02, 0.0, 0.02, 0.05, 0.1, 0.2])
    alphas_deg = np.array([0.0, 1.0, 2.0, 4.0, 8.0])
    s, a = np.meshgrid(slips, np.radians(alphas_deg), indexing='ij')
    r = evaluate_brush(p, vx=args.vx, slip=s, alpha=a, fz=args.fz)
    print(f'Brush model, default tyre, Fz = {args.fz:.0f} N, Vx = {args.vx:.1f} m/s')
    print(f'{"slip":>6s} {"alpha":>6s} {"Fx [N]":>9s} {"Fy [N]":>9s} {"Mz [Nm]":>8s} '
          f'{"adhesion":>8s}  regime')
    for i in range(s.shape[0]):
        for j in range(s.shape[1]):
            print(f'{s[i, j]:6.2f} {alphas_deg[j]:5.1f}° {r.fx[i, j]:9.1f} {r.fy[i, j]:9.1f} '
                  f'{r.mz[i, j]:8.2f} {r.adhesion_fraction[i, j]:8.2f}  '
                  f'{regime_text(int(r.regime[i, j]))}')
    return 0
