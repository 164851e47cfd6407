"""The brush model's scalar path, bit for bit, on whole arrays.

``evaluate_brush(path='scalar')`` is what the node computes for its small live batches: a
Python loop of ``math`` calls, a few microseconds a sample. ``evaluate_scalar_exact`` gives
the same float64 values, regimes and statuses for any number of samples at once: every
operation of ``brush.scalar_row_fn`` in the same order and association, the arithmetic (``+ - *
/``, ``sqrt``, ``abs``, comparisons, ``min``: IEEE-754, correctly rounded, the same in numpy as
in Python; an operation may be done in place or with its operands swapped where IEEE makes
that the same number, ``x * y == y * x``) on arrays, and the library calls whose results numpy
would not reproduce (``math.tan``, ``math.atan2``: numpy's SIMD versions differ from libm's in
the last bit) through the very same functions per element (``map`` over a ``memoryview``
hands each element over as a Python float, as the loop's ``float(...)`` does). Branches
become masks applied in the scalar path's order (input domain, airborne, load, stiffness,
friction, last guard).

Speed: the samples go in chunks of ``CHUNK`` (the temporaries stay in cache); a chunk whose
samples are all inside the domain, all loaded and all valid (the common case) takes a path
with no masks and no gathers, its last guard checked at once (see ``_all_finite``); any other
chunk takes the detailed path, sample by sample as the scalar path decides. ``angles=False``
skips the two ``atan2`` calls a sample (about a third of the time) for callers that need
only the wrench: ``theta`` and ``beta`` are then NaN, every other output and every status
are as with ``angles=True`` (see ``_guard``).

Where the scalar path would meet a Python arithmetic error (parameters set beyond the
schema: a division by zero), this returns None and the caller uses the scalar path. It
mirrors ``brush.scalar_row_fn`` line by line: a change there must be made here too;
``test/test_brush_exact.py`` holds the two equal bit for bit (hostile inputs, schema-extreme
parameters) and fails on any divergence.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Final, NamedTuple

import numpy as np
import numpy.typing as npt

from .brush import BrushResult
from .conventions import ALPHA_LIMIT, FZ_MAX, SLIP_LOCKED, SLIP_MAX, VX_MAX, Regime, Status
from .params import BrushParams

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: Samples per chunk: the temporaries of a chunk stay in cache (8k-64k measured alike here,
#: within the noise; 4k, and whole 250k-sample calls, slower).
CHUNK: Final[int] = 16384
#: Rows of the output table, in ``BrushResult`` order (regime and status apart).
_ROWS: Final[int] = 13
_THETA: Final[int] = 10
_BETA: Final[int] = 11
_USED: Final[int] = 12
#: Below this magnitude a sum of the guard's 13 terms (theta and beta are at most pi) cannot
#: overflow.
_SAFE: Final[float] = 2.0 ** 1000
_NAN: Final[float] = math.nan
#: ``_libm`` looks for repeated arguments in arrays of at least this length.
_RUNS_MIN: Final[int] = 64
_OK: Final = np.uint8(Status.OK)
_NON_FINITE: Final = np.uint8(Status.NON_FINITE_RESULT)


class _Consts(NamedTuple):
    cpx: float
    cpy0: float
    cpy_load_gradient: float
    cpy_reference_load: float
    mu_load_gradient: float
    mu_reference_load: float
    mu_speed_decay: float
    mu_x0: float
    mu_y0: float
    unloaded_radius: float
    vertical_stiffness: float


def _libm(fn: Callable[..., float], *args: FloatArray) -> FloatArray:
    """``fn`` (``math.tan``, ``math.atan2``: libm's, as the scalar path) of every element, or
    pair of elements, of contiguous arrays. Where the arguments repeat from one sample to the
    next (inputs held between updates) the call is made once a run: the same arguments bit
    for bit (compared as integers, so -0.0 is not 0.0) give the same result."""
    n = args[0].size
    if n >= _RUNS_MIN:
        new = np.empty(n, dtype=np.bool_)              # a run starts here
        new[0] = True
        changed = new[1:]
        bits = args[0].view(np.int64)
        np.not_equal(bits[1:], bits[:-1], out=changed)
        for x in args[1:]:
            bits = x.view(np.int64)
            changed |= bits[1:] != bits[:-1]
        m = int(np.count_nonzero(new))
        if m <= n - n // 4:                            # worth it from a quarter repeated
            firsts = [x[new] for x in args]
            values = np.fromiter(map(fn, *[x.data for x in firsts]), np.float64, m)
            return np.repeat(values, np.diff(np.flatnonzero(new), append=n))
    return np.fromiter(map(fn, *[x.data for x in args]), np.float64, n)


def _input_status(vx: FloatArray, s: FloatArray, alpha: FloatArray,
                  fz: FloatArray) -> npt.NDArray[np.uint8]:
    """``brush._input_status`` per sample (first reason wins), for samples outside."""
    out = np.full(vx.shape, Status.INPUT_BEYOND_DOMAIN, dtype=np.uint8)
    out[np.abs(alpha) >= ALPHA_LIMIT] = Status.ALPHA_OUT_OF_RANGE
    out[s < SLIP_LOCKED] = Status.SLIP_BELOW_LOCKED
    out[np.isinf(vx) | np.isinf(s) | np.isinf(alpha) | np.isinf(fz)] = Status.INF_INPUT
    out[np.isnan(vx) | np.isnan(s) | np.isnan(alpha) | np.isnan(fz)] = Status.NAN_INPUT
    return out


def evaluate_scalar_exact(p: BrushParams, vx: npt.ArrayLike, slip: npt.ArrayLike,
                          alpha: npt.ArrayLike, fz: npt.ArrayLike, *,
                          angles: bool = True) -> BrushResult | None:
    """``evaluate_brush(p, ..., path='scalar')`` on 1-D arrays of one length, bit for bit;
    None where that would meet a Python arithmetic error (use the scalar path).

    ``angles=False``: ``theta`` and ``beta`` are not computed and are NaN in the result;
    every other output, every regime and every status are the same as with ``True``.
    """
    vx_ = np.ascontiguousarray(vx, dtype=np.float64)
    s_all = np.ascontiguousarray(slip, dtype=np.float64)
    al_all = np.ascontiguousarray(alpha, dtype=np.float64)
    fz_all = np.ascontiguousarray(fz, dtype=np.float64)
    n = vx_.size
    if vx_.ndim != 1 or not (s_all.shape == al_all.shape == fz_all.shape == vx_.shape):
        raise ValueError('evaluate_scalar_exact takes 1-D arrays of one length, got shapes '
                         f'{vx_.shape}, {s_all.shape}, {al_all.shape}, {fz_all.shape}')
    if not p.vertical_stiffness > 0.0:
        return None                  # the loop divides by zero or takes sqrt(< 0): raises
    c = _Consts(p.cpx, p.cpy0, p.cpy_load_gradient, p.cpy_reference_load, p.mu_load_gradient,
                p.mu_reference_load, p.mu_speed_decay, p.mu_x0, p.mu_y0, p.unloaded_radius,
                p.vertical_stiffness)
    # the angles may be left out of the last guard only with finite parameters (see _guard);
    # BrushParams validates them finite, this is for parameters set around the validation
    angles_in_guard = angles or not all(math.isfinite(v) for v in c)
    table = np.empty((_ROWS, n))
    regime = np.empty(n, dtype=np.int8)
    status = np.empty(n, dtype=np.uint8)
    with np.errstate(all='ignore'):
        for lo in range(0, n, CHUNK):
            hi = min(n, lo + CHUNK)
            if not _chunk(c, vx_[lo:hi], s_all[lo:hi], al_all[lo:hi], fz_all[lo:hi],
                          table[:, lo:hi], regime[lo:hi], status[lo:hi], angles_in_guard):
                return None
    if not angles:
        table[_THETA] = _NAN
        table[_BETA] = _NAN
    return BrushResult(*table, regime, status)  # type: ignore[call-arg]


def _chunk(c: _Consts, vx: FloatArray, s: FloatArray, alpha: FloatArray, fz: FloatArray,
           out: FloatArray, regime: npt.NDArray[np.int8], status: npt.NDArray[np.uint8],
           angles: bool) -> bool:
    """One chunk into ``out`` (``_ROWS`` rows), ``regime`` and ``status``; False where the
    scalar path would raise."""
    # the input domain, as the scalar path tests it, on each input's extremes first (min and
    # max propagate NaN, which fails every comparison)
    if (-VX_MAX <= vx.min() and vx.max() <= VX_MAX and SLIP_LOCKED <= s.min()
            and s.max() <= SLIP_MAX and -ALPHA_LIMIT < alpha.min()
            and alpha.max() < ALPHA_LIMIT and -math.inf < fz.min() and fz.max() <= FZ_MAX):
        return _inside(c, vx, s, alpha, fz, out, regime, status, angles)
    inside = ((np.abs(vx) <= VX_MAX) & (SLIP_LOCKED <= s) & (s <= SLIP_MAX)
              & (np.abs(alpha) < ALPHA_LIMIT) & (-math.inf < fz) & (fz <= FZ_MAX))
    outside = ~inside
    k = np.flatnonzero(inside)
    if k.size:
        # the samples outside get the inputs of a sample inside (every output of a sample
        # depends on its own inputs only): the chunk is computed whole, without gathers, and
        # takes the common path if the samples inside do
        j = int(k[0])
        if not _inside(c, np.where(inside, vx, vx[j]), np.where(inside, s, s[j]),
                       np.where(inside, alpha, alpha[j]), np.where(inside, fz, fz[j]), out,
                       regime, status, angles):
            return False
    status[outside] = _input_status(vx[outside], s[outside], alpha[outside], fz[outside])
    regime[outside] = Regime.INVALID
    out[:, outside] = _NAN
    return True


def _inside(c: _Consts, vx: FloatArray, s: FloatArray, alpha: FloatArray, fz: FloatArray,
            out: FloatArray, regime: npt.NDArray[np.int8], status: npt.NDArray[np.uint8],
            angles: bool) -> bool:
    """``scalar_row_fn``'s row past the input-domain test, for samples all inside it."""
    (fx, fy, mz, a, xt, frac, mu_adh, mu_sl, vs, cpy, theta, beta, used) = out
    loaded_all = bool(fz.min() > 0.0)
    fzl = fz if loaded_all else np.where(fz > 0.0, fz, 0.0)  # airborne: no load
    ta = _libm(math.tan, alpha)
    # vs_norm = sqrt(s * s + ta * ta); vs = abs(vx) * vs_norm
    vs_norm = s * s
    t = ta * ta
    vs_norm += t
    np.sqrt(vs_norm, out=vs_norm)
    np.abs(vx, out=vs)
    vs *= vs_norm
    cos_b = s / vs_norm
    sin_b = np.divide(ta, vs_norm, out=t)
    if not vs_norm.min() > 0.0:                    # at rest: (1, 0)
        rest = ~(vs_norm > 0.0)
        cos_b[rest] = 1.0
        sin_b[rest] = 0.0
    if angles:
        beta[:] = _libm(math.atan2, ta, s)
    # dmu = mu_load_gradient * (fzl - mu_reference_load)
    dmu = fzl - c.mu_reference_load
    dmu *= c.mu_load_gradient
    # cpy = cpy0 + cpy_load_gradient * (fzl - cpy_reference_load)
    np.subtract(fzl, c.cpy_reference_load, out=cpy)
    cpy *= c.cpy_load_gradient
    cpy += c.cpy0
    gx = c.cpx * s
    gy = cpy * ta
    th_norm = gx * gx
    t2 = gy * gy
    th_norm += t2
    np.sqrt(th_norm, out=th_norm)
    pulled_all = bool(th_norm.min() > 0.0)
    cos_t = np.divide(gx, th_norm, out=t2)
    sin_t = gy / th_norm
    if not pulled_all:
        still = ~(th_norm > 0.0)
        cos_t[still] = 1.0
        sin_t[still] = 0.0
    if angles:
        theta[:] = _libm(math.atan2, gy, gx)
    # mu_adh = sqrt(cx_ * cx_ + cy_ * cy_) + dmu with cx_, cy_ = mu_x0 * cos_t, mu_y0 * sin_t
    cos_t *= c.mu_x0
    sin_t *= c.mu_y0
    np.multiply(cos_t, cos_t, out=mu_adh)
    sin_t *= sin_t
    mu_adh += sin_t
    np.sqrt(mu_adh, out=mu_adh)
    mu_adh += dmu
    # mu_sl = sqrt(cx_ * cx_ + cy_ * cy_) / (1.0 + mu_speed_decay * vs) + dmu, with cos_b, sin_b
    decay = np.multiply(vs, c.mu_speed_decay, out=sin_t)
    decay += 1.0
    if not c.mu_speed_decay >= 0.0 and bool((decay == 0.0).any()):
        return False                                  # ZeroDivisionError in the loop
    cx_ = np.multiply(cos_b, c.mu_x0, out=cos_t)
    cy_ = sin_b * c.mu_y0
    np.multiply(cx_, cx_, out=mu_sl)
    cy_ *= cy_
    mu_sl += cy_
    np.sqrt(mu_sl, out=mu_sl)
    mu_sl /= decay
    mu_sl += dmu
    # the loaded wheel (the airborne rows are overwritten below)
    r0 = c.unloaded_radius
    dz = fz / c.vertical_stiffness
    a2 = np.subtract(2.0 * r0, dz, out=decay)         # a2 = dz * (2.0 * r0 - dz)
    a2 *= dz
    np.sqrt(a2, out=a)
    onep = s + 1.0
    # h = 3.0 * mu_adh * fz * onep; xi = min(4.0 * a2 * th_norm / h - 1.0, 1.0) if h > 0 else 1
    h = np.multiply(mu_adh, 3.0, out=cy_)
    h *= fz
    h *= onep
    xi = np.multiply(a2, 4.0, out=cx_)
    xi *= th_norm
    xi /= h
    xi -= 1.0
    np.minimum(xi, 1.0, out=xi)       # min(r, 1.0) = (1.0 if 1.0 < r else r), NaN kept: same
    if not h.min() > 0.0:
        xi[~(h > 0.0)] = 1.0
    total = xi >= 1.0
    # sx, sy = s * inv_onep, ta * inv_onep, inv_onep = 1.0 / onep if onep > 0.0 else 1.0
    locked = None if onep.min() > 0.0 else ~(onep > 0.0)
    inv_onep = np.divide(1.0, onep, out=onep)
    if locked is not None:
        inv_onep[locked] = 1.0
    sx = s * inv_onep
    sy = np.multiply(ta, inv_onep, out=inv_onep)
    one_m = 1.0 - xi
    one_p = np.add(xi, 1.0, out=h)
    # k_adh = 0.5 * a2 * one_m * one_m
    k_adh = a2 * 0.5
    k_adh *= one_m
    k_adh *= one_m
    # f_sl = mu_sl * fz * 0.25 * one_p * one_p * (2.0 - xi)
    f_sl = mu_sl * fz
    f_sl *= 0.25
    f_sl *= one_p
    f_sl *= one_p
    w = np.subtract(2.0, xi, out=vs_norm)
    f_sl *= w
    # fx = cpx * k_adh * sx + f_sl * cos_b
    np.multiply(k_adh, c.cpx, out=fx)
    fx *= sx
    w = np.multiply(f_sl, cos_b, out=w)
    fx += w
    # fy = -(cpy * k_adh * sy + f_sl * sin_b)
    np.multiply(cpy, k_adh, out=fy)
    fy *= sy
    w = np.multiply(f_sl, sin_b, out=w)
    fy += w
    np.negative(fy, out=fy)
    # mz = -(cpy * a2 * a * one_m * one_m * (1.0 + 2.0 * xi) / 6.0 * sy
    #        - 0.1875 * mu_sl * fz * a * (op * op) * sin_b), op = one_m * one_p
    np.multiply(cpy, a2, out=mz)
    mz *= a
    mz *= one_m
    mz *= one_m
    w = np.multiply(xi, 2.0, out=w)
    w += 1.0
    mz *= w
    mz /= 6.0
    mz *= sy
    w = np.multiply(mu_sl, 0.1875, out=w)
    w *= fz
    w *= a
    op = np.multiply(one_m, one_p, out=one_p)
    op *= op
    w *= op
    w *= sin_b
    mz -= w
    np.negative(mz, out=mz)
    # used = sqrt(fx * fx + fy * fy) / fz; xt = xi * a; frac = 0.5 * one_m
    np.multiply(fx, fx, out=used)
    w = np.multiply(fy, fy, out=w)
    used += w
    np.sqrt(used, out=used)
    used /= fz
    np.multiply(xi, a, out=xt)
    np.multiply(one_m, 0.5, out=frac)
    # the regime of a loaded sample: total, partial or rolling
    if pulled_all:
        regime[:] = total
        regime += np.int8(Regime.PARTIAL_SLIDING)             # +1: TOTAL_SLIDING
    else:
        regime[:] = np.where(total, np.int8(Regime.TOTAL_SLIDING),
                             np.where(th_norm > 0.0, np.int8(Regime.PARTIAL_SLIDING),
                                      np.int8(Regime.ROLLING)))
    # the common case: all loaded, every model check passed, every output finite
    if (loaded_all and dz.max() < r0 and cpy.min() > 0.0 and mu_adh.min() > 0.0
            and mu_sl.min() > 0.0 and _all_finite(out, angles)):
        status[:] = _OK
        return True
    _statuses(c, fz, dz, gx, gy, ta, s, out, regime, status, angles)
    return True


def _all_finite(out: FloatArray, angles: bool) -> bool:
    """Every sample's last guard passes: every output finite and no sum of them overflows.

    A sum of squares is finite only if every term is finite and below 2**512 in magnitude,
    and then no per-sample sum of 13 of them can overflow: the guard ``isfinite(fx + ... +
    used)`` is true for every sample. Any failure sends the chunk to ``_statuses``, which
    decides sample by sample. (``einsum``: numpy's own loop; BLAS's ``dot`` may start
    threads.)"""
    if angles:
        total = float(np.einsum('ij,ij->', out, out))
    else:
        head, used = out[:_THETA], out[_USED]
        total = float(np.einsum('ij,ij->', head, head)) + float(np.einsum('i,i->', used, used))
    return math.isfinite(total)


def _guard(part: FloatArray, rest: FloatArray | None, gx: FloatArray, gy: FloatArray,
           ta: FloatArray, s: FloatArray, theta: FloatArray, beta: FloatArray,
           angles: bool) -> BoolArray:
    """The last guard per sample, ``isfinite(part + theta + beta + rest)`` in that order
    (``rest``: None for the airborne guard, which ends at beta).

    With ``angles`` it is that sum. Without, theta and beta are not there: where ``part``
    and ``rest`` are finite and below ``_SAFE`` in magnitude, the sum is finite (theta and
    beta are finite: ``cpx`` and the other parameters are finite, so ``gx`` is not NaN, and
    ``cpy``, a term of ``part``, is finite, so ``gy`` is not NaN; atan2 is NaN only for a
    NaN argument; and no sum below ``_SAFE`` + 2 pi overflows); where either is not finite
    the sum is not finite either (inf, or NaN, stays non-finite whatever is added). The
    remaining samples (finite, at least ``_SAFE``; none in practice) get theta and beta
    computed and the exact sum."""
    if angles:
        g = part + theta
        g += beta
        if rest is not None:
            g += rest
        finite: BoolArray = np.isfinite(g)
        return finite
    ok = np.abs(part) < _SAFE
    fin = np.isfinite(part)
    if rest is not None:
        ok &= np.abs(rest) < _SAFE
        fin &= np.isfinite(rest)
    odd = np.flatnonzero(fin & ~ok)
    if odd.size:
        g = part[odd] + _libm(math.atan2, gy[odd], gx[odd])
        g += _libm(math.atan2, ta[odd], s[odd])
        if rest is not None:
            g += rest[odd]
        ok[odd] = np.isfinite(g)
    return ok


def _statuses(c: _Consts, fz: FloatArray, dz: FloatArray, gx: FloatArray, gy: FloatArray,
              ta: FloatArray, s: FloatArray, out: FloatArray, regime: npt.NDArray[np.int8],
              status: npt.NDArray[np.uint8], angles: bool) -> None:
    """The detailed path: each sample's status in the scalar path's order (airborne, load,
    stiffness, friction, last guard), and its outputs (zeros where airborne, NaN where
    invalid)."""
    (fx, fy, mz, a, xt, frac, mu_adh, mu_sl, vs, cpy, theta, beta, used) = out
    air = fz <= 0.0
    # airborne: isfinite(mu_adh + mu_sl + vs + cpy + theta + beta)
    part = mu_adh + mu_sl
    part += vs
    part += cpy
    air_ok = _guard(part, None, gx, gy, ta, s, theta, beta, angles)
    # loaded: isfinite(fx + fy + mz + a + xt + frac + mu_adh + mu_sl + vs + cpy + theta
    #                  + beta + used)
    part = fx + fy
    for row in (mz, a, xt, frac, mu_adh, mu_sl, vs, cpy):
        part += row
    ok = _guard(part, used, gx, gy, ta, s, theta, beta, angles)
    fric = (mu_adh <= 0.0) | (mu_sl <= 0.0)
    stiff = cpy <= 0.0
    beyond = dz >= c.unloaded_radius
    # the first reason wins: assigned last
    np.copyto(status, np.where(ok, _OK, _NON_FINITE))
    status[fric] = Status.FRICTION_NOT_POSITIVE
    status[stiff] = Status.STIFFNESS_NOT_POSITIVE
    status[beyond] = Status.LOAD_BEYOND_MODEL
    status[air] = np.where(air_ok[air], _OK, _NON_FINITE)
    good_air = air & air_ok
    if good_air.any():
        for row in (fx, fy, mz, a, xt, frac, used):
            row[good_air] = 0.0
        regime[good_air] = Regime.AIRBORNE
    bad = status != _OK
    out[:, bad] = _NAN
    regime[bad] = Regime.INVALID
