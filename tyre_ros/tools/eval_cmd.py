"""``tyre-ros eval``: evaluate a tyre model on a CSV file of wheel states."""

from __future__ import annotations

import argparse
import csv
import sys
from collections import Counter
from typing import Any

import numpy as np
import numpy.typing as npt

from tyre_ros.core.conventions import SIGN_CONVENTION_TEXT, Status, regime_text, status_text
from tyre_ros.core.errors import TyreRosError
from tyre_ros.fit.data import csv_number
from tyre_ros.tools.common import add_model_options, check_writable_file, model_from_args

REQUIRED = ('vx', 'slip', 'alpha', 'fz')
OPTIONAL = ('camber', 'pressure')


def register(sub: Any) -> None:
    parser = sub.add_parser(
        'eval', help='evaluate a tyre model on a CSV of wheel states',
        description='Evaluate a tyre model row by row. Input columns: vx [m/s], slip [-], '
                    'alpha [rad], fz [N], and for magic_formula optionally camber [rad] and '
                    'pressure [Pa]. The output repeats the inputs and adds fx, fy, mz [N, N*m] '
                    'and every model state column, plus status (ok, or why not).',
        epilog=SIGN_CONVENTION_TEXT, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_model_options(parser)
    parser.add_argument('--input', required=True, metavar='IN.csv', help='input CSV')
    parser.add_argument('--output', required=True, metavar='OUT.csv',
                        help='output CSV (- for standard output)')
    parser.add_argument('--strict', action='store_true',
                        help='exit with status 1 when any row is invalid')
    parser.set_defaults(func=run)


def read_inputs(path: str) -> tuple[dict[str, npt.NDArray[np.float64]], list[str], list[str]]:
    """Columns as float arrays (NaN where a cell is not a number), plus per-row problems."""
    try:
        with open(path, newline='', encoding='utf-8') as handle:
            reader = csv.DictReader(handle)
            header = [h.strip() for h in (reader.fieldnames or [])]
            missing = [c for c in REQUIRED if c not in header]
            if missing:
                raise TyreRosError(f'{path}: missing column(s) {", ".join(missing)}; the '
                                   f'header is {",".join(header) or "(empty)"}')
            reader.fieldnames = header
            present = [c for c in REQUIRED + OPTIONAL if c in header]
            cols: dict[str, list[float]] = {c: [] for c in present}
            problems: list[str] = []
            for row in reader:
                line = reader.line_num
                problem = ''
                for c in present:
                    value, bad = csv_number(row, c)
                    if bad is not None:
                        problem = problem or f'line {line}: column {c}: {bad!r} is not a number'
                    cols[c].append(value)
                problems.append(problem)
    except OSError as exc:
        raise TyreRosError(f'{path}: cannot read: {exc.strerror}') from None
    except (csv.Error, UnicodeDecodeError) as exc:
        raise TyreRosError(f'{path}: malformed CSV: {exc}') from None
    return {c: np.asarray(v, dtype=np.float64) for c, v in cols.items()}, present, problems


def run(args: argparse.Namespace) -> int:
    if args.output != '-':
        check_writable_file(args.output, '--output')  # before the work, not after
    model = model_from_args(args)
    inputs, present, problems = read_inputs(args.input)
    result = model.evaluate(vx=inputs['vx'], slip=inputs['slip'], alpha=inputs['alpha'],
                            fz=inputs['fz'], camber=inputs.get('camber', 0.0),
                            pressure=inputs.get('pressure'))
    columns = result.columns()
    out_names = [n for n in columns if n not in present and n != 'status']
    status = columns['status']
    reasons: Counter[str] = Counter()
    try:
        out = sys.stdout if args.output == '-' else open(args.output, 'w', newline='',
                                                         encoding='utf-8')
    except OSError as exc:
        raise TyreRosError(f'--output {args.output}: cannot write: {exc.strerror}') from None
    try:
        writer = csv.writer(out)
        writer.writerow(present + out_names + ['status'])
        for i in range(status.size):
            code = int(status[i])
            reason = problems[i] or status_text(code)
            if problems[i] or code != Status.OK:
                reasons[reason.split(': ', 1)[-1] if problems[i] else reason] += 1
            cells = [repr(float(inputs[c][i])) for c in present]
            for name in out_names:
                value = columns[name][i]
                cells.append(regime_text(int(value)) if name == 'regime' else repr(float(value)))
            writer.writerow(cells + [reason])
    finally:
        if out is not sys.stdout:
            out.close()
    n = status.size
    bad = sum(reasons.values())
    print(f'tyre-ros eval: {n} rows, {n - bad} valid, {bad} invalid ({model.kind} model)',
          file=sys.stderr)
    for reason, count in reasons.most_common():
        print(f'  {count} x {reason}', file=sys.stderr)
    return 1 if args.strict and bad else 0
