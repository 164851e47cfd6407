"""Least-squares identification of brush parameters (``fit_brush``) and its statistics.

The free parameters are fitted with ``scipy.optimize.least_squares`` (trust-region
reflective, bounds = each ``ParamSpec``'s range) in scaled variables (each parameter divided
by a typical magnitude), on residuals normalised per channel by that channel's peak |force|
in the data, from several starts (the given one and deterministic random perturbations of
it); the best cost wins. Standard errors and correlations come from the Jacobian at the
solution (docs/identification.md).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from tyre_ros.core.brush import evaluate_brush
from tyre_ros.core.errors import TyreModelError
from tyre_ros.core.params import SCHEMA_BY_NAME, BrushParams

from .data import Samples

FloatArray = npt.NDArray[np.float64]

#: Parameters fitted unless told otherwise: the ones the steady forces depend on, less the
#: geometry (unloaded radius and vertical stiffness: from the .tir file or fixed) and the
#: reference loads (only their combination with Cpy0 / mu0 matters; fixed at a nominal load).
DEFAULT_FREE: Final[tuple[str, ...]] = (
    'cpx', 'cpy0', 'cpy_load_gradient', 'mu_x0', 'mu_y0', 'mu_speed_decay',
    'mu_load_gradient')
LOSSES: Final[tuple[str, ...]] = ('linear', 'soft_l1')
CHANNELS: Final[tuple[str, ...]] = ('fx', 'fy', 'mz')
#: |correlation| above which two parameters are reported as not separately identifiable.
CORRELATION_LIMIT: Final[float] = 0.99
#: relative standard error above which a parameter is reported as not identifiable.
REL_STD_LIMIT: Final[float] = 1.0
#: relative standard error above which an identifiable parameter is "poorly determined":
#: its 95 % interval (two standard errors) is wider than +-2 %.
POOR_REL_STD: Final[float] = 0.01
#: singular values below this fraction of the largest (unit-norm columns) are a null space.
NULL_SPACE_RTOL: Final[float] = 1e-7
#: normalised residual given to a sample the trial parameters cannot evaluate.
INVALID_PENALTY: Final[float] = 10.0


@dataclass(frozen=True)
class ErrorRow:
    """Fit error of one channel over one group of samples, in % of the channel's peak."""

    channel: str
    group: str
    n: int
    rms_pct: float
    max_pct: float


@dataclass(frozen=True)
class FitResult:
    """Outcome of ``fit_brush``.

    ``params`` is the fitted, validated parameter set; ``free`` the fitted names (in
    ``correlation``'s order); ``std_errors`` their standard errors (physical units, NaN where
    the data do not determine them); ``unidentifiable`` maps a free name to the reason it
    is not identified. ``errors`` holds RMS and max errors per channel and group ('all',
    'pure', 'combined', 'Fz=...'); ``peaks`` the channel peaks they are relative to.
    """

    params: BrushParams
    free: tuple[str, ...]
    fixed: Mapping[str, float]
    errors: tuple[ErrorRow, ...]
    peaks: Mapping[str, float]
    std_errors: Mapping[str, float]
    correlation: FloatArray
    unidentifiable: Mapping[str, str]
    cost: float
    nfev: int
    starts: int
    best_start: int
    loss: str
    success: bool
    message: str
    seconds: float
    n_samples: int

    def error(self, channel: str, group: str = 'all') -> ErrorRow:
        """The error row of ``channel`` over ``group`` (KeyError when absent)."""
        for row in self.errors:
            if row.channel == channel and row.group == group:
                return row
        raise KeyError(f'no error row for {channel} / {group}')

    @property
    def identified(self) -> tuple[str, ...]:
        """The free parameters the data determine."""
        return tuple(n for n in self.free if n not in self.unidentifiable)

    def relative_std(self, name: str) -> float:
        """Standard error of ``name`` relative to its value (NaN when undefined)."""
        value = abs(getattr(self.params, name))
        std = self.std_errors[name]
        return std / value if value > 0.0 and math.isfinite(std) else math.nan

    @property
    def poorly_determined(self) -> tuple[str, ...]:
        """Identified parameters whose relative standard error exceeds ``POOR_REL_STD``
        (with noise-free data none: the residual, hence every standard error, is ~0)."""
        return tuple(n for n in self.identified if self.relative_std(n) > POOR_REL_STD)

    @property
    def well_determined(self) -> tuple[str, ...]:
        """Identified parameters known to better than ``POOR_REL_STD`` (one sigma)."""
        return tuple(n for n in self.identified if n not in self.poorly_determined)


def _closest(key: str, known: Iterable[str]) -> str:
    close = difflib.get_close_matches(key, list(known), n=1)
    return f' (did you mean {close[0]!r}?)' if close else ''


def check_names(names: Iterable[str], *, option: str) -> None:
    """Raise ``TyreModelError`` for a name that is not a brush parameter."""
    for name in names:
        if name not in SCHEMA_BY_NAME:
            raise TyreModelError(f'unknown brush parameter{_closest(name, SCHEMA_BY_NAME)}',
                                 source=option, key=name)


def predict(params: BrushParams, samples: Samples) -> dict[str, FloatArray]:
    """The brush model's fx, fy, mz at the samples' operating points (numpy path)."""
    r = evaluate_brush(params, vx=samples.vx, slip=samples.slip, alpha=samples.alpha,
                       fz=samples.fz, path='vector')
    return {'fx': r.fx, 'fy': r.fy, 'mz': r.mz}


def initial_guess(samples: Samples, base: BrushParams) -> BrushParams:
    """Start values from the data: tread stiffnesses from the slip stiffnesses near zero
    slip (small-slip brush theory: dFx/dkappa = 2 a^2 Cpx), friction from the peak
    |F|/Fz; everything else from ``base``."""
    p = base
    fz = samples.fz
    dz = fz / p.vertical_stiffness
    a2 = dz * (2.0 * p.unloaded_radius - dz)
    values: dict[str, float] = {}
    small_k = (samples.alpha == 0.0) & (np.abs(samples.slip) > 0.0) & (np.abs(samples.slip)
                                                                       <= 0.02)
    if small_k.any():
        ck = samples.fx[small_k] * (1.0 + samples.slip[small_k]) / samples.slip[small_k]
        values['cpx'] = float(np.median(ck / (2.0 * a2[small_k])))
    small_a = (samples.slip == 0.0) & (np.abs(samples.alpha) > 0.0) & (
        np.abs(samples.alpha) <= math.radians(1.5))
    if small_a.any():
        ca = -samples.fy[small_a] / np.tan(samples.alpha[small_a])
        values['cpy0'] = float(np.median(ca / (2.0 * a2[small_a])))
    values['mu_x0'] = float(np.max(np.abs(samples.fx) / fz))
    values['mu_y0'] = float(np.max(np.abs(samples.fy) / fz))
    good = {}
    for k, v in values.items():
        try:
            good[k] = SCHEMA_BY_NAME[k].check(v)
        except TyreModelError:
            pass
    return dataclasses.replace(p, **good)


def _scales(start: BrushParams, free: Sequence[str]) -> FloatArray:
    out = []
    for name in free:
        spec = SCHEMA_BY_NAME[name]
        value = abs(getattr(start, name))
        out.append(value if value > 0.0 else (abs(spec.default) or 1.0))
    return np.asarray(out, dtype=np.float64)


def _bounds(free: Sequence[str], scale: FloatArray) -> tuple[FloatArray, FloatArray]:
    lo, hi = [], []
    for name, s in zip(free, scale, strict=True):
        spec = SCHEMA_BY_NAME[name]
        span = spec.maximum - spec.minimum
        lo.append((spec.minimum + (0.0 if spec.min_inclusive else 1e-9 * min(span, s))) / s)
        hi.append((spec.maximum - (0.0 if spec.max_inclusive else 1e-9 * min(span, s))) / s)
    return np.asarray(lo), np.asarray(hi)


def fit_brush(samples: Samples, *, fixed: Mapping[str, Any] | None = None,
              free: Sequence[str] | None = None,
              start: BrushParams | Mapping[str, Any] | None = None, loss: str = 'linear',
              starts: int = 4, mz_weight: float = 0.0, seed: int = 0,
              f_scale: float = 0.02) -> FitResult:
    """Fit the brush parameters ``free`` (default ``DEFAULT_FREE`` less ``fixed``) to
    ``samples``.

    ``fixed`` sets parameters that are not fitted; ``start`` gives the start values (a
    ``BrushParams`` or a mapping over the defaults; None: ``initial_guess`` from the data).
    Residuals: (model - data) / channel peak for Fx and Fy, and for Mz times ``mz_weight``
    (0: Mz is reported, not fitted), times sqrt(weight) per row. ``loss`` 'soft_l1' is
    robust to outliers (``f_scale``: the normalised residual where it starts to act).
    ``starts`` >= 1 starts, the first the given one, the others random (seeded by ``seed``).
    """
    t0 = time.perf_counter()
    if loss not in LOSSES:
        raise TyreModelError(f'loss {loss!r} is not one of {", ".join(LOSSES)}', key='loss')
    if starts < 1:
        raise TyreModelError(f'starts must be at least 1, got {starts}', key='starts')
    if len(samples) == 0:
        raise TyreModelError('no samples to fit', source=samples.source)
    fixed = dict(fixed or {})
    check_names(fixed, option='fixed')
    if isinstance(start, BrushParams):
        base = start
    else:
        base = BrushParams.from_mapping(start or {}, source='start')
    base = BrushParams.from_mapping(fixed, source='fixed', base=base)
    if start is None:
        base = initial_guess(samples, base)
        base = BrushParams.from_mapping(fixed, source='fixed', base=base)
    if free is None:
        free_names = tuple(n for n in DEFAULT_FREE if n not in fixed)
    else:
        free_names = tuple(dict.fromkeys(free))
        check_names(free_names, option='free')
        both = [n for n in free_names if n in fixed]
        if both:
            raise TyreModelError('both fixed and free', key=', '.join(both))
    if not free_names:
        raise TyreModelError('nothing to fit: every parameter is fixed', key='free')
    fixed_values = {n: v for n, v in base.as_dict().items() if n not in free_names}

    peaks = {'fx': float(np.max(np.abs(samples.fx))), 'fy': float(np.max(np.abs(samples.fy)))}
    if samples.mz is not None:
        peaks['mz'] = float(np.max(np.abs(samples.mz)))
    for ch, pk in peaks.items():
        if not pk > 0.0:
            raise TyreModelError(f'channel {ch} is zero in every sample: nothing to '
                                 'normalise by', source=samples.source, key=ch)
    sqrt_w = np.sqrt(samples.weight) if samples.weight is not None else None
    use_mz = mz_weight > 0.0 and samples.mz is not None
    targets = [('fx', samples.fx, 1.0), ('fy', samples.fy, 1.0)]
    if use_mz and samples.mz is not None:
        targets.append(('mz', samples.mz, mz_weight))

    scale = _scales(base, free_names)
    lo, hi = _bounds(free_names, scale)
    base_values = base.as_dict()

    def params_of(u: FloatArray) -> BrushParams:
        values = dict(base_values)
        for name, value in zip(free_names, u * scale, strict=True):
            values[name] = float(value)
        return BrushParams(**values)

    def residuals(u: FloatArray) -> FloatArray:
        try:
            p = params_of(u)
        except TyreModelError:
            return np.full(len(targets) * len(samples), INVALID_PENALTY)
        model = predict(p, samples)
        parts = [(model[ch] - data) * (w / peaks[ch]) for ch, data, w in targets]
        r = np.concatenate(parts)
        if sqrt_w is not None:
            r *= np.tile(sqrt_w, len(targets))
        r[~np.isfinite(r)] = INVALID_PENALTY
        return r

    u0 = np.clip(np.asarray([base_values[n] for n in free_names]) / scale, lo, hi)
    rng = np.random.default_rng(seed)
    best: Any = None
    best_k = 0
    nfev = 0
    for k in range(starts):
        if k == 0:
            u_start = u0
        else:
            u_start = np.empty_like(u0)
            for i, name in enumerate(free_names):
                if SCHEMA_BY_NAME[name].minimum >= 0.0 and u0[i] > 0.0:
                    u_start[i] = u0[i] * math.exp(rng.normal(0.0, 0.7))
                else:
                    u_start[i] = u0[i] + rng.normal(0.0, 1.0) * max(abs(u0[i]), 1.0)
            span = hi - lo
            u_start = np.clip(u_start, lo + 1e-6 * np.minimum(span, 1.0),
                              hi - 1e-6 * np.minimum(span, 1.0))
        try:
            res = least_squares(residuals, u_start, bounds=(lo, hi), method='trf',
                                loss=loss, f_scale=f_scale, x_scale='jac', xtol=1e-12,
                                ftol=1e-12, gtol=1e-12, max_nfev=400 * (len(u0) + 1))
        except (ValueError, np.linalg.LinAlgError):
            continue
        nfev += int(res.nfev)
        if best is None or res.cost < best.cost:
            best, best_k = res, k
    if best is None:
        raise TyreModelError('the fit failed from every start', source=samples.source)
    params = params_of(best.x)
    stds, corr, unident = _statistics(best, free_names, scale, params)
    model = predict(params, samples)
    errors = _error_table(samples, model, peaks)
    return FitResult(params=params, free=free_names, fixed=fixed_values, errors=errors,
                     peaks=peaks, std_errors=stds, correlation=corr, unidentifiable=unident,
                     cost=float(best.cost), nfev=nfev, starts=starts, best_start=best_k,
                     loss=loss, success=bool(best.success), message=str(best.message),
                     seconds=time.perf_counter() - t0, n_samples=len(samples))


def _statistics(res: Any, free: tuple[str, ...], scale: FloatArray,
                params: BrushParams) -> tuple[dict[str, float], FloatArray, dict[str, str]]:
    """Standard errors, correlation matrix and unidentifiable parameters from the Jacobian
    at the solution (Gauss-Newton covariance s^2 (J^T J)^-1, through the SVD)."""
    jac = np.asarray(res.jac, dtype=np.float64)
    m, n = jac.shape
    dof = max(m - n, 1)
    s2 = 2.0 * float(res.cost) / dof
    norms = np.linalg.norm(jac, axis=0)
    unident: dict[str, str] = {}
    dead = norms <= 1e-12 * max(float(norms.max()), 1e-300)
    for i in np.flatnonzero(dead):
        unident[free[i]] = 'no effect on the fitted forces (zero Jacobian column)'
    live = np.flatnonzero(~dead)
    corr = np.full((n, n), np.nan)
    std = np.full(n, np.nan)
    if live.size:
        jn = jac[:, live] / norms[live]
        _, sv, vt = np.linalg.svd(jn, full_matrices=False)
        null = sv < NULL_SPACE_RTOL * sv[0]
        for k in np.flatnonzero(null):
            involved = [free[live[i]] for i in np.flatnonzero(np.abs(vt[k]) > 0.1)]
            for name in involved:
                others = ', '.join(o for o in involved if o != name)
                unident.setdefault(name, f'only a combination with {others} is determined')
        keep = ~null
        v = vt[keep].T
        cov_n = (v / sv[keep] ** 2) @ v.T
        d = np.sqrt(np.diag(cov_n))
        with np.errstate(invalid='ignore', divide='ignore'):
            c = cov_n / np.outer(d, d)
        for a, ia in enumerate(live):
            std[ia] = math.sqrt(s2) * d[a] / norms[ia] * scale[ia]
            for b, ib in enumerate(live):
                corr[ia, ib] = c[a, b]
        for name in [free[i] for i in live if free[i] in unident]:
            std[free.index(name)] = math.nan
        for a, ia in enumerate(live):
            for b, ib in enumerate(live):
                if b != a and abs(c[a, b]) > CORRELATION_LIMIT:
                    unident.setdefault(free[ia], f'correlated with {free[ib]} '
                                                 f'(r = {c[a, b]:+.4f})')
    for i, name in enumerate(free):
        value = abs(getattr(params, name))
        if name not in unident and math.isfinite(std[i]) and std[i] > REL_STD_LIMIT * value:
            unident[name] = (f'standard error {std[i]:.3g} exceeds {REL_STD_LIMIT:.0%} of the '
                             f'value {getattr(params, name):.4g}')
    return dict(zip(free, (float(s) for s in std), strict=True)), corr, unident


def load_groups(fz: FloatArray) -> list[tuple[str, npt.NDArray[np.bool_]]]:
    """Groups of samples by load: the distinct loads (rounded to 10 N) when there are at
    most 6, otherwise 4 quantile bins."""
    rounded = np.round(fz, -1)
    levels = np.unique(rounded)
    if levels.size <= 6:
        return [(f'Fz={lv:.0f}N', rounded == lv) for lv in levels]
    edges = np.quantile(fz, np.linspace(0.0, 1.0, 5))
    groups = []
    for i in range(4):
        lo, hi = edges[i], edges[i + 1]
        mask = (fz >= lo) & ((fz < hi) if i < 3 else (fz <= hi))
        groups.append((f'Fz={lo:.0f}-{hi:.0f}N', mask))
    return groups


def _error_table(samples: Samples, model: Mapping[str, FloatArray],
                 peaks: Mapping[str, float]) -> tuple[ErrorRow, ...]:
    pure = (samples.slip == 0.0) | (samples.alpha == 0.0)
    groups = [('all', np.ones(len(samples), dtype=bool)), ('pure', pure),
              ('combined', ~pure), *load_groups(samples.fz)]
    data = {'fx': samples.fx, 'fy': samples.fy, 'mz': samples.mz}
    rows = []
    for ch in CHANNELS:
        ref = data[ch]
        if ref is None:
            continue
        err = (model[ch] - ref) / peaks[ch] * 100.0
        for name, mask in groups:
            if not mask.any():
                continue
            e = err[mask]
            rows.append(ErrorRow(ch, name, int(mask.sum()), float(np.sqrt(np.mean(e * e))),
                                 float(np.max(np.abs(e)))))
    return tuple(rows)


__all__ = ['CHANNELS', 'DEFAULT_FREE', 'LOSSES', 'ErrorRow', 'FitResult', 'check_names',
           'fit_brush', 'initial_guess', 'load_groups', 'predict']
