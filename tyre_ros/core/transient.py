"""Tyre dynamics: the slips relax over travelled distance (MODEL.md section 7, issue 8).

The state of a wheel is its transient slips kappa' and tan(alpha') (the carcass deflections
are u = sigma_x kappa' and v = sigma_y tan(alpha')). They follow the steady slips through

    sigma_x d(kappa')/dt + |Vx| kappa' = |Vx| kappa
    sigma_y d(tan alpha')/dt + |Vx| tan(alpha') = |Vx| tan(alpha)

integrated exactly for inputs held over a step (stable for any step):

    y_n = y*_n + (y_{n-1} - y*_n) exp(-|Vx_n| dt_n / sigma_n)

and the forces are the steady model at (kappa', alpha' = atan(tan alpha')) with the current
speed, load, camber and pressure. ``docs/dynamics.md`` derives this and lists the sources.

Relaxation lengths (``relaxation_lengths``):

* Magic Formula: the model's own ``sigma_x``, ``sigma_y`` (MF 5.2 PTX/PTY; MF 6.x
  |Kxk/Cx|, |Kya/Cy|), which depend on load, pressure and camber but not on slip. They are
  computed here by the same expressions, in the same order, as ``magic_formula._build_core``
  (so without a second full evaluation); ``test_transient`` holds them bit for bit equal to
  ``evaluate_mf``'s columns. A file without relaxation data (MF gives NaN) falls back to
  sigma = 0, i.e. steady forces, and says so (``TransientStatus.STEADY_NO_RELAXATION``).
* Brush: sigma_x = max(kx / Cx, a) and sigma_y = max(ky / Cy, a), with kx = dFx/dkappa and
  ky = -dFy/d(tan alpha) the local slip stiffnesses of the steady brush force at the previous
  transient slips and the current load and speed (closed-form derivatives of the brush
  equations, tested against finite differences), Cx, Cy the carcass stiffnesses
  ``carcass_stiffness_x/y`` and ``a`` the contact half-length. At zero slip kx = 2 Cpx a^2
  and ky = 2 Cpy a^2. Airborne (fz <= 0): sigma = 0.

Every wheel is computed on its own, in Python floats, whatever the batch size: the state and
the sigmas are bit-identical for any batch, and the forces are those of
``TyreModel.evaluate`` with the same ``path`` (``'scalar'``: identical for any batch size;
``'auto'``: identical for a given call shape). A replay that calls with the node's lists
reproduces the node bit for bit.

Per wheel, in this order (``TransientResult.transient_status``):

* model inputs invalid (NaN or infinite vx, slip, alpha, fz - and camber, pressure for the
  Magic Formula -, slip < -1, |alpha| >= pi/2, pressure <= 0), a load at which the brush
  cannot be evaluated, or anything else the model gives NaN forces for (its own domain
  limits: the model is the judge): the state is kept (``HELD_INVALID_INPUT``); forces,
  moments and sigmas are NaN and ``status`` is the model's reason, as in steady mode;
* dt NaN or infinite (``HELD_DT_NOT_FINITE``) or negative (``HELD_NEGATIVE_DT``: a caller
  error, time went backwards), dt = 0 (``HELD_DT_ZERO``), vx = 0 (``HELD_STANDSTILL``): the
  state is kept, the forces are those of the kept state at the current inputs (finite);
* otherwise the state is updated (``UPDATED``, or ``STEADY_NO_RELAXATION`` when a sigma fell
  back to 0).

No NaN ever enters a state.
"""

from __future__ import annotations

import enum
import math
import weakref
from collections.abc import Callable, Mapping
from typing import Any, Final, NamedTuple

import numpy as np
import numpy.typing as npt

from . import brush as _brush
from .conventions import ALPHA_LIMIT, SLIP_LOCKED
from .errors import TyreModelError
from .models import ModelResult, TyreModel
from .params import BrushParams

FloatArray = npt.NDArray[np.float64]
ArrayLike = npt.ArrayLike

#: ``path`` choices, passed to ``TyreModel.evaluate`` for the forces.
PATHS: Final[tuple[str, ...]] = ('auto', 'scalar', 'vector')
#: The columns a ``TransientResult`` adds to the steady model's.
TRANSIENT_FIELDS: Final[tuple[str, ...]] = (
    'slip_transient', 'alpha_transient', 'sigma_x', 'sigma_y')

_NAN: Final = math.nan
#: tuple.__new__: builds a NamedTuple without its Python-level __new__ (hot path)
_new_state: Final = tuple.__new__


class TransientStatus(enum.IntEnum):
    """What a step did to a wheel's state (0: updated normally)."""

    UPDATED = 0
    HELD_DT_ZERO = 1
    HELD_STANDSTILL = 2
    HELD_INVALID_INPUT = 3
    HELD_NEGATIVE_DT = 4
    HELD_DT_NOT_FINITE = 5
    STEADY_NO_RELAXATION = 6


TRANSIENT_STATUS_TEXT: Final[dict[TransientStatus, str]] = {
    TransientStatus.UPDATED: 'updated',
    TransientStatus.HELD_DT_ZERO: 'state kept: dt = 0',
    TransientStatus.HELD_STANDSTILL: 'state kept: vx = 0 (standing tyre keeps its deflection)',
    TransientStatus.HELD_INVALID_INPUT: 'state kept: invalid input (see status)',
    TransientStatus.HELD_NEGATIVE_DT: 'state kept: dt < 0 (time went backwards)',
    TransientStatus.HELD_DT_NOT_FINITE: 'state kept: dt is NaN or infinite',
    TransientStatus.STEADY_NO_RELAXATION: 'steady: the property file has no relaxation data',
}


def transient_status_text(code: int) -> str:
    """The human-readable meaning of a ``TransientStatus`` code."""
    try:
        return TRANSIENT_STATUS_TEXT[TransientStatus(int(code))]
    except ValueError:
        return f'unknown transient status {code}'


def _state_value(slip: float, alpha: float) -> tuple[float, float]:
    """(kappa', tan alpha') equal to valid model inputs; 0 for an invalid one."""
    s = slip if math.isfinite(slip) and slip >= SLIP_LOCKED else 0.0
    t = math.tan(alpha) if math.isfinite(alpha) and abs(alpha) < ALPHA_LIMIT else 0.0
    return s, t


class TransientState(NamedTuple):
    """Per-wheel state: transient slip kappa' and tan(alpha'), float64 arrays of one shape.

    Lists of floats are accepted wherever a state is passed in. A state never holds NaN.
    """

    slip: FloatArray
    tan_alpha: FloatArray

    @classmethod
    def rest(cls, n: int) -> TransientState:
        """``n`` wheels with no deflection (kappa' = tan alpha' = 0)."""
        return cls(np.zeros(n), np.zeros(n))

    @classmethod
    def steady(cls, slip: ArrayLike, alpha: ArrayLike) -> TransientState:
        """The state in equilibrium with the given slips (shape: their broadcast shape).

        A wheel whose slip or alpha is not a valid model input (NaN, infinite, slip < -1,
        |alpha| >= pi/2) starts with 0 for that component instead: a state never holds NaN.
        """
        s_arr, a_arr = np.broadcast_arrays(np.asarray(slip, dtype=np.float64),
                                           np.asarray(alpha, dtype=np.float64))
        pairs = [_state_value(s, a) for s, a in zip(s_arr.ravel().tolist(),
                                                     a_arr.ravel().tolist(), strict=True)]
        ks = np.array([p[0] for p in pairs], dtype=np.float64).reshape(s_arr.shape)
        ts = np.array([p[1] for p in pairs], dtype=np.float64).reshape(s_arr.shape)
        return cls(ks, ts)


class TransientResult:
    """The steady model's result at the transient slips, plus the dynamics' own arrays.

    Every attribute of the steady result (``fx, fy, mz, mx, my, status``, the patch fields,
    ``reasons()`` ...) is available here, forwarded to ``steady``. Added arrays:
    ``slip_transient`` (kappa'), ``alpha_transient`` (alpha' = atan(tan alpha'), rad),
    ``sigma_x``, ``sigma_y`` (m, the relaxation lengths used in this step; they replace the
    Magic Formula's own columns of the same name, which they equal unless the file has no
    relaxation data) and ``transient_status`` (``TransientStatus`` codes, not in
    ``columns()``). ``columns()`` and ``patch_columns()`` are the steady ones plus
    ``TRANSIENT_FIELDS``.
    """

    __slots__ = ('steady', 'slip_transient', 'alpha_transient', 'sigma_x', 'sigma_y',
                 'transient_status')

    def __init__(self, steady: ModelResult, slip_transient: FloatArray,
                 alpha_transient: FloatArray, sigma_x: FloatArray, sigma_y: FloatArray,
                 transient_status: npt.NDArray[np.uint8]) -> None:
        self.steady = steady
        self.slip_transient = slip_transient
        self.alpha_transient = alpha_transient
        self.sigma_x = sigma_x
        self.sigma_y = sigma_y
        self.transient_status = transient_status

    @property
    def fx(self) -> FloatArray:
        return self.steady.fx

    @property
    def fy(self) -> FloatArray:
        return self.steady.fy

    @property
    def mz(self) -> FloatArray:
        return self.steady.mz

    @property
    def mx(self) -> FloatArray:
        return self.steady.mx

    @property
    def my(self) -> FloatArray:
        return self.steady.my

    @property
    def status(self) -> npt.NDArray[np.uint8]:
        return self.steady.status

    def __repr__(self) -> str:
        return (f'TransientResult(slip_transient={self.slip_transient!r}, '
                f'alpha_transient={self.alpha_transient!r}, sigma_x={self.sigma_x!r}, '
                f'sigma_y={self.sigma_y!r}, transient_status={self.transient_status!r}, '
                f'steady={self.steady!r})')

    def __dir__(self) -> list[str]:
        return sorted(set(super().__dir__()) | set(dir(self.steady)))

    def __getattr__(self, name: str) -> Any:
        # only called for names that are not slots or properties: the steady result's
        if name == 'steady' or name.startswith('__'):
            raise AttributeError(name)
        return getattr(self.steady, name)

    def _added(self) -> dict[str, FloatArray]:
        return {'slip_transient': self.slip_transient, 'alpha_transient': self.alpha_transient,
                'sigma_x': self.sigma_x, 'sigma_y': self.sigma_y}

    def columns(self) -> Mapping[str, npt.NDArray[Any]]:
        """The steady model's columns plus ``TRANSIENT_FIELDS`` (for CSV and bags)."""
        cols = dict(self.steady.columns())
        cols.update(self._added())
        return cols

    def patch_columns(self) -> Mapping[str, npt.NDArray[Any]]:
        """The steady model's contact-patch columns plus ``TRANSIENT_FIELDS``."""
        cols = dict(self.steady.patch_columns())
        cols.update(self._added())
        return cols

    def transient_reasons(self) -> list[str]:
        """One text per wheel (flattened) for ``transient_status``."""
        return [transient_status_text(int(c)) for c in self.transient_status.ravel()]


# --- relaxation lengths ---------------------------------------------------------------------

#: sigma function: (vx, kappa', tan alpha', fz, camber, pressure) -> (sigma_x, sigma_y, code)
#: with code 0 ok, 1 fallback to steady (sigma 0), 2 the model cannot evaluate (NaN sigmas).
SigmaFn = Callable[[float, float, float, float, float, float], tuple[float, float, int]]


def brush_slip_stiffness(p: BrushParams, vx: float, s: float, ta: float,
                         fz: float) -> tuple[float, float, float] | None:
    """Local slip stiffnesses of the steady brush force at (s, tan alpha = ta).

    Returns ``(kx, ky, a)``: kx = dFx/dkappa (tan alpha held), ky = -dFy/d(tan alpha)
    (kappa held), N per unit slip, and the contact half-length ``a``; ``(0, 0, 0)`` when
    airborne; None where the model cannot be evaluated at this load (``evaluate_brush`` gives
    NaN). Inputs must be valid (finite, s >= -1). The derivatives of ``brush._scalar``'s
    equations in closed form; at a kink (the start of total sliding) the total-sliding side.
    At the origin, where the directions are undefined, their derivatives multiply terms that
    vanish, so kx = 2 Cpx a^2 and ky = 2 Cpy a^2 exactly as the limit.
    """
    k = _brush_stiffness(p)(vx, s, ta, fz)
    return None if math.isnan(k[2]) else k


#: (vx, kappa', tan alpha', fz) -> (kx, ky, a); all NaN where the brush cannot be evaluated
StiffnessFn = Callable[[float, float, float, float], tuple[float, float, float]]
_INVALID_K: Final = (math.nan, math.nan, math.nan)
#: |slip| (and |(Cpx s, Cpy tan alpha)|) at or below which the brush slopes take their
#: zero-slip limits (see ``_brush_stiffness``)
_TINY_SLIP: Final = 1e-150


def _brush_stiffness(p: BrushParams) -> StiffnessFn:
    """``brush_slip_stiffness`` with the parameters bound (the hot path)."""
    r0 = p.unloaded_radius
    cz = p.vertical_stiffness
    cpy0, k1, fz1 = p.cpy0, p.cpy_load_gradient, p.cpy_reference_load
    cpx = p.cpx
    mx0, my0 = p.mu_x0, p.mu_y0
    mx2, my2 = mx0 * mx0, my0 * my0
    kmu, fz0 = p.mu_load_gradient, p.mu_reference_load
    a_mu = p.mu_speed_decay
    hypot, sqrt = math.hypot, math.sqrt

    invalid = _INVALID_K
    # below this |slip| the origin's limits are used: the direction derivatives (~1/n) would
    # overflow for subnormal slips (a state decaying to 0 gets there) and give NaN, while the
    # terms they multiply vanish; the limit is then exact to ~1e-150 relative
    tiny = _TINY_SLIP

    def stiffness(vx: float, s: float, ta: float, fz: float) -> tuple[float, float, float]:
        if fz <= 0.0:
            return 0.0, 0.0, 0.0
        dz = fz / cz   # as brush._scalar: a is its contact_half_length, bit for bit
        if dz >= r0:
            return invalid
        cpy = cpy0 + k1 * (fz - fz1)
        if cpy <= 0.0:
            return invalid
        dmu = kmu * (fz - fz0)
        a2 = dz * (2.0 * r0 - dz)
        # sliding direction (cb, sb) = (s, ta)/n; partial derivatives _s: d/ds, _t: d/dta
        n = hypot(s, ta)
        if n > tiny:
            inv_n = 1.0 / n
            cb, sb = s * inv_n, ta * inv_n
            dcb_s, dcb_t, dsb_t = sb * sb * inv_n, -cb * sb * inv_n, cb * cb * inv_n
        else:
            cb, sb = 1.0, 0.0
            dcb_s = dcb_t = dsb_t = 0.0
        # adhesion direction (ct, st) = (Cpx s, Cpy ta)/T
        gx, gy = cpx * s, cpy * ta
        th = hypot(gx, gy)
        if th > tiny:
            inv_th = 1.0 / th
            ct, st = gx * inv_th, gy * inv_th
            cst = ct * st * inv_th
            dct_s, dct_t = cpx * st * st * inv_th, -cpy * cst
            dst_s, dst_t = -cpx * cst, cpy * ct * ct * inv_th
        else:
            ct, st = 1.0, 0.0
            dct_s = dct_t = dst_s = dst_t = 0.0
        m_adh = hypot(mx0 * ct, my0 * st)
        mu_adh = m_adh + dmu
        m_sl = hypot(mx0 * cb, my0 * sb)
        decay = a_mu * abs(vx)
        den = 1.0 + decay * n
        mu_sl = m_sl / den + dmu
        if mu_adh <= 0.0 or mu_sl <= 0.0:
            return invalid
        # d(mu_sl)/d.: direction (dsb_s = dcb_t) and sliding speed (dn_s = cb, dn_t = sb)
        q = m_sl * decay / (den * den)
        r = 1.0 / (m_sl * den)
        dmus_s = (mx2 * cb * dcb_s + my2 * sb * dcb_t) * r - q * cb
        dmus_t = (mx2 * cb * dcb_t + my2 * sb * dsb_t) * r - q * sb
        onep = 1.0 + s
        h = 3.0 * mu_adh * fz * onep
        xi = 4.0 * a2 * th / h - 1.0 if h > 0.0 else 1.0
        if xi >= 1.0:  # total sliding: xi is held at 1, no adhesion terms
            f_sl = mu_sl * fz
            kx = fz * dmus_s * cb + f_sl * dcb_s
            ky = fz * dmus_t * sb + f_sl * dsb_t
            return kx, ky, sqrt(a2)
        ra = 1.0 / m_adh
        dmua_s = (mx2 * ct * dct_s + my2 * st * dst_s) * ra
        dmua_t = (mx2 * ct * dct_t + my2 * st * dst_t) * ra
        c = 4.0 * a2 / h
        dh_s = 3.0 * fz * (dmua_s * onep + mu_adh)
        dh_t = 3.0 * fz * dmua_t * onep
        dxi_s = c * (cpx * ct - th * dh_s / h)   # dT/ds = Cpx ct, dT/dta = Cpy st
        dxi_t = c * (cpy * st - th * dh_t / h)
        one_m, one_p = 1.0 - xi, 1.0 + xi
        share = 0.25 * one_p * one_p * (2.0 - xi)   # sliding share of the load
        dshare = 0.75 * one_p * one_m               # d(share)/d(xi)
        f_sl = mu_sl * fz * share
        g = mu_sl * dshare
        kx = fz * (dmus_s * share + g * dxi_s) * cb + f_sl * dcb_s
        ky = fz * (dmus_t * share + g * dxi_t) * sb + f_sl * dsb_t
        inv = 1.0 / onep   # onep > 0 here, since h > 0
        k_adh = 0.5 * a2 * one_m * one_m
        kx += cpx * (k_adh * inv - a2 * one_m * dxi_s * s) * inv
        ky += cpy * (k_adh - a2 * one_m * dxi_t * ta) * inv
        return kx, ky, sqrt(a2)

    return stiffness


def _brush_sigma(p: BrushParams) -> SigmaFn:
    """sigma = max(k / C, a) per direction (module docstring)."""
    stiffness = _brush_stiffness(p)
    cx, cy = p.carcass_stiffness_x, p.carcass_stiffness_y
    isfinite = math.isfinite

    def sigma(vx: float, s: float, ta: float, fz: float, camber: float,
              press: float) -> tuple[float, float, int]:
        kx, ky, a = stiffness(vx, s, ta, fz)
        sx, sy = kx / cx, ky / cy
        if not (isfinite(sx) and isfinite(sy)):  # NaN: cannot evaluate, or beyond the domain
            return _NAN, _NAN, 2
        return (sx if sx > a else a), (sy if sy > a else a), 0

    return sigma


def _build_mf_sigma(tyre: Any) -> tuple[SigmaFn, float, bool]:
    """The MF relaxation lengths of ``tyre``, its INFLPRES and whether pressure <= 0 is an
    invalid input (NOMPRES > 0, as ``evaluate_mf`` checks).

    The expressions (and their order of operations) are those of
    ``magic_formula._build_core``'s scalar back end for kxk, kya, sig_x and sig_y, so the
    values are bit-identical to ``evaluate_mf``'s ``sigma_x``/``sigma_y`` (tested).
    """
    p = tyre.params
    g = p.__getitem__
    mf52 = bool(tyre.mf52)
    fz0 = g('FNOMIN')
    lfzo = g('LFZO')
    fz0p = lfzo * fz0
    r0 = g('UNLOADED_RADIUS')
    pi0 = g('NOMPRES')
    has_pressure = pi0 > 0.0
    inv_pi0 = 1.0 / pi0 if has_pressure else 0.0
    pkx1, pkx2, pkx3, lkx = g('PKX1'), g('PKX2'), g('PKX3'), g('LKX')
    ppx1, ppx2 = g('PPX1'), g('PPX2')
    pky1, pky2, pky3, pky4, pky5 = g('PKY1'), g('PKY2'), g('PKY3'), g('PKY4'), g('PKY5')
    lky = g('LKY')
    ppy1, ppy2 = g('PPY1'), g('PPY2')
    cx0, cy0 = g('LONGITUDINAL_STIFFNESS'), g('LATERAL_STIFFNESS')
    pcfx1, pcfx2, pcfx3 = g('PCFX1'), g('PCFX2'), g('PCFX3')
    pcfy1, pcfy2, pcfy3 = g('PCFY1'), g('PCFY2'), g('PCFY3')
    ptx_x = mf52 or (cx0 <= 0.0 and tyre.given('PTX1'))
    ptx_y = mf52 or (cy0 <= 0.0 and tyre.given('PTY1'))
    ptx1, ptx2, ptx3, lsgkp = g('PTX1'), g('PTX2'), g('PTX3'), g('LSGKP')
    pty1, pty2, lsgal = g('PTY1'), g('PTY2'), g('LSGAL')
    inv_pty2 = 1.0 / (pty2 * fz0p) if pty2 != 0.0 else 0.0
    atan, sin, exp = math.atan, math.sin, math.exp

    def core(fz: float, gamma: float, press: float) -> tuple[float, float]:
        dfz = (fz - fz0p) / fz0p
        dpi = (press - pi0) * inv_pi0 if has_pressure else 0.0 * fz
        dpi2 = dpi * dpi
        gamma_s = sin(gamma)
        gs2 = gamma_s * gamma_s
        if ptx_x:
            sig_x = (ptx1 + ptx2 * dfz) * exp(-ptx3 * dfz) * lsgkp * r0 * fz / fz0
        elif cx0 > 0.0:
            kxk = fz * (pkx1 + pkx2 * dfz) * exp(pkx3 * dfz) * ((1.0 + ppx1 * dpi
                                                                + ppx2 * dpi2) * lkx)
            sig_x = abs(kxk / (cx0 * (1.0 + pcfx1 * dfz + pcfx2 * dfz * dfz)
                               * (1.0 + pcfx3 * dpi)))
        else:
            sig_x = _NAN
        if ptx_y:
            sig_y = pty1 * sin(2.0 * atan(fz * inv_pty2)) * (1.0 - pky3 * abs(gamma)) * r0 \
                * lfzo * lsgal
        elif cy0 > 0.0:
            pd = 1.0 + ppy2 * dpi
            kya = (pky1 * fz0p * lky) * ((1.0 + ppy1 * dpi) * (1.0 - pky3 * abs(gamma_s))) \
                * sin(pky4 * atan(fz * (1.0 / (fz0p * (pky2 + pky5 * gs2) * pd))))
            sig_y = abs(kya / (cy0 * (1.0 + pcfy1 * dfz + pcfy2 * dfz * dfz)
                               * (1.0 + pcfy3 * dpi)))
        else:
            sig_y = _NAN
        return sig_x, sig_y

    isfinite = math.isfinite

    def sigma(vx: float, s: float, ta: float, fz: float, camber: float,
              press: float) -> tuple[float, float, int]:
        try:
            sx, sy = core(fz if fz > 0.0 else 0.0, camber, press if has_pressure else 1.0)
        except (ArithmeticError, ValueError):  # a degenerate file
            sx = sy = _NAN
        code = 0
        if not (isfinite(sx) and sx >= 0.0):
            sx, code = 0.0, 1
        if not (isfinite(sy) and sy >= 0.0):
            sy, code = 0.0, 1
        return sx, sy, code

    return sigma, float(g('INFLPRES')), has_pressure


_MF_SIGMA: weakref.WeakKeyDictionary[Any, tuple[SigmaFn, float, bool]] = \
    weakref.WeakKeyDictionary()


#: The last (params or tyre, entry) looked up: a node uses one model at a time. One tuple,
#: replaced whole (safe for concurrent callers).
_LAST: list[tuple[Any, Any]] = [(None, None)]


class _Entry(NamedTuple):
    sigma: SigmaFn          #: the model's sigma function
    inflpres: float         #: pressure when none is given
    mf: bool                #: camber and pressure are model inputs (Magic Formula)
    check_p: bool           #: pressure must be positive
    stiffness: StiffnessFn | None   #: brush only: the slip stiffnesses (inlined sigma)
    cx: float               #: brush only: carcass stiffnesses
    cy: float
    small_max: int          #: the most samples the steady model's 'auto' path takes as scalar
    mf_eval: Any = None     #: Magic Formula only: its scalar back end (``_mf_small``)
    row: Any = None         #: brush only: ``brush.scalar_row_fn`` of its parameters
    pre: Any = None         #: ``PreFn``: one wheel's step before the steady evaluation
    wheel: Any = None       #: brush only: ``WheelFn``, one wheel's whole step
    mf_rows: Any = None     #: Magic Formula only: ``mf_eval`` without its numpy fallback


def _model_sigma(model: TyreModel) -> _Entry:
    """What the dynamics need of ``model``, cached for the last model seen."""
    key = model.brush if model.kind == 'brush' else model.tyre
    last_key, last_entry = _LAST[0]
    if last_key is key:
        entry: _Entry = last_entry
        return entry
    if model.kind == 'brush':
        p = model.brush
        sigma, stiffness = _brush_sigma(p), _brush_stiffness(p)
        cx, cy = p.carcass_stiffness_x, p.carcass_stiffness_y
        row = _brush.scalar_row_fn(p)
        pre = _pre_fn(sigma, False, stiffness, cx, cy)
        entry = _Entry(sigma, 0.0, False, False, stiffness, cx, cy, _brush.SMALL_BATCH,
                       row=row, pre=pre, wheel=_brush_wheel_fn(pre, row))
    else:
        cached = _MF_SIGMA.get(model.tyre)
        if cached is None:
            cached = _build_mf_sigma(model.tyre)
            _MF_SIGMA[model.tyre] = cached
        from .magic_formula import SCALAR_PATH_MAX
        mf_eval, mf_rows = _mf_small(model.tyre)
        entry = _Entry(cached[0], cached[1], True, cached[2], None, 0.0, 0.0,
                       SCALAR_PATH_MAX, mf_eval, pre=_pre_fn(cached[0], cached[2], None, 0.0,
                                                             0.0),
                       mf_rows=mf_rows)
    _LAST[0] = (key, entry)
    return entry


def _valid(v: float, s: float, al: float, f: float, cam: float, pr: float, mf: bool,
           check_p: bool) -> bool:
    """Whether the model can evaluate these inputs (its own input checks)."""
    isfinite = math.isfinite
    ok = (isfinite(v) and isfinite(s) and isfinite(al) and isfinite(f)
          and s >= SLIP_LOCKED and -ALPHA_LIMIT < al < ALPHA_LIMIT)
    if ok and mf:
        ok = isfinite(cam) and isfinite(pr) and (pr > 0.0 or not check_p)
    return ok


# --- input handling -------------------------------------------------------------------------

def _columns(state: TransientState, inputs: tuple[Any, ...]
             ) -> tuple[list[list[Any]], tuple[int, ...]]:
    """The state and the inputs as equal-length lists, and their broadcast shape.

    The usual call (a 1-D state, inputs lists of its length or Python floats) is converted
    without numpy; anything else is broadcast.
    """
    s0: Any = state.slip
    t0: Any = state.tan_alpha
    kind = type(s0)
    if kind is np.ndarray and s0.ndim == 1 and type(t0) is np.ndarray and t0.shape == s0.shape:
        n = s0.shape[0]
        cols = [s0.tolist(), t0.tolist()]
    elif kind is list and type(t0) is list and len(t0) == len(s0):
        n = len(s0)
        cols = [s0, t0]
    else:
        n = -1
    if n >= 0:
        for v in inputs:
            kind = type(v)
            if kind is list and len(v) == n:
                cols.append(v)
            elif kind is float or kind is int or kind is np.float64:
                cols.append([float(v)] * n)
            elif kind is np.ndarray and v.shape == (n,):
                cols.append(v.tolist())
            else:
                break
        else:
            return cols, (n,)
    try:
        arrays = [np.asarray(v, dtype=np.float64) for v in (s0, t0, *inputs)]
        shape = np.broadcast_shapes(*(a.shape for a in arrays))
    except (ValueError, TypeError) as exc:
        raise TyreModelError(f'the state and the inputs cannot be broadcast together: '
                             f'{exc}') from None
    return [np.broadcast_to(a, shape).ravel().tolist() for a in arrays], shape


def _check_path(path: str) -> None:
    if path not in PATHS:
        raise ValueError(f'path {path!r} is not one of {", ".join(PATHS)}')


# --- the step -------------------------------------------------------------------------------

MFBackEnd = Callable[[list[list[float]]], ModelResult]
#: what ``rows`` of ``_mf_small`` raises where ``evaluate_mf`` falls back to numpy
MF_FALLBACK_ERRORS: Final = (ArithmeticError, ValueError, TypeError)


def _mf_small(tyre: Any) -> tuple[MFBackEnd, MFBackEnd]:
    """``evaluate_mf(tyre, *lists, path='scalar')`` for lists of Python floats of one length
    (vx, slip, alpha, fz, camber, pressure), without its input dispatch: the same back end
    and fallback, so bit for bit the same result; and ``rows``, the back end alone (raises
    ``MF_FALLBACK_ERRORS`` where ``evaluate_mf`` falls back to numpy for the whole call). Its
    rows are computed sample by sample: row i of a call is row 0 of a call with sample i
    alone (``dynamics_state.evaluate_series`` relies on it)."""
    from . import magic_formula as mfm
    core_np, core_py, lim, guard = mfm._cores(tyre)
    evaluate_py, evaluate_np = mfm._evaluate_py, mfm._evaluate_np
    errors = MF_FALLBACK_ERRORS

    def rows(lists: list[list[float]]) -> ModelResult:
        result: ModelResult = evaluate_py(core_py, lim, guard, lists, (len(lists[0]),), True,
                                          'flag')
        return result

    def evaluate(lists: list[list[float]]) -> ModelResult:
        shape = (len(lists[0]),)
        result: ModelResult
        try:
            result = evaluate_py(core_py, lim, guard, lists, shape, True, 'flag')
        except errors:  # as evaluate_mf
            arrays = [np.asarray(v, dtype=np.float64).reshape(shape) for v in lists]
            result = evaluate_np(core_np, lim, guard, arrays, shape, True, 'flag')
        return result

    return evaluate, rows


def mf_join(parts: list[tuple[Any, int]]) -> ModelResult:
    """One Magic Formula result of the first ``k`` rows of each ``(result, k)`` in ``parts``,
    in order (the same arrays, dtypes and columns as one call over those rows)."""
    from . import magic_formula as mfm
    if len(parts) == 1 and parts[0][1] == parts[0][0].status.shape[0]:
        whole: ModelResult = parts[0][0]
        return whole

    def joined(name: str) -> npt.NDArray[Any]:
        return np.concatenate([getattr(r, name)[:k] for r, k in parts])

    result: ModelResult = mfm._result([joined(name) for name in mfm.OUTPUT_FIELDS],
                                      joined('status'), joined('out_of_range'),
                                      joined('clipped'))
    return result


def step_transient(model: TyreModel, state: TransientState, *, dt: ArrayLike, vx: ArrayLike,
                   slip: ArrayLike, alpha: ArrayLike, fz: ArrayLike,
                   camber: ArrayLike = 0.0, pressure: ArrayLike | None = None,
                   path: str = 'auto') -> tuple[TransientResult, TransientState]:
    """Advance every wheel by ``dt`` [s] and evaluate the model at the new transient slips.

    Inputs broadcast with the state (lists of floats of the state's length are the fast
    path); ``slip``, ``alpha`` are the steady (kinematic) slips the state relaxes to, the other
    inputs as for ``TyreModel.evaluate``; ``path`` is passed to it. Returns the result and the
    new state; neither shares memory with the other or with the inputs. What happens to a
    wheel with invalid inputs, dt <= 0 or vx = 0: see the module docstring and
    ``TransientResult.transient_status``. Never raises for sample values.
    """
    _check_path(path)
    entry = _model_sigma(model)
    press_in: Any = entry.inflpres if pressure is None else pressure
    cols, shape = _columns(state, (dt, vx, slip, alpha, fz, camber, press_in))
    n = len(cols[0])
    # the steady model's scalar path, as TyreModel.evaluate picks it for this call shape
    small = n > 0 and shape == (n,) and (path == 'scalar' or (path == 'auto'
                                                              and n <= entry.small_max))
    if small and entry.stiffness is not None:
        return _step_brush_small(entry, cols, n)
    return _step_general(model, entry, cols, shape, pressure is None, small, path)


#: One wheel's step before the steady evaluation, (kappa', tan alpha', dt, vx, slip, alpha,
#: fz, camber, pressure) -> (new kappa', new tan alpha', alpha', sigma_x, sigma_y, flag,
#: slip and alpha to evaluate the steady model at); flag a ``TransientStatus`` code (int)
PreFn = Callable[[float, float, float, float, float, float, float, float, float],
                 tuple[float, float, float, float, float, int, float, float]]
#: The brush's whole step of one wheel, (kappa', tan alpha', dt, vx, slip, alpha, fz) ->
#: (``brush.scalar_row``, new kappa', new tan alpha', alpha', sigma_x, sigma_y, flag)
WheelFn = Callable[[float, float, float, float, float, float, float],
                   tuple[tuple[float, ...], float, float, float, float, float, int]]
_HELD_INVALID: Final[int] = int(TransientStatus.HELD_INVALID_INPUT)
_NO_RELAXATION: Final[int] = int(TransientStatus.STEADY_NO_RELAXATION)


def _pre_fn(sigma_fn: SigmaFn, check_p: bool, stiffness: StiffnessFn | None, cx: float,
            cy: float) -> PreFn:
    """One wheel's dynamics (``PreFn``), where the equations of the step are written: every
    path of ``step_transient`` and ``WheelDynamics.evaluate_series`` call it. ``stiffness``
    (with the carcass stiffnesses ``cx``, ``cy``): the brush's sigma inlined; None: the
    Magic Formula's ``sigma_fn`` (camber and pressure checked, ``check_p``: pressure > 0)."""
    isfinite, tan, atan, exp = math.isfinite, math.tan, math.atan, math.exp
    lim, inf, nan = ALPHA_LIMIT, math.inf, _NAN
    held_invalid, no_relaxation = _HELD_INVALID, _NO_RELAXATION
    held_code = _held_code

    def pre(y: float, t: float, d: float, v: float, s: float, al: float, f: float,
            cam: float, pr: float) -> tuple[float, float, float, float, float, int, float,
                                            float]:
        # x - x is 0 for a finite x and NaN for NaN or +-inf: one test for four inputs
        if not (v - v + s - s + al - al + f - f == 0.0 and s >= -1.0 and -lim < al < lim):
            # the model cannot evaluate these inputs: it says why
            return y, t, atan(t), nan, nan, held_invalid, s, al
        if stiffness is not None:  # the brush, inlined
            kx, ky, a = stiffness(v, y, t, f)
            sx, sy = kx / cx, ky / cy
            if not (isfinite(sx) and isfinite(sy)):
                # NaN: a load the brush cannot take, or beyond its domain: evaluated at the
                # kept state
                ap = atan(t)
                return y, t, ap, nan, nan, held_invalid, y, ap
            if sx < a:
                sx = a
            if sy < a:
                sy = a
            code = 0
        elif cam - cam + pr - pr == 0.0 and (pr > 0.0 or not check_p):
            sx, sy, code = sigma_fn(v, y, t, f, cam, pr)
            if code == 2:  # cannot evaluate: at the kept state
                ap = atan(t)
                return y, t, ap, nan, nan, held_invalid, y, ap
        else:
            return y, t, atan(t), nan, nan, held_invalid, s, al
        if d > 0.0 and v != 0.0 and d < inf:
            x = abs(v) * d
            y = s + (y - s) * exp(-x / sx) if sx > 0.0 else s
            if y < -1.0:  # rounding guard: y is a convex combination of two valid slips
                y = -1.0
            ta = tan(al)
            t = ta + (t - ta) * exp(-x / sy) if sy > 0.0 else ta
            flag = no_relaxation if code else 0
        else:
            flag = held_code(d)
        ap = atan(t)
        return y, t, ap, sx, sy, flag, y, ap

    return pre


def _brush_wheel_fn(pre: PreFn, row_fn: Callable[[float, float, float, float],
                                                  tuple[float, ...]]) -> WheelFn:
    """The brush's whole step of one wheel (``WheelFn``): ``pre``, the steady row
    (``brush.scalar_row_fn``) and the model's own verdict (NaN forces for a wheel that passed
    the checks: it keeps its state)."""
    isfinite, atan, nan = math.isfinite, math.atan, _NAN
    held_invalid = _HELD_INVALID

    def wheel(y: float, t: float, d: float, v: float, s: float, al: float, f: float
              ) -> tuple[tuple[float, ...], float, float, float, float, float, int]:
        y1, t1, ap, sx, sy, flag, es, ea = pre(y, t, d, v, s, al, f, 0.0, 0.0)
        row = row_fn(float(v), float(es), float(ea), float(f))
        if row[-1] and flag != held_invalid and not isfinite(row[0]):
            # the model is the judge of its inputs: NaN forces (a domain limit of its own)
            return row, y, t, atan(t), nan, nan, held_invalid
        return row, y1, t1, ap, sx, sy, flag

    return wheel


def _step_brush_small(entry: _Entry, cols: list[list[Any]],
                      n: int) -> tuple[TransientResult, TransientState]:
    """``step_transient`` for the brush where ``evaluate_brush`` takes its scalar path: the
    steady rows are computed wheel by wheel (``brush.scalar_row_fn``, in ``entry.wheel``) and
    packed once, with the dynamics' own values, into one table. The same numbers as
    ``_step_general``."""
    s0_l, t0_l, dt_l, vx_l, s_l, a_l, fz_l = cols[:7]
    wheel = entry.wheel
    # per wheel: the steady row, then kappa', tan alpha', alpha', sigma_x, sigma_y
    out: list[float] = []
    flags: dict[int, int] = {}   # wheel -> TransientStatus, where not UPDATED
    i = -1
    for y, t, d, v, s, al, f in zip(s0_l, t0_l, dt_l, vx_l, s_l, a_l, fz_l, strict=True):
        i += 1
        row, y, t, ap, sx, sy, flag = wheel(y, t, d, v, s, al, f)
        if flag:
            flags[i] = flag
        out += row
        out += (y, t, ap, sx, sy)
    width = BRUSH_WIDTH
    return brush_table_result(np.fromiter(out, np.float64, n * width).reshape(n, width), flags)


#: Values per wheel in a brush table: ``brush.scalar_row``, then kappa', tan alpha', alpha',
#: sigma_x, sigma_y
BRUSH_WIDTH: Final[int] = _brush.ROW_LENGTH + 5


def brush_table_result(rows: FloatArray,
                       flags: Mapping[int, int]) -> tuple[TransientResult, TransientState]:
    """The result and new state of n brush wheels from their values (``rows``: n x
    ``BRUSH_WIDTH``) and their ``TransientStatus`` where not 0 (``flags``, wheel index ->
    code)."""
    n = rows.shape[0]
    table = rows.T
    status = np.zeros(n, dtype=np.uint8)
    for i, code in flags.items():
        status[i] = code
    steady = _brush.result_from_table(table[:-5])
    new = table[-5:-3].copy()
    result = TransientResult(steady, table[-5], table[-3], table[-2], table[-1], status)
    return result, _new_state(TransientState, (new[0], new[1]))


def _held_code(d: float) -> TransientStatus:
    """Why a valid wheel's state is kept (dt not positive and finite, or vx = 0)."""
    if not math.isfinite(d):
        return TransientStatus.HELD_DT_NOT_FINITE
    if d < 0.0:
        return TransientStatus.HELD_NEGATIVE_DT
    if d == 0.0:
        return TransientStatus.HELD_DT_ZERO
    return TransientStatus.HELD_STANDSTILL


def _step_general(model: TyreModel, entry: _Entry, cols: list[list[Any]],
                  shape: tuple[int, ...], no_pressure: bool, small: bool,
                  path: str) -> tuple[TransientResult, TransientState]:
    """``step_transient`` for any model and call shape; the steady forces from
    ``TyreModel.evaluate`` (or, for the Magic Formula's scalar path on lists of Python floats,
    from its back end directly: the same code)."""
    pre = entry.pre
    s0_l, t0_l, dt_l, vx_l, s_l, a_l, fz_l, cam_l, pr_l = cols
    n = len(s0_l)
    isfinite, atan = math.isfinite, math.atan
    out: list[float] = []        # per wheel: kappa', tan alpha', alpha', sigma_x, sigma_y
    flags: dict[int, int] = {}   # wheel -> TransientStatus, where not UPDATED
    eval_s: list[float] = []     # where the steady model is evaluated
    eval_a: list[float] = []
    i = -1
    for y, t, d, v, s, al, f, cam, pr in zip(s0_l, t0_l, dt_l, vx_l, s_l, a_l, fz_l, cam_l,
                                             pr_l, strict=True):
        i += 1
        y, t, ap, sx, sy, flag, es, ea = pre(y, t, d, v, s, al, f, cam, pr)
        if flag:
            flags[i] = flag
        out += (y, t, ap, sx, sy)
        eval_s.append(es)
        eval_a.append(ea)
    pressure_arg: Any = None if no_pressure else pr_l
    if shape == (n,):
        inputs = [vx_l, eval_s, eval_a, fz_l, cam_l, pr_l]
        if small and entry.mf_eval is not None and not [  # evaluate_mf's own fast case
                x for col in inputs for x in col if type(x) is not float]:
            steady = entry.mf_eval(inputs)
        else:
            steady = model.evaluate(vx=vx_l, slip=eval_s, alpha=eval_a, fz=fz_l, camber=cam_l,
                                    pressure=pressure_arg, path=path)
    else:
        def shaped(values: list[float]) -> FloatArray:
            return np.array(values, dtype=np.float64).reshape(shape)

        steady = model.evaluate(vx=shaped(vx_l), slip=shaped(eval_s), alpha=shaped(eval_a),
                                fz=shaped(fz_l), camber=shaped(cam_l),
                                pressure=None if no_pressure else shaped(pr_l),
                                path=path)
    model_status = steady.status
    if model_status.tobytes().strip(b'\x00'):  # any non-zero status (cheapest test)
        # the model is the judge of its inputs: where it gives NaN forces for a wheel that
        # passed the checks above (a domain limit of its own), that wheel keeps its state
        fx_flat = steady.fx.ravel().tolist()
        for i in np.flatnonzero(model_status.ravel()).tolist():
            if flags.get(i) != TransientStatus.HELD_INVALID_INPUT and not isfinite(fx_flat[i]):
                flags[i] = TransientStatus.HELD_INVALID_INPUT
                out[5 * i:5 * i + 5] = (s0_l[i], t0_l[i], atan(t0_l[i]), _NAN, _NAN)
    table = np.fromiter(out, np.float64, 5 * n).reshape(n, 5).T
    status = np.zeros(n, dtype=np.uint8)
    for i, code in flags.items():
        status[i] = code
    if shape != (n,):
        table = table.reshape((5, *shape))
        status = status.reshape(shape)
    new = table[:2].copy()
    result = TransientResult(steady, table[0], table[2], table[3], table[4], status)
    return result, _new_state(TransientState, (new[0], new[1]))


def relaxation_lengths(model: TyreModel, *, vx: ArrayLike, slip: ArrayLike, alpha: ArrayLike,
                       fz: ArrayLike, camber: ArrayLike = 0.0,
                       pressure: ArrayLike | None = None,
                       path: str = 'auto') -> tuple[FloatArray, FloatArray]:
    """The relaxation lengths (sigma_x, sigma_y) [m] that ``step_transient`` uses for a wheel
    whose transient slips are (slip, alpha), at these inputs.

    NaN where the model cannot evaluate the inputs; 0 where a Magic Formula file has no
    relaxation data (steady). ``path`` is accepted for symmetry with ``step_transient``: the
    sigmas are always computed per sample in Python floats.
    """
    _check_path(path)
    sigma_fn, inflpres, mf, check_p = _model_sigma(model)[:4]
    press_in: Any = inflpres if pressure is None else pressure
    arrays = [np.asarray(v, dtype=np.float64) for v in (vx, slip, alpha, fz, camber, press_in)]
    shape = np.broadcast_shapes(*(a.shape for a in arrays))
    cols = [np.broadcast_to(a, shape).ravel().tolist() for a in arrays]
    out_x: list[float] = []
    out_y: list[float] = []
    for v, s, al, f, cam, pr in zip(*cols, strict=True):
        if _valid(v, s, al, f, cam, pr, mf, check_p):
            sx, sy, _ = sigma_fn(v, s, math.tan(al), f, cam, pr)
        else:
            sx = sy = _NAN
        out_x.append(sx)
        out_y.append(sy)
    # the model is the judge of its inputs (its own domain limits)
    steady = model.evaluate(vx=cols[0], slip=cols[1], alpha=cols[2], fz=cols[3],
                            camber=cols[4], pressure=None if pressure is None else cols[5],
                            path='scalar')
    for i, fx in enumerate(steady.fx.tolist()):
        if not math.isfinite(fx):
            out_x[i] = out_y[i] = _NAN
    return (np.array(out_x, dtype=np.float64).reshape(shape),
            np.array(out_y, dtype=np.float64).reshape(shape))
