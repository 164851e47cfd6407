"""The Sorniotti-Vigliani (2006) anisotropic brush model, as restored in MODEL.md.

``evaluate_brush`` is the closed form of MODEL.md sections 2-3: a parabolic pressure
distribution over a contact patch of half-length ``a`` (eq. 5, exact form), anisotropic
tread stiffness, adhesion from the leading edge to the transition point ``xt`` (eq. 27) and
sliding behind it, the friction ellipse (cos for x, sin for y: MODEL.md's correction),
friction falling with sliding speed in the sliding region (42) and load-dependent friction
(43) and lateral stiffness (44). Forces are reported in the ISO-W frame: ``fx`` = (32),
``fy`` = -(33), ``mz`` = -(34).

The closed form is written in the dimensionless transition point xi = xt/a in [-1, 1]:

* adhesion share of the stiffness integral: ``(1 - xi)^2 / 2`` (times a^2)
* share of the load in the sliding region: ``(1 + xi)^2 (2 - xi) / 4``
* adhesion moment: ``(1 - xi)^2 (1 + 2 xi) / 6`` (times a^3)
* sliding moment: ``-3 (1 - xi^2)^2 / 16`` (times a)

which are the paper's polynomials (32)-(34) factored; the factored form keeps full precision
at both ends (free rolling, xi = -1, and the total-sliding threshold, xi = 1).

Two code paths compute the same equations: a chunked numpy path for arrays and a scalar
``math`` path for small batches (a 4-wheel call), where numpy's per-call overhead would
dominate. The tests hold both to an independent numerical integration of the distributed
forces.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Final, NamedTuple

import numpy as np
import numpy.typing as npt

from .conventions import (ALPHA_LIMIT, FZ_MAX, SLIP_LOCKED, SLIP_MAX, VX_MAX, Regime, Status,
                          status_text)
from .params import BrushParams

FloatArray = npt.NDArray[np.float64]
ArrayLike = npt.ArrayLike

#: Batches up to this size use the scalar path.
SMALL_BATCH: Final[int] = 8
#: The implementations ``evaluate_brush`` can be asked for.
PATHS: Final[tuple[str, ...]] = ('auto', 'scalar', 'vector')
#: Chunk length of the numpy path: temporaries stay in cache and below glibc's 128 KiB
#: mmap threshold (larger chunks page-fault on every temporary and run slower).
CHUNK: Final[int] = 8192

_NAN = float('nan')


class BrushResult(NamedTuple):
    """Named output arrays of ``evaluate_brush``, all of the broadcast input shape.

    Forces in N and moments in N*m (ISO-W); lengths in m; speeds in m/s; angles in rad.
    ``regime`` holds ``Regime`` codes and ``status`` holds ``Status`` codes (0 = ok).
    Invalid samples have NaN in every float output.
    """

    fx: FloatArray
    fy: FloatArray
    mz: FloatArray
    contact_half_length: FloatArray
    transition_x: FloatArray
    adhesion_fraction: FloatArray
    mu_adhesion: FloatArray
    mu_sliding: FloatArray
    sliding_speed: FloatArray
    cpy: FloatArray
    theta: FloatArray
    beta: FloatArray
    friction_used: FloatArray
    regime: npt.NDArray[np.int8]
    status: npt.NDArray[np.uint8]

    @property
    def mx(self) -> FloatArray:
        """Overturning moment: the brush model has none (zeros, NaN where invalid)."""
        return self.fx * 0.0

    @property
    def my(self) -> FloatArray:
        """Rolling-resistance moment: the brush model has none (zeros, NaN where invalid)."""
        return self.fx * 0.0

    def columns(self) -> dict[str, npt.NDArray[np.generic]]:
        """Every output as ``{name: array}``, in declaration order (for CSV and bags)."""
        return dict(zip(self._fields, self, strict=True))

    def patch_columns(self) -> dict[str, npt.NDArray[np.generic]]:
        """The contact-patch state (MODEL.md section 4)."""
        return {name: getattr(self, name) for name in PATCH_FIELDS}

    def reasons(self) -> list[str]:
        """One human-readable status per sample (flattened), e.g. ``'ok'``."""
        return [status_text(int(code)) for code in self.status.ravel()]


#: The patch-state fields of ``BrushResult``.
PATCH_FIELDS: Final[tuple[str, ...]] = (
    'contact_half_length', 'transition_x', 'adhesion_fraction', 'regime', 'mu_adhesion',
    'mu_sliding', 'sliding_speed', 'cpy', 'theta', 'beta', 'friction_used')
_FLOAT_FIELDS: Final[tuple[str, ...]] = BrushResult._fields[:-2]  # regime, status last


def evaluate_brush(params: BrushParams, *, vx: ArrayLike, slip: ArrayLike, alpha: ArrayLike,
                   fz: ArrayLike, path: str = 'auto') -> BrushResult:
    """Evaluate the brush model on broadcastable inputs (units and signs: MODEL.md §1).

    Never raises for bad samples: a NaN or infinite input, ``slip < -1``,
    ``|alpha| >= pi/2``, an input beyond the numeric domain (``|vx| > VX_MAX``,
    ``slip > SLIP_MAX``, ``fz > FZ_MAX``), a load whose deflection reaches the unloaded
    radius, or a load at which friction or lateral stiffness would not be positive gives
    NaN outputs and a ``status`` naming the problem for that sample only. ``fz <= 0`` gives
    zero forces and regime ``AIRBORNE`` (the load-dependent terms at zero load). Last, any
    sample whose outputs are not all finite gets ``NON_FINITE_RESULT`` and NaN outputs: a
    status ``OK`` always means finite outputs, and both paths give the same status.

    ``path`` picks the implementation: ``'auto'`` (scalar for at most ``SMALL_BATCH``
    samples, numpy otherwise), ``'scalar'`` or ``'vector'``. The two agree to ~1e-12
    relative but not bit for bit (numpy's SIMD ``tan`` is not libm's), so a replay that
    must reproduce a node's output exactly asks for the path the node used.
    """
    if path not in PATHS:
        raise ValueError(f'path {path!r} is not one of {", ".join(PATHS)}')
    inputs = (vx, slip, alpha, fz)
    if path != 'vector' and all(isinstance(v, list) for v in inputs):
        lists = [v for v in inputs if isinstance(v, list)]
        if 0 < len(lists[0]) <= SMALL_BATCH and len({len(v) for v in lists}) == 1:
            return _small_rows(params, lists, (len(lists[0]),))  # the node's call
    flat, shape = _flatten(inputs)
    n = flat[0].size
    if n and (path == 'scalar' or (path == 'auto' and n <= SMALL_BATCH)):
        return _small_batch(params, flat, shape)
    return _vector_batch(params, flat, shape)


def _vector_batch(params: BrushParams, flat: list[FloatArray],
                  shape: tuple[int, ...]) -> BrushResult:
    """The numpy path, chunk by chunk, into preallocated outputs of ``shape``."""
    n = flat[0].size
    block = np.empty((len(_FLOAT_FIELDS), n))  # one row per float output (one finite check)
    buf = dict(zip(_FLOAT_FIELDS, block, strict=True))
    regime = np.empty(n, dtype=np.int8)
    status = np.empty(n, dtype=np.uint8)
    vx_, slip_, alpha_, fz_ = flat
    for lo in range(0, n, CHUNK):
        hi = min(n, lo + CHUNK)
        _vector(params, vx_[lo:hi], slip_[lo:hi], alpha_[lo:hi], fz_[lo:hi],
                {k: v[lo:hi] for k, v in buf.items()}, block[:, lo:hi], regime[lo:hi],
                status[lo:hi])
    shaped = {k: v.reshape(shape) for k, v in buf.items()}
    return BrushResult(regime=regime.reshape(shape), status=status.reshape(shape), **shaped)


def _flatten(inputs: tuple[ArrayLike, ...]) -> tuple[list[FloatArray], tuple[int, ...]]:
    """The inputs as equal-length 1-D float64 arrays, and their broadcast shape."""
    if all(type(v) is np.ndarray and v.ndim == 1 and v.dtype == np.float64 for v in inputs):
        arrays: list[FloatArray] = [v for v in inputs if isinstance(v, np.ndarray)]
        if len({v.size for v in arrays}) == 1:  # the node's and the replay's case
            return arrays, arrays[0].shape
    full = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in inputs))
    return [np.ascontiguousarray(v).reshape(-1) for v in full], full[0].shape


def _small_batch(params: BrushParams, flat: list[FloatArray],
                 shape: tuple[int, ...]) -> BrushResult:
    """The scalar path over a few samples, packed into arrays of ``shape``."""
    return _small_rows(params, [v.tolist() for v in flat], shape)


def _small_rows(params: BrushParams, cols: Sequence[list[float]],
                shape: tuple[int, ...]) -> BrushResult:
    """The scalar path over equal-length lists of samples."""
    n = len(cols[0])
    key, row = _ROW_FN
    if key is not params:
        row = scalar_row_fn(params)
        _set_row_fn(params, row)
    # (the row function turns Python's arithmetic exceptions, e.g. a division by zero with
    # parameters set beyond the schema, into NON_FINITE_RESULT rows)
    rows = [row(float(v), float(s), float(a), float(f))
            for v, s, a, f in zip(*cols, strict=True)]
    table = np.array(rows, dtype=np.float64).reshape(n, _N_OUT).T
    if shape != (n,):
        table = table.reshape((_N_OUT, *shape))
    return BrushResult(*table[:-2], table[-2].astype(np.int8),  # type: ignore[call-arg]
                       table[-1].astype(np.uint8))


# --- scalar path --------------------------------------------------------------------------

_N_OUT: Final[int] = len(_FLOAT_FIELDS) + 2
_INVALID_ROW: Final[tuple[float, ...]] = (_NAN,) * len(_FLOAT_FIELDS)
_INF: Final[float] = math.inf
#: the last parameter set's bound row function (see ``_scalar``)
_ROW_FN: tuple[object, Callable[[float, float, float, float], tuple[float, ...]]] = (
    None, lambda vx, s, alpha, fz: ())


def _invalid(code: Status) -> tuple[float, ...]:
    return _INVALID_ROW + (float(Regime.INVALID), float(code))


def _scalar(p: BrushParams, vx: float, s: float, alpha: float, fz: float) -> tuple[float, ...]:
    """One sample; returns the float fields in ``_FLOAT_FIELDS`` order, regime, status.

    The equations are written once, in ``scalar_row_fn`` (parameters bound); this is that
    function for ``p``, built once per parameter set (the last one is kept)."""
    key, row = _ROW_FN
    if key is not p:
        row = scalar_row_fn(p)
        _set_row_fn(p, row)
    return row(vx, s, alpha, fz)


def _set_row_fn(p: BrushParams, row: Callable[[float, float, float, float],
                                              tuple[float, ...]]) -> None:
    global _ROW_FN
    _ROW_FN = (p, row)  # one assignment: a reader sees the old pair or the new one


def _scalar_or_guard(p: BrushParams, vx: float, s: float, alpha: float,
                     fz: float) -> tuple[float, ...]:
    """``_scalar``, with Python's arithmetic exceptions as ``NON_FINITE_RESULT`` (numpy
    gives inf or NaN there, which the vector path's guard finds)."""
    try:
        return _scalar(p, vx, s, alpha, fz)
    except ArithmeticError:
        return _invalid(Status.NON_FINITE_RESULT)


#: Values in a ``scalar_row``: the float fields, then regime and status (as floats).
ROW_LENGTH: Final[int] = _N_OUT
#: ``scalar_row`` itself: what ``evaluate_brush`` computes for one sample of a small batch
#: (``path='auto'`` up to ``SMALL_BATCH`` samples, or ``'scalar'``), for callers that
#: evaluate wheel by wheel and pack once with ``result_from_table`` (bit for bit the same
#: result; the inputs must be Python floats)
scalar_row: Final = _scalar_or_guard


def scalar_row_fn(p: BrushParams) -> Callable[[float, float, float, float], tuple[float, ...]]:
    """``scalar_row`` with the parameters bound (the hot path of a caller that evaluates
    wheel by wheel): ``_scalar``'s statements with its parameter, constant and ``math``
    look-ups made once. This is where the scalar path's equations are written: ``_scalar``
    (every small batch) calls it, and ``core/brush_exact.py`` mirrors it on arrays."""
    cpx = p.cpx
    cpy0 = p.cpy0
    cpy_load_gradient = p.cpy_load_gradient
    cpy_reference_load = p.cpy_reference_load
    mu_load_gradient = p.mu_load_gradient
    mu_reference_load = p.mu_reference_load
    mu_speed_decay = p.mu_speed_decay
    mu_x0 = p.mu_x0
    mu_y0 = p.mu_y0
    unloaded_radius = p.unloaded_radius
    vertical_stiffness = p.vertical_stiffness
    tan, sqrt, atan2, isfinite = math.tan, math.sqrt, math.atan2, math.isfinite
    vx_max, slip_locked, slip_max, alpha_limit, fz_max, inf = (
        VX_MAX, SLIP_LOCKED, SLIP_MAX, ALPHA_LIMIT, FZ_MAX, _INF)
    total, partial = float(Regime.TOTAL_SLIDING), float(Regime.PARTIAL_SLIDING)
    rolling, airborne, ok = float(Regime.ROLLING), float(Regime.AIRBORNE), float(Status.OK)
    invalid_non_finite_result = _invalid(Status.NON_FINITE_RESULT)
    invalid_load_beyond_model = _invalid(Status.LOAD_BEYOND_MODEL)
    invalid_stiffness_not_positive = _invalid(Status.STIFFNESS_NOT_POSITIVE)
    invalid_friction_not_positive = _invalid(Status.FRICTION_NOT_POSITIVE)

    def row(vx: float, s: float, alpha: float, fz: float) -> tuple[float, ...]:
        try:
            # the input domain in one test (comparisons are False for NaN, so NaN and inf fail it)
            if not (abs(vx) <= vx_max and slip_locked <= s <= slip_max and abs(alpha) < alpha_limit
                    and -inf < fz <= fz_max):
                return _invalid(_input_status(vx, s, alpha, fz))
            fzl = fz if fz > 0.0 else 0.0  # an airborne wheel carries no load
            ta = tan(alpha)
            # the norms as the vector path computes them (sqrt of the sum of squares, not hypot):
            # the quantities the status depends on (mu, Cpy, deflection) are then the same numbers
            # in both paths, up to the ulps of libm's tan against numpy's
            vs_norm = sqrt(s * s + ta * ta)
            vs = abs(vx) * vs_norm
            if vs_norm > 0.0:
                cos_b, sin_b = s / vs_norm, ta / vs_norm
            else:
                cos_b, sin_b = 1.0, 0.0
            beta = atan2(ta, s)
            dmu = mu_load_gradient * (fzl - mu_reference_load)
            cpy = cpy0 + cpy_load_gradient * (fzl - cpy_reference_load)
            gx = cpx * s
            gy = cpy * ta
            th_norm = sqrt(gx * gx + gy * gy)
            if th_norm > 0.0:
                cos_t, sin_t = gx / th_norm, gy / th_norm
            else:
                cos_t, sin_t = 1.0, 0.0
            theta = atan2(gy, gx)
            cx_, cy_ = mu_x0 * cos_t, mu_y0 * sin_t
            mu_adh = sqrt(cx_ * cx_ + cy_ * cy_) + dmu
            cx_, cy_ = mu_x0 * cos_b, mu_y0 * sin_b
            mu_sl = sqrt(cx_ * cx_ + cy_ * cy_) / (1.0 + mu_speed_decay * vs) + dmu
            if fz <= 0.0:
                if not isfinite(mu_adh + mu_sl + vs + cpy + theta + beta):  # the last guard
                    return invalid_non_finite_result
                return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, mu_adh, mu_sl, vs, cpy, theta, beta, 0.0,
                        airborne, ok)
            dz = fz / vertical_stiffness
            r0 = unloaded_radius
            if dz >= r0:
                return invalid_load_beyond_model
            if cpy <= 0.0:
                return invalid_stiffness_not_positive
            if mu_adh <= 0.0 or mu_sl <= 0.0:
                return invalid_friction_not_positive
            a2 = dz * (2.0 * r0 - dz)
            a = sqrt(a2)
            onep = 1.0 + s
            h = 3.0 * mu_adh * fz * onep
            # xi = xt/a (27); total sliding (28) where it reaches 1; h = 0 only for a locked wheel
            xi = min(4.0 * a2 * th_norm / h - 1.0, 1.0) if h > 0.0 else 1.0
            if xi >= 1.0:
                regime = total
            else:
                regime = partial if th_norm > 0.0 else rolling
            inv_onep = 1.0 / onep if onep > 0.0 else 1.0  # the adhesion terms vanish where s = -1
            sx, sy = s * inv_onep, ta * inv_onep
            one_m = 1.0 - xi
            one_p = 1.0 + xi
            k_adh = 0.5 * a2 * one_m * one_m
            f_sl = mu_sl * fz * 0.25 * one_p * one_p * (2.0 - xi)
            fx = cpx * k_adh * sx + f_sl * cos_b
            fy = -(cpy * k_adh * sy + f_sl * sin_b)
            # (1 - xi^2)^2 as a product: correctly rounded, the same in numpy (x ** 2 is libm's
            # pow, which numpy would not reproduce; a finite overflow gives inf, not an error)
            op = one_m * one_p
            mz = -(cpy * a2 * a * one_m * one_m * (1.0 + 2.0 * xi) / 6.0 * sy
                   - 0.1875 * mu_sl * fz * a * (op * op) * sin_b)
            used = sqrt(fx * fx + fy * fy) / fz
            xt = xi * a
            frac = 0.5 * one_m
            # the last guard: every output finite (a sum of finite outputs cannot overflow here)
            if not isfinite(fx + fy + mz + a + xt + frac + mu_adh + mu_sl + vs + cpy + theta
                                 + beta + used):
                return invalid_non_finite_result
            return (fx, fy, mz, a, xt, frac, mu_adh, mu_sl, vs, cpy, theta, beta, used,
                    regime, ok)
        except ArithmeticError:  # as scalar_row
            return invalid_non_finite_result

    return row


def result_from_table(table: FloatArray) -> BrushResult:
    """The ``BrushResult`` of ``ROW_LENGTH`` rows of ``scalar_row`` values (``table[k]``: the
    k-th value of every sample, any shape), built as ``evaluate_brush``'s scalar path does."""
    rows = list(table)
    rows[-2] = rows[-2].astype(np.int8)
    rows[-1] = rows[-1].astype(np.uint8)
    result: BrushResult = _new_result(BrushResult, rows)  # without the Python-level __new__
    return result


_new_result: Final = tuple.__new__


def _input_status(vx: float, s: float, alpha: float, fz: float) -> Status:
    """Why a sample is outside the input domain (first reason wins)."""
    if math.isnan(vx) or math.isnan(s) or math.isnan(alpha) or math.isnan(fz):
        return Status.NAN_INPUT
    if math.isinf(vx) or math.isinf(s) or math.isinf(alpha) or math.isinf(fz):
        return Status.INF_INPUT
    if s < SLIP_LOCKED:
        return Status.SLIP_BELOW_LOCKED
    if abs(alpha) >= ALPHA_LIMIT:
        return Status.ALPHA_OUT_OF_RANGE
    return Status.INPUT_BEYOND_DOMAIN  # |vx| > VX_MAX, slip > SLIP_MAX or fz > FZ_MAX


# --- vector path --------------------------------------------------------------------------

def _vector(p: BrushParams, vx: FloatArray, s: FloatArray, alpha: FloatArray, fz: FloatArray,
            out: dict[str, FloatArray], block: FloatArray, regime: npt.NDArray[np.int8],
            status: npt.NDArray[np.uint8]) -> None:
    """One chunk of the numpy path; writes into ``out`` (rows of ``block``), ``regime`` and
    ``status``.

    Written for speed: ``sqrt(x*x + y*y)`` instead of ``hypot`` (8x faster here, and inputs
    are bounded by the domain), 0/0 guards by adding the zero mask instead of ``where``, and
    the detailed validity checks only when a cheap combined check finds a bad sample.
    """
    with np.errstate(all='ignore'):
        loaded = fz > 0.0
        all_loaded = bool(loaded.all())
        fzl = fz if all_loaded else np.where(loaded, fz, 0.0)  # airborne: no load
        ta = np.tan(alpha)
        vs_norm = np.sqrt(s * s + ta * ta)
        vs = out['sliding_speed']
        np.multiply(np.abs(vx), vs_norm, out=vs)
        rest = vs_norm == 0.0
        denom = vs_norm + rest
        cos_b = (s + rest) / denom          # direction of sliding; (1, 0) at rest
        sin_b = ta / denom
        dmu = p.mu_load_gradient * (fzl - p.mu_reference_load)
        cpy = out['cpy']
        np.multiply(p.cpy_load_gradient, fzl - p.cpy_reference_load, out=cpy)
        cpy += p.cpy0
        gx = p.cpx * s
        gy = cpy * ta
        th_norm = np.sqrt(gx * gx + gy * gy)
        still = th_norm == 0.0
        denom = th_norm + still
        cos_t = (gx + still) / denom        # direction of the adhesion force; (1, 0) at rest
        sin_t = gy / denom
        cos_t *= p.mu_x0
        sin_t *= p.mu_y0
        mu_adh = out['mu_adhesion']
        np.sqrt(cos_t * cos_t + sin_t * sin_t, out=mu_adh)
        mu_adh += dmu
        cos_m = p.mu_x0 * cos_b
        sin_m = p.mu_y0 * sin_b
        mu_sl = out['mu_sliding']
        np.sqrt(cos_m * cos_m + sin_m * sin_m, out=mu_sl)
        mu_sl /= p.mu_speed_decay * vs + 1.0
        mu_sl += dmu
        dz = fzl / p.vertical_stiffness
        a2 = dz * (2.0 * p.unloaded_radius - dz)
        a = out['contact_half_length']
        np.sqrt(a2, out=a)
        onep = 1.0 + s
        locked = onep == 0.0
        h = 3.0 * mu_adh * fzl * onep
        xi = out['transition_x']
        np.divide(4.0 * a2 * th_norm, h, out=xi)
        xi -= 1.0
        np.fmin(xi, 1.0, out=xi)  # fmin: 0/0 where h = 0 is total sliding, as in _scalar
        inv_onep = 1.0 / (onep + locked)   # the adhesion terms vanish where s = -1
        sx = s * inv_onep
        sy = ta * inv_onep
        one_m = 1.0 - xi
        one_p = 1.0 + xi
        om2 = one_m * one_m
        k_adh = 0.5 * a2 * om2
        mu_fz = mu_sl * fzl
        f_sl = mu_fz * (0.25 * one_p * one_p * (2.0 - xi))
        fx = out['fx']
        np.multiply(p.cpx * k_adh, sx, out=fx)
        fx += f_sl * cos_b
        fy = out['fy']
        np.multiply(cpy * k_adh, sy, out=fy)
        fy += f_sl * sin_b
        np.negative(fy, out=fy)
        mz = out['mz']
        np.multiply((a2 * a * (1.0 / 6.0)) * om2 * (1.0 + 2.0 * xi), cpy * sy, out=mz)
        op = one_m * one_p
        mz -= (0.1875 * a) * mu_fz * (op * op) * sin_b
        np.negative(mz, out=mz)
        np.multiply(0.5, one_m, out=out['adhesion_fraction'])
        np.arctan2(gy, gx, out=out['theta'])
        np.arctan2(ta, s, out=out['beta'])
        used = out['friction_used']
        np.sqrt(fx * fx + fy * fy, out=used)
        used /= fzl
        total = xi >= 1.0
        # PARTIAL_SLIDING (2), +1 where total sliding, -1 where rolling (no slip at all)
        regime[:] = total
        np.subtract(regime, still, out=regime, casting='unsafe')
        regime += np.int8(Regime.PARTIAL_SLIDING)
        xi *= a
        status[:] = Status.OK
        # the input domain on each input's extremes (min and max propagate NaN, and NaN
        # fails every comparison, so NaN and +-inf fail it too)
        inside = (-VX_MAX <= vx.min() and vx.max() <= VX_MAX and SLIP_LOCKED <= s.min()
                  and s.max() <= SLIP_MAX and -ALPHA_LIMIT < alpha.min()
                  and alpha.max() < ALPHA_LIMIT and -np.inf < fz.min() and fz.max() <= FZ_MAX)
        model_bad = ((dz >= p.unloaded_radius) | (cpy <= 0.0) | (mu_adh <= 0.0)
                     | (mu_sl <= 0.0))
        # wheels off the ground: zero forces whatever the load-dependent terms say
        if not all_loaded:
            air = ~loaded
            for name in ('fx', 'fy', 'mz', 'contact_half_length', 'transition_x',
                         'adhesion_fraction', 'friction_used'):
                out[name][air] = 0.0
            regime[air] = Regime.AIRBORNE
            model_bad &= loaded
        # invalid samples; then the last guard, on friction_used = |F|/Fz (fx, fy) and mz:
        # every intermediate of the force chain feeds one of them, and a dot product reads
        # them once, without a temporary (a NaN or inf anywhere makes it non-finite). The
        # other outputs are finite by construction inside the domain (bounded inputs and
        # parameters, xi clamped by fmin, arctan2); _mark_invalid checks every output.
        if not (inside and not model_bad.any()
                and math.isfinite(float(np.dot(used, mz)))):
            _mark_invalid(p, vx, s, alpha, fz, loaded, dz, cpy, mu_adh, mu_sl, out, block,
                          regime, status)


def _mark_invalid(p: BrushParams, vx: FloatArray, s: FloatArray, alpha: FloatArray,
                  fz: FloatArray, loaded: npt.NDArray[np.bool_], dz: FloatArray,
                  cpy: FloatArray, mu_adh: FloatArray, mu_sl: FloatArray,
                  out: dict[str, FloatArray], block: FloatArray,
                  regime: npt.NDArray[np.int8], status: npt.NDArray[np.uint8]) -> None:
    """Give invalid samples their status (the first reason in ``_scalar``'s order; most
    fundamental reason last so that it wins) and NaN outputs."""
    bad_nan = np.isnan(vx) | np.isnan(s) | np.isnan(alpha) | np.isnan(fz)
    bad_inf = np.isinf(vx) | np.isinf(s) | np.isinf(alpha) | np.isinf(fz)
    beyond = loaded & (dz >= p.unloaded_radius)
    fric = (mu_adh <= 0.0) | (mu_sl <= 0.0)
    domain = (np.abs(vx) > VX_MAX) | (s > SLIP_MAX) | (fz > FZ_MAX)
    checks = ((~np.isfinite(block).all(axis=0), Status.NON_FINITE_RESULT),
              (loaded & fric, Status.FRICTION_NOT_POSITIVE),
              (loaded & (cpy <= 0.0), Status.STIFFNESS_NOT_POSITIVE),
              (beyond, Status.LOAD_BEYOND_MODEL),
              (domain, Status.INPUT_BEYOND_DOMAIN),
              (np.abs(alpha) >= ALPHA_LIMIT, Status.ALPHA_OUT_OF_RANGE),
              (s < SLIP_LOCKED, Status.SLIP_BELOW_LOCKED),
              (bad_inf, Status.INF_INPUT), (bad_nan, Status.NAN_INPUT))
    invalid = np.zeros(s.shape, dtype=bool)
    for mask, code in checks:
        status[mask] = code
        invalid |= mask
    block[:, invalid] = _NAN
    regime[invalid] = Regime.INVALID


# --- contact-patch profiles (MODEL.md section 4) -----------------------------------------

@dataclass(frozen=True)
class BrushProfile:
    """Distributions along the patch for one sample, ISO-W frame (y left).

    ``x`` runs from the trailing edge (-a) to the leading edge (+a); ``u``, ``v`` are tread
    deflections [m]; ``qx``, ``qy``, ``qz`` forces per unit length [N/m]; ``sliding`` marks
    points behind the transition point. Integrating ``qx``, ``qy`` over ``x`` gives ``fx``,
    ``fy``, and integrating ``x * qy`` gives ``mz``.
    """

    x: FloatArray
    u: FloatArray
    v: FloatArray
    qx: FloatArray
    qy: FloatArray
    qz: FloatArray
    sliding: npt.NDArray[np.bool_]
    result: BrushResult


def brush_profile(params: BrushParams, *, vx: float, slip: float, alpha: float, fz: float,
                  points: int = 101) -> BrushProfile:
    """The deflections and distributed forces on ``points`` points along the patch."""
    if points < 2:
        raise ValueError(f'points must be at least 2, got {points}')
    res = evaluate_brush(params, vx=vx, slip=slip, alpha=alpha, fz=fz)
    a = float(res.contact_half_length)
    x = np.linspace(-a, a, points) if a > 0.0 or math.isnan(a) else np.zeros(points)
    if int(res.status) != Status.OK or int(res.regime) == Regime.AIRBORNE:
        fill = np.full(points, _NAN if int(res.status) != Status.OK else 0.0)
        return BrushProfile(x=x, u=fill, v=fill.copy(), qx=fill.copy(), qy=fill.copy(),
                            qz=fill.copy(), sliding=np.zeros(points, dtype=bool), result=res)
    xt = float(res.transition_x)
    qz = 0.75 * fz / a * (1.0 - (x / a) ** 2)
    cpy = float(res.cpy)
    onep = 1.0 + slip
    sliding = x < xt
    sx = slip / onep if onep > 0.0 else 0.0
    sy = math.tan(alpha) / onep if onep > 0.0 else 0.0
    beta = float(res.beta)
    mu_sl = float(res.mu_sliding)
    qx = np.where(sliding, mu_sl * qz * math.cos(beta), params.cpx * (a - x) * sx)
    qy_paper = np.where(sliding, mu_sl * qz * math.sin(beta), cpy * (a - x) * sy)
    u = qx / params.cpx
    v = -qy_paper / cpy
    return BrushProfile(x=x, u=u, v=v, qx=qx, qy=-qy_paper, qz=qz, sliding=sliding,
                        result=res)
