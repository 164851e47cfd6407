"""Samples to fit the brush model to: a Magic Formula grid from a ``.tir`` file, or
measured rows from a CSV file (units and signs: MODEL.md section 1, ISO-W)."""

from __future__ import annotations

import csv
import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Final

import numpy as np
import numpy.typing as npt

from tyre_ros.core.conventions import ALPHA_LIMIT, FZ_MAX, SLIP_LOCKED, SLIP_MAX, VX_MAX
from tyre_ros.core.errors import TyreModelError
from tyre_ros.core.magic_formula import evaluate_mf
from tyre_ros.core.tir import TirTyre

FloatArray = npt.NDArray[np.float64]

REQUIRED_COLUMNS: Final[tuple[str, ...]] = ('vx', 'slip', 'alpha', 'fz', 'fx', 'fy')
OPTIONAL_COLUMNS: Final[tuple[str, ...]] = ('mz', 'camber', 'weight')

#: The default grid (docs/identification.md): loads as multiples of FNOMIN, the slip ratio
#: and slip angle ranges and the numbers of points.
GRID_LOAD_FACTORS: Final[tuple[float, ...]] = (0.5, 1.0, 1.5)
GRID_KAPPA_MAX: Final[float] = 0.2
GRID_ALPHA_MAX_DEG: Final[float] = 10.0
GRID_PURE_POINTS: Final[int] = 41
GRID_COMBINED_POINTS: Final[int] = 21
#: Sections of a .tir file without which the grid means nothing.
NEEDED_SECTIONS: Final[tuple[str, ...]] = ('LONGITUDINAL_COEFFICIENTS', 'LATERAL_COEFFICIENTS')


@dataclass(frozen=True)
class Samples:
    """Operating points and measured (or reference) forces, equal-length 1-D arrays.

    ``mz`` is None when the data have no aligning moment; ``weight`` multiplies each row's
    squared residual (ones when not given); ``notes`` says what was dropped or skipped.
    """

    vx: FloatArray
    slip: FloatArray
    alpha: FloatArray
    fz: FloatArray
    fx: FloatArray
    fy: FloatArray
    mz: FloatArray | None = None
    camber: FloatArray | None = None
    weight: FloatArray | None = None
    source: str = '<samples>'
    notes: tuple[str, ...] = field(default=())

    def __len__(self) -> int:
        return int(self.fx.size)

    def subset(self, mask: npt.NDArray[np.bool_]) -> Samples:
        """The rows where ``mask`` is True."""
        def pick(a: FloatArray | None) -> FloatArray | None:
            return None if a is None else a[mask]
        return Samples(vx=self.vx[mask], slip=self.slip[mask], alpha=self.alpha[mask],
                       fz=self.fz[mask], fx=self.fx[mask], fy=self.fy[mask],
                       mz=pick(self.mz), camber=pick(self.camber), weight=pick(self.weight),
                       source=self.source, notes=self.notes)


def check_tir_sections(tyre: TirTyre) -> None:
    """Raise ``TyreModelError`` when the file lacks the force sections the fit needs."""
    present = set(tyre.sections.values())
    missing = [s for s in NEEDED_SECTIONS if s not in present]
    if missing:
        raise TyreModelError(
            f'the property file has no [{"], [".join(missing)}] section(s): the Magic '
            'Formula forces to fit are undefined', source=tyre.source)


def grid_inputs(fnomin: float, vx: float) -> dict[str, FloatArray]:
    """The default grid's operating points: at each load, pure longitudinal slip
    (|kappa| <= 0.2, alpha = 0), pure side slip (|alpha| <= 10 deg, kappa = 0) and the
    combined grid of both (excluding the axes)."""
    kp = np.linspace(-GRID_KAPPA_MAX, GRID_KAPPA_MAX, GRID_PURE_POINTS)
    ap = np.radians(np.linspace(-GRID_ALPHA_MAX_DEG, GRID_ALPHA_MAX_DEG, GRID_PURE_POINTS))
    kc = np.linspace(-GRID_KAPPA_MAX, GRID_KAPPA_MAX, GRID_COMBINED_POINTS)
    ac = np.radians(np.linspace(-GRID_ALPHA_MAX_DEG, GRID_ALPHA_MAX_DEG,
                                GRID_COMBINED_POINTS))
    kk, aa = np.meshgrid(kc, ac, indexing='ij')
    both = (kk != 0.0) & (aa != 0.0)
    slip_one = np.concatenate([kp, np.zeros(ap.size), kk[both]])
    alpha_one = np.concatenate([np.zeros(kp.size), ap, aa[both]])
    loads = [f * fnomin for f in GRID_LOAD_FACTORS]
    n = slip_one.size
    return {'vx': np.full(n * len(loads), float(vx)), 'slip': np.tile(slip_one, len(loads)),
            'alpha': np.tile(alpha_one, len(loads)), 'fz': np.repeat(np.asarray(loads), n)}


def samples_from_tir(tyre: TirTyre) -> Samples:
    """The Magic Formula of ``tyre`` on the default grid at the file's LONGVL (camber 0,
    the file's inflation pressure). Samples the file cannot evaluate are dropped (noted)."""
    check_tir_sections(tyre)
    fnomin = float(tyre['FNOMIN'])
    vx = float(tyre.get('LONGVL') or 16.7)
    grid = grid_inputs(fnomin, vx)
    res = evaluate_mf(tyre, vx=grid['vx'], slip=grid['slip'], alpha=grid['alpha'],
                      fz=grid['fz'], path='vector')
    ok = np.isfinite(res.fx) & np.isfinite(res.fy)
    notes = []
    if not ok.all():
        notes.append(f'{int((~ok).sum())} grid points not evaluable by the file, dropped')
    if bool(res.out_of_range[ok].any()):
        notes.append(f'{int(res.out_of_range[ok].sum())} grid points outside its '
                     'validity ranges (evaluated as given)')
    mz = res.mz if bool(np.isfinite(res.mz[ok]).all()) else None
    samples = Samples(vx=grid['vx'], slip=grid['slip'], alpha=grid['alpha'], fz=grid['fz'],
                      fx=np.asarray(res.fx, dtype=np.float64),
                      fy=np.asarray(res.fy, dtype=np.float64), mz=mz, source=tyre.source,
                      notes=tuple(notes))
    return samples.subset(ok)


def csv_number(row: Mapping[str, str | None], column: str) -> tuple[float, str | None]:
    """The cell of ``column`` in a ``csv.DictReader`` row as a float (surrounding blanks
    ignored); ``(NaN, the stripped cell)`` when it is not a number (a missing cell is '').
    What a number is for every CSV input (``read_samples_csv``, ``tyre-ros eval``)."""
    cell = (row.get(column) or '').strip()
    try:
        return float(cell), None
    except ValueError:
        return math.nan, cell


def read_samples_csv(path: str) -> Samples:
    """Rows of a CSV file (columns ``REQUIRED_COLUMNS``, optionally ``OPTIONAL_COLUMNS``).

    Rows with a cell that is not a number, NaN or infinite values, or values outside the
    brush model's domain (|vx| > VX_MAX, slip outside [-1, SLIP_MAX], |alpha| >= pi/2,
    fz <= 0 or > FZ_MAX, weight < 0) are skipped; ``notes`` counts them by reason. Raises
    ``TyreModelError`` for an unreadable or empty file, missing columns or no valid row.
    """
    try:
        with open(path, newline='', encoding='utf-8') as handle:
            reader = csv.DictReader(handle)
            header = [h.strip() for h in (reader.fieldnames or [])]
            if not header:
                raise TyreModelError('empty CSV file (no header)', source=path)
            missing = [c for c in REQUIRED_COLUMNS if c not in header]
            if missing:
                raise TyreModelError(
                    f'missing column(s) {", ".join(missing)}; the header is '
                    f'{",".join(header)}; needed: {",".join(REQUIRED_COLUMNS)}', source=path)
            reader.fieldnames = header
            present = [c for c in REQUIRED_COLUMNS + OPTIONAL_COLUMNS if c in header]
            rows: list[list[float]] = []
            reasons: Counter[str] = Counter()
            first: dict[str, int] = {}
            for row in reader:
                values: list[float] = []
                reason = ''
                for c in present:
                    value, bad = csv_number(row, c)
                    if bad is not None:
                        reason = reason or f'column {c}: not a number'
                    if not reason and not math.isfinite(value):
                        reason = f'column {c}: not finite'
                    values.append(value)
                if not reason:
                    reason = _range_problem(dict(zip(present, values, strict=True)))
                if reason:
                    reasons[reason] += 1
                    first.setdefault(reason, reader.line_num)
                    continue
                rows.append(values)
    except OSError as exc:
        raise TyreModelError(f'cannot read: {exc.strerror}', source=path) from None
    except (csv.Error, UnicodeDecodeError) as exc:
        raise TyreModelError(f'malformed CSV: {exc}', source=path) from None
    notes = tuple(f'{n} row(s) skipped: {r} (first at line {first[r]})'
                  for r, n in reasons.most_common())
    if not rows:
        if not reasons:
            raise TyreModelError('no data rows', source=path)
        raise TyreModelError(f'no valid row: {"; ".join(notes)}', source=path)
    table = np.asarray(rows, dtype=np.float64).T
    cols = dict(zip(present, table, strict=True))
    return Samples(vx=cols['vx'], slip=cols['slip'], alpha=cols['alpha'], fz=cols['fz'],
                   fx=cols['fx'], fy=cols['fy'], mz=cols.get('mz'), camber=cols.get('camber'),
                   weight=cols.get('weight'), source=path, notes=notes)


def _range_problem(row: dict[str, float]) -> str:
    """Why a row is outside the model's domain ('' when it is inside)."""
    if abs(row['vx']) > VX_MAX:
        return f'vx beyond +-{VX_MAX:g} m/s'
    if not SLIP_LOCKED <= row['slip'] <= SLIP_MAX:
        return f'slip outside [{SLIP_LOCKED:g}, {SLIP_MAX:g}]'
    if abs(row['alpha']) >= ALPHA_LIMIT:
        return 'alpha outside (-pi/2, pi/2) rad'
    if not 0.0 < row['fz'] <= FZ_MAX:
        return f'fz outside (0, {FZ_MAX:g}] N'
    if row.get('weight', 1.0) < 0.0:
        return 'weight negative'
    return ''
