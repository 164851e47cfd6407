"""The brush model's scalar path, bit for bit, on whole arrays.

``evaluate_brush(path='scalar')`` is what the node computes for its small live batches: a
Python loop of ``math`` calls, a few microseconds a sample. ``evaluate_scalar_exact`` gives
the same float64 values, regimes and statuses for any number of samples at once: every
operation of ``brush.scalar_row_fn`` in the same order and association, the arithmetic (``+ - *
/``, ``sqrt``, ``abs``, comparisons: IEEE-754, correctly rounded, the same in numpy as in
Python) on arrays, and the library calls whose results numpy would not reproduce
(``math.tan``, ``math.atan2``, ``x ** 2``) through the very same functions per element
(``np.frompyfunc``: its object loop hands each element over as a Python float, as the
loop's ``float(...)`` does). Branches become masks applied in the scalar
path's order (input domain, airborne, load, stiffness, friction, last guard).

Where the scalar path would raise a Python arithmetic error (parameters set beyond the
schema: a division by zero, an overflowing power), this returns None and the caller uses
the scalar path. It mirrors ``brush.scalar_row_fn`` line by line: a change there must be made
here too; ``test/test_brush_exact.py`` holds the two equal bit for bit (hostile inputs,
schema-extreme parameters) and fails on any divergence.
"""

from __future__ import annotations

import math
import operator
from typing import Final

import numpy as np
import numpy.typing as npt

from .brush import BrushResult
from .conventions import ALPHA_LIMIT, FZ_MAX, SLIP_LOCKED, SLIP_MAX, VX_MAX, Regime, Status
from .params import BrushParams

FloatArray = npt.NDArray[np.float64]

_TAN: Final = np.frompyfunc(math.tan, 1, 1)
_ATAN2: Final = np.frompyfunc(math.atan2, 2, 1)
_POW: Final = np.frompyfunc(operator.pow, 2, 1)


def _f(x: object) -> FloatArray:
    return np.asarray(x, dtype=object).astype(np.float64)


def _tan(x: FloatArray) -> FloatArray:
    return _f(_TAN(x)) if x.size else x.copy()


def _atan2(y: FloatArray, x: FloatArray) -> FloatArray:
    return _f(_ATAN2(y, x)) if x.size else x.copy()


def _square(x: FloatArray) -> FloatArray:
    return _f(_POW(x, 2)) if x.size else x.copy()


def _input_status(vx: FloatArray, s: FloatArray, alpha: FloatArray,
                  fz: FloatArray) -> npt.NDArray[np.uint8]:
    nan = np.isnan(vx) | np.isnan(s) | np.isnan(alpha) | np.isnan(fz)
    inf = np.isinf(vx) | np.isinf(s) | np.isinf(alpha) | np.isinf(fz)
    out = np.select([nan, inf, s < SLIP_LOCKED, np.abs(alpha) >= ALPHA_LIMIT],
                    [Status.NAN_INPUT, Status.INF_INPUT, Status.SLIP_BELOW_LOCKED,
                     Status.ALPHA_OUT_OF_RANGE], Status.INPUT_BEYOND_DOMAIN)
    return out.astype(np.uint8)


def evaluate_scalar_exact(p: BrushParams, vx: npt.ArrayLike, slip: npt.ArrayLike,
                          alpha: npt.ArrayLike, fz: npt.ArrayLike) -> BrushResult | None:
    """``evaluate_brush(p, ..., path='scalar')`` on 1-D arrays of one length, bit for bit;
    None where that would meet a Python arithmetic error (use the scalar path)."""
    vx_ = np.ascontiguousarray(vx, dtype=np.float64)
    s_all = np.ascontiguousarray(slip, dtype=np.float64)
    al_all = np.ascontiguousarray(alpha, dtype=np.float64)
    fz_all = np.ascontiguousarray(fz, dtype=np.float64)
    n = vx_.size
    if vx_.ndim != 1 or not (s_all.shape == al_all.shape == fz_all.shape == vx_.shape):
        raise ValueError('evaluate_scalar_exact takes 1-D arrays of one length')
    if not p.vertical_stiffness > 0.0:
        return None                  # the loop divides by zero or takes sqrt(< 0): raises
    table = np.full((13, n), np.nan)
    regime = np.full(n, int(Regime.INVALID), dtype=np.int8)
    with np.errstate(all='ignore'):
        inside = ((np.abs(vx_) <= VX_MAX) & (SLIP_LOCKED <= s_all) & (s_all <= SLIP_MAX)
                  & (np.abs(al_all) < ALPHA_LIMIT) & (-math.inf < fz_all) & (fz_all <= FZ_MAX))
        status = np.where(inside, np.uint8(Status.OK),
                          _input_status(vx_, s_all, al_all, fz_all)).astype(np.uint8)
        k = np.flatnonzero(inside)
        v, s, alpha_k, f = vx_[k], s_all[k], al_all[k], fz_all[k]
        fzl = np.where(f > 0.0, f, 0.0)
        ta = _tan(alpha_k)
        vs_norm = np.sqrt(s * s + ta * ta)
        vs = np.abs(v) * vs_norm
        moving = vs_norm > 0.0
        cos_b = np.where(moving, s / vs_norm, 1.0)
        sin_b = np.where(moving, ta / vs_norm, 0.0)
        beta = _atan2(ta, s)
        dmu = p.mu_load_gradient * (fzl - p.mu_reference_load)
        cpy = p.cpy0 + p.cpy_load_gradient * (fzl - p.cpy_reference_load)
        gx = p.cpx * s
        gy = cpy * ta
        th_norm = np.sqrt(gx * gx + gy * gy)
        pulled = th_norm > 0.0
        cos_t = np.where(pulled, gx / th_norm, 1.0)
        sin_t = np.where(pulled, gy / th_norm, 0.0)
        theta = _atan2(gy, gx)
        cx_, cy_ = p.mu_x0 * cos_t, p.mu_y0 * sin_t
        mu_adh = np.sqrt(cx_ * cx_ + cy_ * cy_) + dmu
        decay = 1.0 + p.mu_speed_decay * vs
        if bool((decay == 0.0).any()):
            return None                                   # ZeroDivisionError in the loop
        cx_, cy_ = p.mu_x0 * cos_b, p.mu_y0 * sin_b
        mu_sl = np.sqrt(cx_ * cx_ + cy_ * cy_) / decay + dmu
        # airborne (fz <= 0): zero forces, the load-dependent terms at zero load
        air = f <= 0.0
        air_ok = np.isfinite(mu_adh + mu_sl + vs + cpy + theta + beta)
        dz = f / p.vertical_stiffness
        r0 = p.unloaded_radius
        a2 = dz * (2.0 * r0 - dz)
        a = np.sqrt(a2)
        onep = 1.0 + s
        h = 3.0 * mu_adh * f * onep
        ratio = 4.0 * a2 * th_norm / h - 1.0
        xi = np.where(h > 0.0, np.where(1.0 < ratio, 1.0, ratio), 1.0)   # min(ratio, 1.0)
        reg = np.where(xi >= 1.0, int(Regime.TOTAL_SLIDING),
                       np.where(pulled, int(Regime.PARTIAL_SLIDING), int(Regime.ROLLING)))
        inv_onep = np.where(onep > 0.0, 1.0 / onep, 1.0)
        sx, sy = s * inv_onep, ta * inv_onep
        one_m = 1.0 - xi
        one_p = 1.0 + xi
        k_adh = 0.5 * a2 * one_m * one_m
        f_sl = mu_sl * f * 0.25 * one_p * one_p * (2.0 - xi)
        fx = p.cpx * k_adh * sx + f_sl * cos_b
        fy = -(cpy * k_adh * sy + f_sl * sin_b)
        loaded = ~air & ~(dz >= r0) & ~(cpy <= 0.0) & ~((mu_adh <= 0.0) | (mu_sl <= 0.0))
        prod = one_m * one_p
        try:
            sq = np.where(loaded, 0.0, 0.0)
            sq[loaded] = _square(prod[loaded])
        except OverflowError:
            return None                                   # OverflowError in the loop
        mz = -(cpy * a2 * a * one_m * one_m * (1.0 + 2.0 * xi) / 6.0 * sy
               - 0.1875 * mu_sl * f * a * sq * sin_b)
        used = np.zeros(k.size)
        fxl, fyl = fx[loaded], fy[loaded]
        used[loaded] = np.sqrt(fxl * fxl + fyl * fyl) / f[loaded]
        xt = xi * a
        frac = 0.5 * one_m
        ok = np.isfinite(fx + fy + mz + a + xt + frac + mu_adh + mu_sl + vs + cpy + theta
                         + beta + used)
    code = np.select(
        [air & air_ok, air, dz >= r0, cpy <= 0.0, (mu_adh <= 0.0) | (mu_sl <= 0.0), ok],
        [Status.OK, Status.NON_FINITE_RESULT, Status.LOAD_BEYOND_MODEL,
         Status.STIFFNESS_NOT_POSITIVE, Status.FRICTION_NOT_POSITIVE, Status.OK],
        Status.NON_FINITE_RESULT).astype(np.uint8)
    status[k] = code
    good_air = air & air_ok
    good = loaded & ok
    zeros = np.zeros(k.size)
    rows = [np.where(good_air, zeros, fx), np.where(good_air, zeros, fy),
            np.where(good_air, zeros, mz), np.where(good_air, zeros, a),
            np.where(good_air, zeros, xt), np.where(good_air, zeros, frac),
            mu_adh, mu_sl, vs, cpy, theta, beta, np.where(good_air, zeros, used)]
    keep = good_air | good
    cols = k[keep]
    for j, row in enumerate(rows):
        table[j, cols] = row[keep]
    regime[cols] = np.where(good_air, int(Regime.AIRBORNE), reg)[keep]
    return BrushResult(*table, regime, status)  # type: ignore[call-arg]
