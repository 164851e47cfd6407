"""``tyre-ros plot``: characteristic curves (Fx-kappa, Fy-alpha, Mz-alpha at several
loads), carpet plots (Fy against Fx at constant alpha and at constant kappa, the paper's
Figs 7-8) and the friction ellipse of a brush parameter file, a ``.tir`` file, or both
overlaid, as PNG files whose paths it prints."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from tyre_ros.core.conventions import SIGN_CONVENTION_TEXT
from tyre_ros.core.errors import TyreRosError
from tyre_ros.paths import resolve_tir_path
from tyre_ros.tools.common import guarded_file


def register(sub: Any) -> None:
    parser = sub.add_parser(
        'plot', help='characteristic curves, carpet plots and friction ellipse (PNG)',
        description='Plot Fx-kappa, Fy-alpha and Mz-alpha at several loads, Fy against Fx at '
                    'constant slip angle and at constant slip ratio (carpets, at the middle '
                    'load) and the friction ellipse, for brush parameters (--params), a '
                    'Magic Formula file (--tir) or both overlaid. With neither, the brush '
                    'defaults.',
        epilog=SIGN_CONVENTION_TEXT, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--params', metavar='FILE.yaml',
                        help='brush parameters (ROS params file or plain mapping)')
    parser.add_argument('--set', dest='overrides', metavar='KEY=VALUE', action='append',
                        default=[], help='override one brush parameter (repeatable)')
    parser.add_argument('--tir', metavar='FILE.tir', help='Magic Formula property file')
    parser.add_argument('--out', required=True, metavar='DIR',
                        help='directory for the PNG files (created)')
    parser.add_argument('--fz', metavar='N,N,N',
                        help='loads [N] (default: 0.5, 1, 1.5 x FNOMIN of the .tir file, or '
                             'of the brush reference load)')
    parser.add_argument('--vx', type=float,
                        help='forward speed [m/s] (default: LONGVL of the .tir file, else '
                             '16.7)')
    parser.set_defaults(func=run)


def _loads(text: str) -> list[float]:
    try:
        loads = [float(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise TyreRosError(f'--fz: expected N,N,N (numbers), got {text!r}') from None
    if not loads or not all(math.isfinite(v) and v > 0.0 for v in loads):
        raise TyreRosError(f'--fz: loads must be positive and finite, got {text!r}')
    return sorted(loads)


def run(args: argparse.Namespace) -> int:
    from tyre_ros.config import load_brush_params
    from tyre_ros.core.tir import load_tir
    from tyre_ros.fit.curves import ForceModel, brush_model, mf_model
    from tyre_ros.fit.report import model_plots

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise TyreRosError(f'--out {args.out}: exists and is not a directory')
    models: dict[str, ForceModel] = {}
    tyre = None
    if args.tir:
        tyre = guarded_file(args.tir,
                            lambda: load_tir(resolve_tir_path(args.tir, key='--tir')))
        models['Magic Formula'] = mf_model(tyre)
    params = None
    if args.params or args.overrides or tyre is None:
        params = guarded_file(args.params,
                              lambda: load_brush_params(args.params, args.overrides))
        models['brush' if args.params else 'brush defaults'] = brush_model(params)
    if args.fz:
        loads = _loads(args.fz)
    else:
        nominal = float(tyre['FNOMIN']) if tyre is not None else (
            params.mu_reference_load if params is not None else 4000.0)
        loads = [0.5 * nominal, nominal, 1.5 * nominal]
    vx = args.vx if args.vx is not None else (
        float(tyre.get('LONGVL') or 16.7) if tyre is not None else 16.7)
    if not (math.isfinite(vx) and vx > 0.0):
        raise TyreRosError(f'--vx: must be positive and finite, got {vx}')
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TyreRosError(f'--out {args.out}: cannot create: {exc.strerror}') from None
    for path in model_plots(out, models, loads, vx):
        print(path)
    return 0
