"""``tyre-ros fit``: identify brush parameters from a ``.tir`` file or a CSV of measured
forces; write a ROS params file in the node's layout, print the fit's errors and
statistics, and optionally a report of PNG plots (docs/identification.md)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from tyre_ros.core.conventions import SIGN_CONVENTION_TEXT
from tyre_ros.core.errors import TyreModelError, TyreRosError
from tyre_ros.core.params import SCHEMA_BY_NAME, BrushParams, parse_overrides
from tyre_ros.paths import resolve_tir_path
from tyre_ros.tools.common import check_writable_dir, check_writable_file, guarded_file


def register(sub: Any) -> None:
    parser = sub.add_parser(
        'fit', help='fit brush parameters to a .tir file or measured data',
        description='Fit the brush model to the Magic Formula of a .tir file (default grid: '
                    'loads 0.5, 1, 1.5 x FNOMIN, |kappa| <= 0.2, |alpha| <= 10 deg, pure and '
                    'combined slip, vx = LONGVL; R0 and the vertical stiffness from the file) '
                    'or to a CSV of measurements (columns vx, slip, alpha, fz, fx, fy, '
                    'optionally mz, camber, weight; rows with bad values are skipped and '
                    'counted). Writes a ROS params file (tyre_node: ros__parameters: brush:) '
                    'for tyre_node --params-file and tyre-ros replay --params.',
        epilog=SIGN_CONVENTION_TEXT, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument('--tir', metavar='FILE.tir', help='fit to this Magic Formula file')
    src.add_argument('--data', metavar='FILE.csv', help='fit to these measurements')
    parser.add_argument('--out', required=True, metavar='params.yaml',
                        help='the params file to write')
    parser.add_argument('--report', metavar='DIR',
                        help='write PNG plots (data against fit per load, carpets) here')
    parser.add_argument('--fix', metavar='KEY=VALUE', action='append', default=[],
                        help='hold a brush parameter at a value (repeatable)')
    parser.add_argument('--free', metavar='KEY,KEY',
                        help='the parameters to fit (default: cpx, cpy0, cpy_load_gradient, '
                             'mu_x0, mu_y0, mu_speed_decay, mu_load_gradient)')
    parser.add_argument('--params', metavar='FILE.yaml',
                        help='start values (and values of the parameters not fitted)')
    parser.add_argument('--loss', choices=('linear', 'soft_l1'), default='linear',
                        help='least-squares loss; soft_l1 is robust to outliers '
                             '(default: %(default)s)')
    parser.add_argument('--starts', type=int, default=4,
                        help='number of starts (the given one and random ones; default '
                             '%(default)s)')
    parser.add_argument('--mz-weight', type=float, default=0.0,
                        help='weight of the Mz residuals (0: Mz reported, not fitted; '
                             'default %(default)s)')
    parser.add_argument('--seed', type=int, default=0, help='seed of the random starts')
    parser.set_defaults(func=run)


def _free_list(text: str | None) -> list[str] | None:
    if text is None:
        return None
    names = [n.strip() for n in text.split(',') if n.strip()]
    if not names:
        raise TyreModelError('expected KEY,KEY', source='--free')
    return names


def run(args: argparse.Namespace) -> int:
    from tyre_ros.config import load_brush_params
    from tyre_ros.core.tir import load_tir
    from tyre_ros.fit import fit_brush, read_samples_csv, samples_from_tir
    from tyre_ros.fit.brush_fit import check_names
    from tyre_ros.fit.report import format_table, params_yaml

    if args.starts < 1:
        raise TyreRosError(f'--starts: must be at least 1, got {args.starts}')
    if not args.mz_weight >= 0.0:
        raise TyreRosError(f'--mz-weight: must be >= 0, got {args.mz_weight}')
    check_writable_file(args.out, '--out')
    if args.report:
        check_writable_dir(args.report, '--report')
    fix_raw = parse_overrides(args.fix, source='--fix')
    check_names(fix_raw, option='--fix')
    fix = {k: SCHEMA_BY_NAME[k].check(v, source='--fix') for k, v in fix_raw.items()}
    free = _free_list(args.free)
    if free is not None:
        check_names(free, option='--free')
    start: BrushParams | None = None
    if args.params:
        start = guarded_file(args.params, lambda: load_brush_params(args.params))
    auto: dict[str, float] = {}
    notes: dict[str, str] = {}
    tyre = None
    if args.tir:
        tyre = guarded_file(args.tir,
                            lambda: load_tir(resolve_tir_path(args.tir, key='--tir')))
        samples = samples_from_tir(tyre)
        fnomin = float(tyre['FNOMIN'])
        auto['unloaded_radius'] = float(tyre['UNLOADED_RADIUS'])
        notes['unloaded_radius'] = 'UNLOADED_RADIUS of the file'
        cz = tyre.get('VERTICAL_STIFFNESS')
        if tyre.given('VERTICAL_STIFFNESS') and cz is not None and cz > 0.0:
            auto['vertical_stiffness'] = float(cz)
            notes['vertical_stiffness'] = 'VERTICAL_STIFFNESS of the file'
        else:
            notes['vertical_stiffness'] = 'the file has no VERTICAL_STIFFNESS'
        for key, name in (('LONGITUDINAL_STIFFNESS', 'carcass_stiffness_x'),
                          ('LATERAL_STIFFNESS', 'carcass_stiffness_y')):
            value = tyre.get(key)
            if tyre.given(key) and value is not None and value > 0.0:
                auto[name] = float(value)  # dynamics only: the steady fit ignores them
                notes[name] = f'{key} of the file (tyre dynamics only)'
        auto['cpy_reference_load'] = auto['mu_reference_load'] = fnomin
        notes['cpy_reference_load'] = notes['mu_reference_load'] = 'FNOMIN of the file'
    else:
        samples = read_samples_csv(args.data)
        if start is None:
            ref = float(np.round(np.median(samples.fz), -1))
            auto['cpy_reference_load'] = auto['mu_reference_load'] = ref
            notes['cpy_reference_load'] = notes['mu_reference_load'] = 'median load of the data'
    for name in list(auto):
        if name in fix or (free is not None and name in free):
            del auto[name]
            notes.pop(name, None)
    for name in fix:
        notes[name] = '--fix'
    fixed = {**auto, **fix}
    result = fit_brush(samples, fixed=fixed, free=free, start=start, loss=args.loss,
                       starts=args.starts, mz_weight=args.mz_weight, seed=args.seed)
    source = args.tir or args.data
    try:
        Path(args.out).write_text(params_yaml(result, source=source), encoding='utf-8')
    except OSError as exc:
        raise TyreRosError(f'--out {args.out}: cannot write: {exc.strerror}') from None
    print(f'tyre-ros fit: {source}: {len(samples)} samples, {len(result.free)} free '
          f'parameters, {result.starts} start(s) (best: start {result.best_start}), '
          f'{result.nfev} residual evaluations (+ Jacobians), {result.seconds:.2f} s')
    for note in samples.notes:
        print(f'  {note}')
    if samples.camber is not None and bool(np.any(samples.camber != 0.0)):
        print(f'  {int(np.count_nonzero(samples.camber))} row(s) with camber != 0: the brush '
              'model has no camber; fitted as at zero camber')
    print(format_table(result, fixed_notes=notes))
    print(f'wrote {args.out}')
    if args.report:
        for path in write_report(Path(args.report), samples, result, tyre):
            print(f'wrote {path}')
    return 0


def write_report(out: Path, samples: Any, result: Any, tyre: Any) -> list[Path]:
    """The report PNGs: data against fit per load, and the fitted model's (with the .tir
    file's, overlaid) characteristic curves, carpets and friction ellipse."""
    from tyre_ros.fit.curves import brush_model, mf_model
    from tyre_ros.fit.report import model_plots, plot_fit_vs_data

    out.mkdir(parents=True, exist_ok=True)
    paths = [plot_fit_vs_data(out / 'fit_vs_data.png', samples, result)]
    models = {'brush fit': brush_model(result.params)}
    if tyre is not None:
        models = {'Magic Formula': mf_model(tyre), **models}
        loads = sorted({float(v) for v in np.unique(samples.fz)})
    else:
        loads = [float(np.quantile(samples.fz, q)) for q in (0.1, 0.5, 0.9)]
    vx = float(np.median(samples.vx))
    paths += model_plots(out, models, loads, vx)
    return paths
