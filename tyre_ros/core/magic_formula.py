"""Pacejka Magic Formula (MF 5.2, 6.1, 6.2) evaluated from a ``TirTyre`` property file.

Steady-state forces and moments, pure and combined slip, load, camber and (MF 6.x)
inflation-pressure effects; no turn slip. The equations are Pacejka (2012) "Tire and
Vehicle Dynamics", 3rd ed., section 4.3.2, with the corrections of Besselink, Schmeitz &
Pacejka (2010) as TNO MF-Tyre and MFeval use them; ``docs/magic_formula.md`` lists every
place where the two differ and which one is used here.

Inputs and signs are those of the brush model (``conventions.py``, ISO-W axes): ``vx`` m/s,
``slip`` = Pacejka's kappa (driving positive), ``alpha`` rad (alpha > 0 gives Fy < 0),
``fz`` N, ``camber`` rad, ``pressure`` Pa. Inputs broadcast; scalars are accepted.

One source of equations (``_build_core``) serves two back ends: numpy for batches and
Python ``math`` for small batches (n <= ``SCALAR_PATH_MAX``), where numpy's per-call
overhead would dominate. The two agree to rounding (tested).
"""

from __future__ import annotations

import itertools
import math
import sys
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from .conventions import (ALPHA_LIMIT, CAMBER_LIMIT, FZ_MAX, PRESSURE_MAX, SLIP_LOCKED,
                          SLIP_MAX, VX_MAX, Status)
from .errors import TyreModelError
from .tir import TirTyre

FloatArray = npt.NDArray[np.float64]
#: A float or a float array: the equations below are written once for both back ends.
Num = Any

#: Small number protecting divisions (Pacejka 2012 eq. 4.E6a; MFeval uses 1e-6).
EPSILON: Final[float] = 1e-6
#: Batches up to this size use the pure-Python ``math`` back end.
SCALAR_PATH_MAX: Final[int] = 8
#: ``path`` choices: 'auto' (scalar up to SCALAR_PATH_MAX samples), 'scalar', 'vector'.
PATHS: Final[tuple[str, ...]] = ('auto', 'scalar', 'vector')
#: Batches are evaluated in chunks of this many samples (keeps temporaries in cache).
CHUNK: Final[int] = 4096

RANGE_MODES: Final[tuple[str, ...]] = ('flag', 'clip')

#: Float output fields, in ``columns()`` order.
OUTPUT_FIELDS: Final[tuple[str, ...]] = (
    'fx', 'fy', 'mz', 'mx', 'my', 'kxk', 'kya', 'mu_x', 'mu_y', 'trail', 'mzr',
    'sigma_x', 'sigma_y', 'effective_radius', 'contact_length', 'omega')
#: The subset a contact-patch diagnostic shows.
PATCH_FIELDS: Final[tuple[str, ...]] = (
    'contact_length', 'trail', 'mu_x', 'mu_y', 'kxk', 'kya', 'sigma_x', 'sigma_y')
_N_OUT: Final = len(OUTPUT_FIELDS)
_FORCE_IDX: Final = (0, 1, 2, 3, 4, 7, 8)  # fx fy mz mx my mu_x mu_y: zero when airborne


@dataclass(frozen=True)
class MFResult:
    """Outputs of ``evaluate_mf``, one array per quantity, all of the broadcast shape.

    Units: N, N*m, N/- (kxk), N/rad (kya), m (trail, sigma_*, effective_radius,
    contact_length = 2a), rad/s (omega: wheel spin implied by vx, slip and re).
    ``status`` holds ``Status`` codes: invalid inputs give NaN outputs and their code;
    ``Status.OUT_OF_RANGE`` / ``Status.SPEED_BELOW_MODEL`` mark finite outputs outside the
    property file's validity (``out_of_range``), evaluated either as given or, when
    ``clipped`` is True, at the input clipped to the file's range. A sample whose status is
    ``OK`` has finite outputs, except the columns the file cannot give
    (``undefined_outputs``: NaN in every sample).
    """

    fx: FloatArray
    fy: FloatArray
    mz: FloatArray
    mx: FloatArray
    my: FloatArray
    kxk: FloatArray
    kya: FloatArray
    mu_x: FloatArray
    mu_y: FloatArray
    trail: FloatArray
    mzr: FloatArray
    sigma_x: FloatArray
    sigma_y: FloatArray
    effective_radius: FloatArray
    contact_length: FloatArray
    omega: FloatArray
    status: npt.NDArray[np.uint8]
    out_of_range: npt.NDArray[np.bool_]
    clipped: npt.NDArray[np.bool_]

    def columns(self) -> dict[str, FloatArray]:
        """Every output as a float column (status and flags too), for CSV."""
        cols = {name: getattr(self, name) for name in OUTPUT_FIELDS}
        cols['status'] = self.status.astype(np.float64)
        cols['out_of_range'] = self.out_of_range.astype(np.float64)
        cols['clipped'] = self.clipped.astype(np.float64)
        return cols

    def patch_columns(self) -> dict[str, FloatArray]:
        """The contact-patch diagnostic subset."""
        return {name: getattr(self, name) for name in PATCH_FIELDS}


#: Every ``MFResult`` field, in order: copied to start a result's ``__dict__`` (a dict with
#: its final size, faster to fill than one grown by ``dict(zip(...))``).
_RESULT_KEYS: Final[dict[str, Any]] = dict.fromkeys(
    OUTPUT_FIELDS + ('status', 'out_of_range', 'clipped'))


def _result(cols: list[FloatArray], status: npt.NDArray[np.uint8],
            oor: npt.NDArray[np.bool_], clipped: npt.NDArray[np.bool_]) -> MFResult:
    """Build the frozen result without 19 ``object.__setattr__`` calls (hot path)."""
    result = object.__new__(MFResult)
    values = _RESULT_KEYS.copy()
    values.update(zip(OUTPUT_FIELDS, cols, strict=True))
    values['status'] = status
    values['out_of_range'] = oor
    values['clipped'] = clipped
    object.__setattr__(result, '__dict__', values)
    return result


# -- back ends ------------------------------------------------------------------------------


def _np_sign1(x: Num) -> Num:
    # +1 for x >= 0 including -0.0 (-0.0 + 0.0 == +0.0), as MFeval's sign
    return np.copysign(1.0, x + 0.0)


def _np_sin(x: Num) -> Num:
    # sin via tan(x/2): numpy 1.26's float64 tan is SIMD, its sin/cos are not (4x slower).
    # tan(x/2) never overflows for finite double x, so this is finite everywhere.
    t = np.tan(0.5 * x)
    return 2.0 * t / (1.0 + t * t)


def _np_cos(x: Num) -> Num:
    t = np.tan(0.5 * x)
    t2 = t * t
    return (1.0 - t2) / (1.0 + t2)


def _py_sign1(x: Num) -> Num:
    return 1.0 if x >= 0.0 else -1.0


def _py_where(cond: Num, a: Num, b: Num) -> Num:
    return a if cond else b


def _py_min(a: Num, b: Num) -> Num:
    # exactly builtin min(a, b) (first argument unless the second is smaller, so a NaN
    # first argument is returned), without its varargs overhead (~4x slower for two floats)
    return b if b < a else a


@dataclass(frozen=True)
class _Ops:
    atan: Callable[[Num], Num]
    sin: Callable[[Num], Num]
    cos: Callable[[Num], Num]
    tan: Callable[[Num], Num]
    sqrt: Callable[[Num], Num]
    exp: Callable[[Num], Num]
    sign1: Callable[[Num], Num]
    minimum: Callable[[Num, Num], Num]
    where: Callable[[Num, Num, Num], Num]


_NUMPY: Final = _Ops(np.arctan, _np_sin, _np_cos, np.tan, np.sqrt, np.exp, _np_sign1,
                     np.minimum, np.where)
_MATH: Final = _Ops(math.atan, math.sin, math.cos, math.tan, math.sqrt, math.exp, _py_sign1,
                    _py_min, _py_where)

Core = Callable[[Num, Num, Num, Num, Num, Num, Num, Num], tuple[Num, ...]]


def _build_core(tyre: TirTyre, m: _Ops) -> Core:
    """The MF equations with the tyre's coefficients bound as closure constants."""
    p = tyre.params
    g = p.__getitem__
    mf52 = tyre.mf52
    eps = EPSILON
    atan, sin, cos, sqrt, exp, tan = m.atan, m.sin, m.cos, m.sqrt, m.exp, m.tan
    sign1, minimum, where = m.sign1, m.minimum, m.where

    fz0 = g('FNOMIN')
    lfzo = g('LFZO')
    fz0p = lfzo * fz0
    r0 = g('UNLOADED_RADIUS')
    v0 = g('LONGVL')
    pi0 = g('NOMPRES')
    has_pressure = pi0 > 0.0
    inv_pi0 = 1.0 / pi0 if has_pressure else 0.0
    lmuv = g('LMUV')
    lmux, lmuy = g('LMUX'), g('LMUY')
    # longitudinal
    cx = g('PCX1') * g('LCX')
    pdx1, pdx2, pdx3 = g('PDX1'), g('PDX2'), g('PDX3')
    pex1, pex2, pex3, pex4, lex = g('PEX1'), g('PEX2'), g('PEX3'), g('PEX4'), g('LEX')
    pkx1, pkx2, pkx3, lkx = g('PKX1'), g('PKX2'), g('PKX3'), g('LKX')
    phx1, phx2, lhx = g('PHX1'), g('PHX2'), g('LHX')
    pvx1, pvx2, lvx = g('PVX1'), g('PVX2'), g('LVX')
    ppx1, ppx2, ppx3, ppx4 = g('PPX1'), g('PPX2'), g('PPX3'), g('PPX4')
    rbx1, rbx2, rbx3, rcx1 = g('RBX1'), g('RBX2'), g('RBX3'), g('RCX1')
    rex1, rex2, rhx1, lxal = g('REX1'), g('REX2'), g('RHX1'), g('LXAL')
    # lateral
    cy = g('PCY1') * g('LCY')
    pdy1, pdy2, pdy3 = g('PDY1'), g('PDY2'), g('PDY3')
    pey1, pey2, pey3, pey4, pey5 = g('PEY1'), g('PEY2'), g('PEY3'), g('PEY4'), g('PEY5')
    ley = g('LEY')
    pky1, pky2, pky3, pky4, pky5 = g('PKY1'), g('PKY2'), g('PKY3'), g('PKY4'), g('PKY5')
    pky6, pky7, lky, lkyc = g('PKY6'), g('PKY7'), g('LKY'), g('LKYC')
    phy1, phy2, phy3, lhy = g('PHY1'), g('PHY2'), g('PHY3'), g('LHY')
    pvy1, pvy2, pvy3, pvy4, lvy = g('PVY1'), g('PVY2'), g('PVY3'), g('PVY4'), g('LVY')
    ppy1, ppy2, ppy3, ppy4, ppy5 = g('PPY1'), g('PPY2'), g('PPY3'), g('PPY4'), g('PPY5')
    rby1, rby2, rby3, rby4, rcy1 = g('RBY1'), g('RBY2'), g('RBY3'), g('RBY4'), g('RCY1')
    rey1, rey2, rhy1, rhy2 = g('REY1'), g('REY2'), g('RHY1'), g('RHY2')
    rvy1, rvy2, rvy3, rvy4 = g('RVY1'), g('RVY2'), g('RVY3'), g('RVY4')
    rvy5, rvy6, lyka, lvyka = g('RVY5'), g('RVY6'), g('LYKA'), g('LVYKA')
    # aligning
    qbz1, qbz2, qbz3, qbz4, qbz5 = g('QBZ1'), g('QBZ2'), g('QBZ3'), g('QBZ4'), g('QBZ5')
    qbz9, qbz10, qcz1 = g('QBZ9'), g('QBZ10'), g('QCZ1')
    qdz1, qdz2, qdz3, qdz4 = g('QDZ1'), g('QDZ2'), g('QDZ3'), g('QDZ4')
    qdz6, qdz7, qdz8, qdz9 = g('QDZ6'), g('QDZ7'), g('QDZ8'), g('QDZ9')
    qdz10, qdz11 = g('QDZ10'), g('QDZ11')
    qez1, qez2, qez3, qez4, qez5 = g('QEZ1'), g('QEZ2'), g('QEZ3'), g('QEZ4'), g('QEZ5')
    qhz1, qhz2, qhz3, qhz4 = g('QHZ1'), g('QHZ2'), g('QHZ3'), g('QHZ4')
    ppz1, ppz2, ltr, lres, lkzc = g('PPZ1'), g('PPZ2'), g('LTR'), g('LRES'), g('LKZC')
    ssz1, ssz2, ssz3, ssz4, ls = g('SSZ1'), g('SSZ2'), g('SSZ3'), g('SSZ4'), g('LS')
    two_over_pi = 2.0 / math.pi
    # overturning, rolling resistance
    qsx = [g(f'QSX{i}') for i in range(1, 15)]
    qsx1, qsx2, qsx3, qsx4, qsx5, qsx6, qsx7 = qsx[:7]
    qsx8, qsx9, qsx10, qsx11, qsx12, qsx13, qsx14 = qsx[7:]
    ppmx1, lmx, lvmx = g('PPMX1'), g('LMX'), g('LVMX')
    qsy = [g(f'QSY{i}') for i in range(1, 9)]
    qsy1, qsy2, qsy3, qsy4, qsy5, qsy6, qsy7, qsy8 = qsy
    lmy = g('LMY')
    fzmin = g('FZMIN')
    inv_fzmin = 1.0 / fzmin if fzmin > 0.0 else 0.0
    vxlow = g('VXLOW')
    # radius, vertical stiffness, contact patch
    cz0 = g('VERTICAL_STIFFNESS')
    has_cz = cz0 > 0.0
    pfz1 = g('PFZ1')
    breff, dreff, freff = g('BREFF'), g('DREFF'), g('FREFF')
    q_re0, q_v1 = g('Q_RE0'), g('Q_V1')
    re_iterations = 0 if q_v1 == 0.0 else 5
    r_bottom = g('RIM_RADIUS') + g('BOTTOM_OFFST')
    use_qra = not mf52 and (tyre.given('Q_RA1') or tyre.given('Q_RA2'))
    q_ra1, q_ra2 = g('Q_RA1'), g('Q_RA2')
    q_a1, q_a2 = g('Q_A1'), g('Q_A2')
    if not use_qra and q_a1 == 0.0 and q_a2 == 0.0 and has_cz:
        y = math.log10(r0 * cz0 / fz0)
        q_a1 = -0.0388 * y ** 3 + 0.2509 * y ** 2 - 0.6283 * y + 0.6279
        q_a2 = 1.693 * q_a1 ** 2
    # relaxation lengths
    cx0, cy0 = g('LONGITUDINAL_STIFFNESS'), g('LATERAL_STIFFNESS')
    pcfx1, pcfx2, pcfx3 = g('PCFX1'), g('PCFX2'), g('PCFX3')
    pcfy1, pcfy2, pcfy3 = g('PCFY1'), g('PCFY2'), g('PCFY3')
    ptx_x = mf52 or (cx0 <= 0.0 and tyre.given('PTX1'))
    ptx_y = mf52 or (cy0 <= 0.0 and tyre.given('PTY1'))
    ptx1, ptx2, ptx3, lsgkp = g('PTX1'), g('PTX2'), g('PTX3'), g('LSGKP')
    pty1, pty2, lsgal = g('PTY1'), g('PTY2'), g('LSGAL')
    inv_pty2 = 1.0 / (pty2 * fz0p) if pty2 != 0.0 else 0.0
    nan = math.nan
    # terms whose coefficients are all zero in this file are skipped (exactly the same
    # result: they add 0 or multiply by 1), e.g. no curvature E, no shifts, no combined slip
    no_shx = phx1 == 0.0 and phx2 == 0.0
    no_svx = pvx1 == 0.0 and pvx2 == 0.0
    no_ex = pex1 == 0.0 and pex2 == 0.0 and pex3 == 0.0
    no_shy = phy1 == 0.0 and phy2 == 0.0
    no_svy = pvy1 == 0.0 and pvy2 == 0.0
    no_ey = pey1 == 0.0 and pey2 == 0.0
    no_gxa = rcx1 == 0.0
    no_gyk = rcy1 == 0.0
    no_svyk = (rvy1 == 0.0 and rvy2 == 0.0 and rvy3 == 0.0) or rvy5 == 0.0 or rvy6 == 0.0
    no_et = qez1 == 0.0 and qez2 == 0.0 and qez3 == 0.0
    no_s = ssz1 == 0.0 and ssz2 == 0.0 and ssz3 == 0.0 and ssz4 == 0.0

    def core(vx: Num, kappa: Num, alpha: Num, gamma: Num, fz: Num, press: Num, rs: Num,
             kappa_in: Num) -> tuple[Num, ...]:
        """``kappa``/``alpha`` after low-speed reduction; ``kappa_in`` before; ``rs`` the
        smooth low-speed factor on the shifts (1 when not reducing)."""
        dfz = (fz - fz0p) / fz0p
        dpi = (press - pi0) * inv_pi0 if has_pressure else 0.0 * fz
        dpi2 = dpi * dpi
        ta = tan(alpha)
        avx = abs(vx)
        sgn_v = sign1(vx)
        alpha_s = ta * sgn_v                 # alpha* = tan(alpha) sgn(Vcx)     (4.E3)
        gamma_s = sin(gamma)                 # gamma* = sin(gamma)              (4.E4)
        no_camber = type(gamma) is float and gamma == 0.0
        gs2 = gamma_s * gamma_s
        vsy = ta * avx
        vc = sqrt(vx * vx + vsy * vsy)
        cos_ap = vx / (vc + eps)             # cos(alpha'), Vc' = Vc + eps      (4.E6)
        if lmuv != 0.0:
            vs = sqrt(kappa * kappa * vx * vx + vsy * vsy)
            lmux_s = lmux / (1.0 + lmuv * vs / v0)   # (4.E7)
            lmuy_s = lmuy / (1.0 + lmuv * vs / v0)
        else:
            lmux_s, lmuy_s = lmux, lmuy
        # Amu = 1 (TNO): LMU' = LMU*                                          (4.E8)

        # -- pure longitudinal slip (4.E9-4.E18)
        mux = (pdx1 + pdx2 * dfz) * ((1.0 + ppx3 * dpi + ppx4 * dpi2)
                                     * ((1.0 - pdx3 * gamma * gamma) * lmux_s))
        dx = mux * fz
        kxk = fz * (pkx1 + pkx2 * dfz) * exp(pkx3 * dfz) * ((1.0 + ppx1 * dpi + ppx2 * dpi2)
                                                            * lkx)
        bx = kxk / (cx * dx + eps * sign1(dx))
        kx = kappa if no_shx else kappa + (phx1 + phx2 * dfz) * lhx * rs
        bk = bx * kx
        if not no_ex:
            ex = minimum((pex1 + pex2 * dfz + pex3 * dfz * dfz) * (1.0 - pex4 * sign1(kx)) * lex,
                         1.0)
            bk = bk - ex * (bk - atan(bk))
        fx0 = dx * sin(cx * atan(bk))
        if not no_svx:
            fx0 = fx0 + fz * (pvx1 + pvx2 * dfz) * lvx * lmux_s * rs
        fx0 = fx0 * sgn_v

        # -- pure lateral slip (4.E19-4.E30)
        pd = 1.0 + ppy2 * dpi
        kya = (pky1 * fz0p * lky) * ((1.0 + ppy1 * dpi) * (1.0 - pky3 * abs(gamma_s))) \
            * sin(pky4 * atan(fz * (1.0 / (fz0p * (pky2 + pky5 * gs2) * pd))))
        kya_p = kya + eps * sign1(kya)                                     # (4.E39)
        shy0 = 0.0 if no_shy else (phy1 + phy2 * dfz) * lhy
        svy0 = 0.0 if no_svy else fz * (pvy1 + pvy2 * dfz) * (lvy * lmuy_s)
        if no_camber:
            shy = shy0
            svy = svy0 * rs
        else:
            svyg = fz * (pvy3 + pvy4 * dfz) * (gamma_s * lkyc * lmuy_s)    # (4.E28)
            if mf52:
                shy = shy0 + phy3 * gamma_s * lkyc
            else:
                kyg0 = fz * (pky6 + pky7 * dfz) * ((1.0 + ppy5 * dpi) * lkyc)   # (4.E30)
                shy = shy0 + (kyg0 * gamma_s - svyg) / kya_p               # (4.E27)
            svy = (svy0 + svyg) * rs                                       # (4.E29)
        shy = shy * rs
        ay = alpha_s + shy
        muy0 = (pdy1 + pdy2 * dfz) * ((1.0 + ppy3 * dpi + ppy4 * dpi2) * lmuy_s)
        muy = muy0 * (1.0 - pdy3 * gs2)                                    # (4.E23)
        dy = muy * fz
        pe = pey1 + pey2 * dfz
        by = kya / (cy * dy + eps * sign1(dy))
        ba = by * ay
        if not no_ey:
            ey = minimum(pe * (1.0 + pey5 * gs2 - (pey3 + pey4 * gamma_s) * sign1(ay)) * ley,
                         1.0)
            ba = ba - ey * (ba - atan(ba))
        fy0 = (dy * sin(cy * atan(ba)) + svy) * sgn_v

        # Fy0 at gamma = 0 (for Mz0', 4.E32 / 4.E74); MFeval does not reduce its shifts.
        # With a scalar zero camber and no reduction it equals fy0 exactly.
        if no_camber and type(rs) is float and rs == 1.0:
            fy0_g0 = fy0
        else:
            kya0 = pky1 * fz0p * (1.0 + ppy1 * dpi) \
                * sin(pky4 * atan((fz / fz0p) / (pky2 * pd))) * lky
            ay0 = alpha_s + shy0
            dy0 = muy0 * fz
            by0 = kya0 / (cy * dy0 + eps * sign1(dy0))
            ba0 = by0 * ay0
            if not no_ey:
                ey0 = minimum(pe * (1.0 - pey3 * sign1(ay0)) * ley, 1.0)
                ba0 = ba0 - ey0 * (ba0 - atan(ba0))
            fy0_g0 = (dy0 * sin(cy * atan(ba0)) + svy0) * sgn_v

        # -- combined slip (4.E50-4.E67)
        if no_gxa:
            fx = fx0
        else:
            bxa = (rbx1 + rbx3 * gs2) / sqrt(1.0 + (rbx2 * kappa) ** 2) * lxal    # (4.E54)
            exa = minimum(rex1 + rex2 * dfz, 1.0)
            b0 = bxa * rhx1
            b1 = bxa * (alpha_s + rhx1)
            gxa = cos(rcx1 * atan(b1 - exa * (b1 - atan(b1)))) \
                / cos(rcx1 * atan(b0 - exa * (b0 - atan(b0))))
            fx = gxa * fx0

        if no_svyk:
            svyk = 0.0
        else:
            dvyk = muy * fz * (rvy1 + rvy2 * dfz + rvy3 * gamma_s) \
                / sqrt(1.0 + (rvy4 * alpha_s) ** 2)                        # (4.E67)
            svyk = dvyk * sin(rvy5 * atan(rvy6 * kappa)) * lvyka * rs      # (4.E66)
        if no_gyk:
            gyk = 1.0
        else:
            shyk = rhy1 + rhy2 * dfz
            eyk = minimum(rey1 + rey2 * dfz, 1.0)
            byk = (rby1 + rby4 * gs2) / sqrt(1.0 + (rby2 * (alpha_s - rby3)) ** 2) * lyka
            c0 = byk * shyk
            c1 = byk * (kappa + shyk)
            gyk = cos(rcy1 * atan(c1 - eyk * (c1 - atan(c1)))) \
                / cos(rcy1 * atan(c0 - eyk * (c0 - atan(c0))))
        fy = gyk * fy0 + svyk

        # -- aligning moment (4.E31-4.E49, 4.E71-4.E78 with Besselink 2010 A54-A60)
        alphar = alpha_s + shy + svy / kya_p                               # (4.E37/38)
        alphat = alpha_s + qhz1 + qhz2 * dfz + (qhz3 + qhz4 * dfz) * gamma_s
        bt = (qbz1 + qbz2 * dfz + qbz3 * dfz * dfz) \
            * ((1.0 + qbz4 * gamma + qbz5 * abs(gamma)) * lky / lmuy_s)    # (A58)
        dt = (qdz1 + qdz2 * dfz) * fz * ((1.0 - ppz1 * dpi) * (1.0 + qdz3 * gamma + qdz4 * gamma
                                                               * gamma) * (r0 / fz0p * ltr))
        et = 0.0 if no_et else minimum((qez1 + qez2 * dfz + qez3 * dfz * dfz)
                     * (1.0 + (qez4 + qez5 * gamma_s) * two_over_pi * atan(bt * qcz1 * alphat)),
                     1.0)                                                  # (4.E44)
        br = qbz9 * lky / lmuy_s + qbz10 * by * cy                         # (4.E45)
        if no_camber:
            drc = (qdz6 + qdz7 * dfz) * lres
        else:
            drc = (qdz6 + qdz7 * dfz) * lres + ((qdz8 + qdz9 * dfz) * (1.0 + ppz2 * dpi)
                                                + (qdz10 + qdz11 * dfz) * abs(gamma_s)) \
                * (gamma_s * lkzc)
        dr = fz * drc * (r0 * lmuy_s) * sgn_v * cos(alpha_s)              # (4.E47)
        ratio2 = (kxk / kya_p) ** 2 * kappa * kappa
        tr = tan(alphar)
        tt = tan(alphat)
        alphar_eq = atan(sqrt(tr * tr + ratio2)) * sign1(alphar)           # (A54)
        alphat_eq = atan(sqrt(tt * tt + ratio2)) * sign1(alphat)           # (A55)
        s_fx = 0.0 if no_s else \
            r0 * (ssz1 + ssz2 * (fy / fz0) + (ssz3 + ssz4 * dfz) * gamma) * ls * fx   # (A56)
        mzr = dr / sqrt(1.0 + (br * alphar_eq) ** 2) * rs                          # (4.E75)
        bte = bt * alphat_eq
        if not no_et:
            bte = bte - et * (bte - atan(bte))
        trail = dt * cos(qcz1 * atan(bte)) * cos_ap * lfzo * rs
        if mf52:
            mz = -trail * (fy - svyk) + mzr + s_fx
        else:
            mz = -trail * (gyk * fy0_g0) + mzr + s_fx                      # (4.E71/72)

        # -- overturning moment (TNO / Besselink 2010 eq. 49)
        fzm = where(fz < fzmin, fz * (fz * inv_fzmin) ** 2, fz) if fzmin > 0.0 else fz
        fyr = fy / fz0
        mx = r0 * fzm * lmx * (
            qsx1 * lvmx - qsx2 * gamma * (1.0 + ppmx1 * dpi) + qsx3 * fyr
            + qsx4 * cos(qsx5 * atan((qsx6 * fzm / fz0) ** 2))
            * sin(qsx7 * gamma + qsx8 * atan(qsx9 * fyr))
            + qsx10 * atan(qsx11 * fzm / fz0) * gamma)
        if qsx12 != 0.0 or qsx13 != 0.0 or qsx14 != 0.0:
            mx = mx + r0 * lmx * (fy * (qsx13 + qsx14 * abs(gamma))
                                  - fzm * qsx12 * gamma * abs(gamma))

        # -- rolling resistance moment (Besselink 2010 A48; MF 5.2: MF-Tyre manual)
        fzy = where(fz < fzmin, fz * fz * inv_fzmin, fz) if fzmin > 0.0 else fz
        vr = vx / v0
        vr4 = vr * vr * vr * vr
        if mf52:
            my = -r0 * fzy * lmy * (qsy1 + qsy2 * (fx / fz0) + qsy3 * abs(vr) + qsy4 * vr4)
        else:
            pr = press * inv_pi0 if has_pressure else 1.0
            my = -r0 * fz0 * lmy * (qsy1 + qsy2 * (fx / fz0) + qsy3 * abs(vr) + qsy4 * vr4
                                    + (qsy5 + qsy6 * (fzy / fz0)) * gamma * gamma) \
                * ((fzy / fz0) ** qsy7 * pr ** qsy8)
        # MFeval's low-speed / locked-wheel treatment of My: zero at vx = 0 and at kappa = -1
        my = my * sgn_v
        k1v = (kappa_in + 1.0) * avx
        red = sin(0.5 * math.pi * k1v / vxlow) if vxlow > 0.0 else 0.0 * k1v
        below = (kappa_in + vxlow) * avx < -vxlow
        my = where(below, -my, where(k1v <= vxlow, my * red, my))
        my = where(avx > 0.0, my, 0.0 * my)

        # -- effective rolling radius (Besselink 2010 eqs. 1, 7; omega from 2.5)
        if has_cz:
            cz = cz0 * (1.0 + pfz1 * dpi)
            defl = (fz0 / cz) * (dreff * atan(breff * fz / fz0) + freff * fz / fz0)
            re = r0 * q_re0 - defl       # start at omega = 0; the map contracts fast
            spin = (kappa_in + 1.0) * vx
            for _ in range(re_iterations):
                wr = spin / re * (r0 / v0)
                re = r0 * (q_re0 + q_v1 * wr * wr) - defl
            omega = spin / re
            # contact length 2a (Besselink 2010 eqs. 9-10; MF 5.2 Q_A1/Q_A2)
            fze = where(r0 - fz / cz < r_bottom, (r0 - r_bottom) * cz, fz)
            if use_qra:
                nr = fze / (cz * r0)
                two_a = 2.0 * r0 * (q_ra2 * nr + q_ra1 * sqrt(nr))
            else:
                nr = fze / fz0
                two_a = 2.0 * r0 * (q_a2 * nr + q_a1 * sqrt(nr))
        else:
            re = omega = two_a = nan + 0.0 * fz

        # -- relaxation lengths (Besselink 2010 eq. 19; MF 5.2 PTX/PTY)
        if ptx_x:
            sig_x = (ptx1 + ptx2 * dfz) * exp(-ptx3 * dfz) * lsgkp * r0 * fz / fz0
        elif cx0 > 0.0:
            sig_x = abs(kxk / (cx0 * (1.0 + pcfx1 * dfz + pcfx2 * dfz * dfz)
                               * (1.0 + pcfx3 * dpi)))
        else:
            sig_x = nan + 0.0 * fz
        if ptx_y:
            sig_y = pty1 * sin(2.0 * atan(fz * inv_pty2)) * (1.0 - pky3 * abs(gamma)) * r0 \
                * lfzo * lsgal
        elif cy0 > 0.0:
            sig_y = abs(kya / (cy0 * (1.0 + pcfy1 * dfz + pcfy2 * dfz * dfz)
                               * (1.0 + pcfy3 * dpi)))
        else:
            sig_y = nan + 0.0 * fz
        return (fx, fy, mz, mx, my, kxk, kya, mux, muy, trail, mzr, sig_x, sig_y, re, two_a,
                omega)

    return core


def undefined_outputs(tyre: TirTyre) -> tuple[str, ...]:
    """The output columns ``tyre`` cannot give: NaN in every sample, whatever the status.

    ``effective_radius``, ``contact_length`` and ``omega`` without VERTICAL_STIFFNESS;
    ``sigma_x`` (``sigma_y``) in an MF 6.x file with neither LONGITUDINAL_STIFFNESS
    (LATERAL_STIFFNESS) nor PTX1 (PTY1). Every other output of an ``OK`` sample is finite.
    """
    p = tyre.params
    missing = set()
    if not p['VERTICAL_STIFFNESS'] > 0.0:
        missing |= {'effective_radius', 'contact_length', 'omega'}
    if not tyre.mf52 and not p['LONGITUDINAL_STIFFNESS'] > 0.0 and not tyre.given('PTX1'):
        missing.add('sigma_x')
    if not tyre.mf52 and not p['LATERAL_STIFFNESS'] > 0.0 and not tyre.given('PTY1'):
        missing.add('sigma_y')
    return tuple(name for name in OUTPUT_FIELDS if name in missing)


@dataclass(frozen=True)
class _Guard:
    """The output rows the last guard checks (the file's defined outputs)."""

    rows: list[int]
    every_row: bool
    mask: tuple[bool, ...]


_CORES: weakref.WeakKeyDictionary[TirTyre, tuple[Core, Core, dict[str, float], _Guard]] = \
    weakref.WeakKeyDictionary()


def _cores(tyre: TirTyre) -> tuple[Core, Core, dict[str, float], _Guard]:
    cached = _CORES.get(tyre)
    if cached is None:
        p = tyre.params
        limits = {k: float(p[k]) for k in (
            'FZMIN', 'FZMAX', 'KPUMIN', 'KPUMAX', 'ALPMIN', 'ALPMAX', 'CAMMIN', 'CAMMAX',
            'PRESMIN', 'PRESMAX', 'VXLOW', 'INFLPRES', 'NOMPRES', 'LONGVL')}
        missing = undefined_outputs(tyre)
        mask = tuple(name not in missing for name in OUTPUT_FIELDS)
        guard = _Guard([i for i, keep in enumerate(mask) if keep], all(mask), mask)
        cached = (_build_core(tyre, _NUMPY), _build_core(tyre, _MATH), limits, guard)
        _CORES[tyre] = cached
    return cached


# -- input handling -------------------------------------------------------------------------


def _classify_py(vx: float, slip: float, alpha: float, fz: float, camber: float,
                 press: float, check_pressure: bool) -> int:
    """Status of one sample outside the input domain (first reason wins; never 0)."""
    values = (vx, slip, alpha, fz, camber, press)
    for v in values:
        if v != v:
            return int(Status.NAN_INPUT)
    for v in values:
        if v in (math.inf, -math.inf):
            return int(Status.INF_INPUT)
    if slip < SLIP_LOCKED:
        return int(Status.SLIP_BELOW_LOCKED)
    if abs(alpha) >= ALPHA_LIMIT:
        return int(Status.ALPHA_OUT_OF_RANGE)
    if check_pressure and press <= 0.0:
        return int(Status.OUT_OF_RANGE)
    # |vx| > VX_MAX, slip > SLIP_MAX, fz > FZ_MAX, |camber| >= CAMBER_LIMIT or
    # pressure > PRESSURE_MAX: the only reasons left for failing _evaluate_py's test
    return int(Status.INPUT_BEYOND_DOMAIN)


_F64: Final = np.dtype(np.float64)
_NDARRAY: Final = np.ndarray


def _small_lists(raw: tuple[Any, ...],
                 limit: int) -> tuple[list[list[float]], tuple[int, ...]] | None:
    """The inputs as lists of floats, and their shape, for the usual small call: each input
    a Python float, a 1-D float64 array or a list of Python floats, the arrays and lists of
    one length n, 1 <= n <= ``limit`` (or all floats: shape ()). The values are those the
    general path gives; None when it must handle the call (broadcasting, other types)."""
    n = 0
    parts: list[Any] = []
    for v in raw:
        kind = type(v)
        if kind is float:
            parts.append(v)
        elif kind is _NDARRAY:
            if not (v.ndim == 1 and v.dtype is _F64
                    and (len(v) == n if n else 0 < len(v) <= limit)):
                return None
            n = len(v)
            parts.append(v.tolist())
        elif kind is list:
            # only exact floats: np.asarray would convert anything else (ints, strings...)
            if not ((len(v) == n if n else 0 < len(v) <= limit)
                    and not [x for x in v if type(x) is not float]):
                return None
            n = len(v)
            parts.append(v)  # read only, never modified
        else:
            return None
    if not n:
        return [[v] for v in parts], ()
    return [v if type(v) is list else [v] * n for v in parts], (n,)


def evaluate_mf(tyre: TirTyre, vx: npt.ArrayLike = 0.0, slip: npt.ArrayLike = 0.0,
                alpha: npt.ArrayLike = 0.0, fz: npt.ArrayLike = 0.0,
                camber: npt.ArrayLike = 0.0, pressure: npt.ArrayLike | None = None, *,
                low_speed: bool = True, range_mode: str = 'flag',
                path: str = 'auto') -> MFResult:
    """Evaluate the Magic Formula of ``tyre`` at broadcast inputs (SI, ISO-W signs).

    ``pressure`` None uses the file's INFLPRES (files without NOMPRES have no pressure
    effects and ignore it). ``low_speed`` True applies MFeval's VXLOW reduction (slip,
    slip angle and curve shifts fade out smoothly as |vx| -> 0, so forces go to 0 at
    standstill, continuously; reverse driving is handled by the sign of vx); False
    evaluates the formulas as given and marks |vx| < VXLOW as ``SPEED_BELOW_MODEL``.
    ``range_mode`` 'flag' evaluates inputs outside the file's ranges as given and marks
    them ``OUT_OF_RANGE``; 'clip' evaluates them at the clipped value (slip to KPUMIN..KPUMAX,
    alpha to ALPMIN..ALPMAX, camber to CAMMIN..CAMMAX, pressure to PRESMIN..PRESMAX, fz
    down to FZMAX) and marks them ``OUT_OF_RANGE`` with ``clipped`` True.
    Invalid samples (NaN, inf, slip < -1, |alpha| >= pi/2, pressure <= 0) give NaN outputs
    and their status; fz <= 0 gives zero forces and moments (status OK). Never raises for
    sample values; raises ``TyreModelError`` for a bad ``range_mode`` or input shapes.
    """
    if range_mode not in RANGE_MODES:
        raise TyreModelError(f'range_mode {range_mode!r} is not one of {RANGE_MODES}',
                             key='range_mode')
    if path not in PATHS:
        raise ValueError(f'path {path!r} is not one of {", ".join(PATHS)}')
    core_np, core_py, lim, guard = _cores(tyre)
    if pressure is None:
        pressure = lim['INFLPRES']
    raw = (vx, slip, alpha, fz, camber, pressure)
    small = (None if path == 'vector' else
             _small_lists(raw, SCALAR_PATH_MAX if path == 'auto' else sys.maxsize))
    shape: tuple[int, ...]
    if small is not None:
        lists, shape = small
    elif path != 'vector' and all(type(v) is float or type(v) is int for v in raw):
        shape = ()
        lists = [[float(v)] for v in raw]  # type: ignore[arg-type]
    else:
        try:
            arrays = [v if type(v) is np.ndarray and v.dtype == np.float64 else
                      np.asarray(v, dtype=np.float64) for v in raw]
            shapes = {a.shape for a in arrays}
            shapes.discard(())
            shape = (shapes.pop() if len(shapes) == 1 else
                     np.broadcast_shapes(*shapes) if shapes else ())
        except (ValueError, TypeError) as exc:
            raise TyreModelError(f'inputs cannot be broadcast together: {exc}') from None
        size = math.prod(shape)
        if size == 0 or path == 'vector' or (path == 'auto' and size > SCALAR_PATH_MAX):
            return _evaluate_np(core_np, lim, guard, arrays, shape, low_speed, range_mode)
        flat1 = len(shape) == 1
        lists = [(a.tolist() if flat1 else a.reshape(-1).tolist()) if a.shape == shape else
                 [float(a.reshape(-1)[0])] * size if a.size == 1 else
                 np.broadcast_to(a, shape).reshape(-1).tolist() for a in arrays]
    try:
        return _evaluate_py(core_py, lim, guard, lists, shape, low_speed, range_mode)
    except (ArithmeticError, ValueError, TypeError):
        # an overflow, division by zero or domain error (a complex power) in a degenerate
        # file: numpy gives inf/NaN, which the last guard turns into NON_FINITE_RESULT
        arrays = [np.asarray(v, dtype=np.float64).reshape(shape) for v in lists]
        return _evaluate_np(core_np, lim, guard, arrays, shape, low_speed, range_mode)


def _evaluate_py(core: Core, lim: dict[str, float], guard: _Guard, lists: list[list[float]],
                 shape: tuple[int, ...], low_speed: bool, range_mode: str) -> MFResult:
    check_p = lim['NOMPRES'] > 0.0
    fzmin, fzmax = lim['FZMIN'], lim['FZMAX']
    kmin, kmax, amin, amax = lim['KPUMIN'], lim['KPUMAX'], lim['ALPMIN'], lim['ALPMAX']
    cmin, cmax = lim['CAMMIN'], lim['CAMMAX']
    pmin, pmax = (lim['PRESMIN'], lim['PRESMAX']) if check_p else (-math.inf, math.inf)
    vxlow = lim['VXLOW']
    slow_limit = -1.0 if low_speed else vxlow
    reduce = low_speed and vxlow > 0.0
    clip = range_mode == 'clip'
    alpha_limit, camber_limit = ALPHA_LIMIT, CAMBER_LIMIT
    vx_max, slip_max, fz_max, inf = VX_MAX, SLIP_MAX, FZ_MAX, math.inf
    # the pressure domain: (0, PRESSURE_MAX] when the file has NOMPRES, else any finite value
    p_lo, p_hi = (0.0, PRESSURE_MAX) if check_p else (-inf, sys.float_info.max)
    values: list[float] = []  # the outputs, sample after sample (n x _N_OUT, row-major)
    extend = values.extend
    flags: dict[int, tuple[int, bool, bool]] = {}  # index -> (status, out_of_range, clipped)
    rejected: list[int] = []  # samples outside the input domain (NaN rows)
    nan_row = (math.nan,) * _N_OUT
    n = 0
    for vx, slip, alpha, fz, camber, press in zip(*lists, strict=True):
        index = n
        n += 1
        # the input domain in one test (comparisons are False for NaN: NaN and inf fail it)
        if not (-vx_max <= vx <= vx_max and -1.0 <= slip <= slip_max
                and -alpha_limit < alpha < alpha_limit and -inf < fz <= fz_max
                and -camber_limit < camber < camber_limit and p_lo < press <= p_hi):
            code = _classify_py(vx, slip, alpha, fz, camber, press, check_p)
            extend(nan_row)
            flags[index] = (code, code == Status.OUT_OF_RANGE, False)
            rejected.append(index)
            continue
        if not check_p:
            press = 1.0
        airborne = fz <= 0.0
        oor = not airborne and not (
            kmin <= slip <= kmax and amin <= alpha <= amax and cmin <= camber <= cmax
            and fzmin <= fz <= fzmax and pmin <= press <= pmax)
        clipped = False
        if oor and clip:
            slip = min(max(slip, kmin), kmax)
            alpha = min(max(alpha, amin), amax)
            camber = min(max(camber, cmin), cmax)
            fz = min(fz, fzmax)
            press = min(max(press, pmin), pmax)
            clipped = True
        kappa, alph, rs = slip, alpha, 1.0
        avx = abs(vx)
        if reduce and avx <= vxlow:
            rs = 0.5 * (1.0 - math.cos(math.pi * vx / vxlow))
            kappa = slip * avx / vxlow
            ssum = avx + abs(math.tan(alpha) * vx)
            if ssum < vxlow:
                alph = alpha * ssum / vxlow
        out = core(vx, kappa, alph, camber, fz if fz > 0.0 else 0.0, press, rs, slip)
        if airborne:
            row = list(out)
            for i in _FORCE_IDX:
                row[i] = 0.0
            extend(row)
        else:
            extend(out)
        slow = avx < slow_limit and not airborne
        if oor or slow:
            flags[index] = (int(Status.SPEED_BELOW_MODEL) if slow else int(Status.OUT_OF_RANGE),
                            True, clipped)
    if not math.isfinite(sum(values)):  # rejected samples, undefined columns or the guard
        _guard_py(values, flags, rejected, guard, n)
    # one array for all outputs; each output is a column view of it (no copies)
    table = np.fromiter(values, np.float64, n * _N_OUT).reshape(n, _N_OUT).T
    status = np.zeros(n, dtype=np.uint8)
    oor_a = np.zeros(n, dtype=np.bool_)
    clp = np.zeros(n, dtype=np.bool_)
    for index, (code, out_r, was_clipped) in flags.items():
        status[index], oor_a[index], clp[index] = code, out_r, was_clipped
    if shape == (n,):
        return _result(list(table), status, oor_a, clp)
    return _result([c.reshape(shape) for c in table], status.reshape(shape),
                   oor_a.reshape(shape), clp.reshape(shape))


def _guard_py(values: list[float], flags: dict[int, tuple[int, bool, bool]],
              rejected: list[int], guard: _Guard, n: int) -> None:
    """The last guard of the scalar path: an evaluated sample with a non-finite output (of
    the columns the file defines) gets NaN outputs and ``NON_FINITE_RESULT``."""
    skip = set(rejected)
    nan_row = [math.nan] * _N_OUT
    for i in range(n):
        if i in skip:
            continue
        row = values[i * _N_OUT:(i + 1) * _N_OUT]
        if all(map(math.isfinite, itertools.compress(row, guard.mask))):
            continue  # (the sum of finite values can overflow: each one is checked here)
        values[i * _N_OUT:(i + 1) * _N_OUT] = nan_row
        _code, out_r, was_clipped = flags.get(i, (0, False, False))
        flags[i] = (int(Status.NON_FINITE_RESULT), out_r, was_clipped)


def _evaluate_np(core: Core, lim: dict[str, float], guard: _Guard, arrays: list[FloatArray],
                 shape: tuple[int, ...], low_speed: bool, range_mode: str) -> MFResult:
    size = math.prod(shape)
    # uniform inputs (size 1) stay Python floats: their terms cost one scalar op, not n
    flat: list[Num] = [float(a.reshape(-1)[0]) if a.size == 1 else
                       np.broadcast_to(a, shape).reshape(size) for a in arrays]
    out = np.empty((_N_OUT, size), dtype=np.float64)
    status = np.zeros(size, dtype=np.uint8)
    oor = np.zeros(size, dtype=np.bool_)
    clipped = np.zeros(size, dtype=np.bool_)
    for start in range(0, size, CHUNK):
        sl = slice(start, min(start + CHUNK, size))
        chunk = [a if type(a) is float else a[sl] for a in flat]
        _chunk_np(core, lim, guard, chunk, low_speed, range_mode, out[:, sl], status[sl],
                  oor[sl], clipped[sl])
    cols = [c.reshape(shape) for c in out]
    return _result(cols, status.reshape(shape), oor.reshape(shape), clipped.reshape(shape))


def _chunk_np(core: Core, lim: dict[str, float], guard: _Guard, arrays: list[Num],
              low_speed: bool, range_mode: str, out: FloatArray,
              status: npt.NDArray[np.uint8], oor: npt.NDArray[np.bool_],
              clipped: npt.NDArray[np.bool_]) -> None:
    n = out.shape[1]
    vx, slip, alpha, fz, camber, press = arrays
    check_p = lim['NOMPRES'] > 0.0
    # -- invalid inputs. Cheap test first: the input domain on each input's extremes (min
    # and max propagate NaN, and NaN fails every comparison, so NaN and inf fail it too)
    (vlo, vhi), (slo, shi), (alo, ahi), (flo, fhi), (clo, chi), (plo, phi) = (
        _extremes(a) for a in arrays)
    p_lo, p_hi = (0.0, PRESSURE_MAX) if check_p else (-math.inf, sys.float_info.max)
    anybad = not (-VX_MAX <= vlo and vhi <= VX_MAX and SLIP_LOCKED <= slo and shi <= SLIP_MAX
                  and -ALPHA_LIMIT < alo and ahi < ALPHA_LIMIT and -math.inf < flo
                  and fhi <= FZ_MAX and -CAMBER_LIMIT < clo and chi < CAMBER_LIMIT
                  and p_lo < plo and phi <= p_hi)
    bad: Num = False
    if anybad:
        full = [np.broadcast_to(np.asarray(a, dtype=np.float64), (n,)) for a in arrays]
        with np.errstate(invalid='ignore'):
            stacked = np.stack(full)
            no = np.zeros(n, dtype=np.bool_)
            beyond = ((np.abs(full[0]) > VX_MAX) | (full[1] > SLIP_MAX) | (full[3] > FZ_MAX)
                      | (np.abs(full[4]) >= CAMBER_LIMIT)
                      | ((full[5] > PRESSURE_MAX) if check_p else no))
            cond = [np.isnan(stacked).any(axis=0), np.isinf(stacked).any(axis=0),
                    full[1] < SLIP_LOCKED, np.abs(full[2]) >= ALPHA_LIMIT,
                    (full[5] <= 0.0) if check_p else no, beyond]
        code = np.select(cond, [int(Status.NAN_INPUT), int(Status.INF_INPUT),
                                int(Status.SLIP_BELOW_LOCKED), int(Status.ALPHA_OUT_OF_RANGE),
                                int(Status.OUT_OF_RANGE), int(Status.INPUT_BEYOND_DOMAIN)],
                         0).astype(np.uint8)
        bad = code != 0
        vx = np.where(bad, 0.0, full[0])
        slip = np.where(bad, 0.0, full[1])
        alpha = np.where(bad, 0.0, full[2])
        fz = np.where(bad, 0.0, full[3])
        camber = np.where(bad, 0.0, full[4])
        press = np.where(bad, lim['NOMPRES'] if check_p else 1.0, full[5])
    if not check_p:
        press = 1.0
    airborne = fz <= 0.0
    any_air = bool(np.any(airborne))
    # -- property-file ranges (absent ranges are infinite and skipped)
    out_r: Num = False
    for value, lo, hi in ((slip, 'KPUMIN', 'KPUMAX'), (alpha, 'ALPMIN', 'ALPMAX'),
                          (camber, 'CAMMIN', 'CAMMAX'), (fz, 'FZMIN', 'FZMAX'),
                          (press, 'PRESMIN', 'PRESMAX')):
        if value is press and not check_p:
            continue
        if math.isfinite(lim[lo]) and lim[lo] > -math.inf:
            out_r = out_r | (value < lim[lo])
        if math.isfinite(lim[hi]):
            out_r = out_r | (value > lim[hi])
    valid = np.logical_not(np.logical_or(airborne, bad))
    out_r = np.logical_and(out_r, valid) if any_air or anybad else out_r
    any_oor = bool(np.any(out_r))
    if range_mode == 'clip' and any_oor:
        # only the samples flagged out of range (never airborne or invalid ones: as the
        # scalar path does)
        slip = np.where(out_r, np.clip(slip, lim['KPUMIN'], lim['KPUMAX']), slip)
        alpha = np.where(out_r, np.clip(alpha, lim['ALPMIN'], lim['ALPMAX']), alpha)
        camber = np.where(out_r, np.clip(camber, lim['CAMMIN'], lim['CAMMAX']), camber)
        fz = np.where(out_r, np.minimum(fz, lim['FZMAX']), fz)
        if check_p:
            press = np.where(out_r, np.clip(press, lim['PRESMIN'], lim['PRESMAX']), press)
        clipped[:] = out_r
    fzc = np.maximum(fz, 0.0) if any_air else fz
    vxlow = lim['VXLOW']
    avx = np.abs(vx)
    slow: Num = False
    rs: Num = 1.0
    kappa, alph = slip, alpha
    if low_speed:
        if vxlow > 0.0 and bool(np.any(avx <= vxlow)):
            low = avx <= vxlow
            rs = np.where(low, 0.5 * (1.0 - np.cos(math.pi * vx / vxlow)), 1.0)
            kappa = np.where(low, slip * avx / vxlow, slip)
            ssum = avx + np.abs(np.tan(alpha) * vx)
            alph = np.where(ssum < vxlow, alpha * ssum / vxlow, alpha)
    else:
        slow = np.logical_and(avx < vxlow, np.logical_not(np.logical_or(airborne, bad)))
    res = _core_np(core, n, (vx, kappa, alph, camber, fzc, press, rs, slip))
    # the last guard's cheap test, while each output is in cache: a NaN or inf in any
    # defined column makes the sum of squares non-finite (so may a huge finite value: the
    # exact test below then finds nothing)
    dot, mask = np.dot, guard.mask
    check = 0.0
    with np.errstate(over='ignore', invalid='ignore'):
        for i, r in enumerate(res):
            out[i] = r
            if mask[i]:
                check += dot(r, r)
    if any_air:
        for i in _FORCE_IDX:
            out[i][airborne] = 0.0
    if anybad:
        out[:, bad] = np.nan
    if anybad or any_oor or bool(np.any(slow)):
        status[:] = np.where(bad, code if anybad else 0,
                             np.where(slow, np.uint8(Status.SPEED_BELOW_MODEL),
                                      np.where(out_r, np.uint8(Status.OUT_OF_RANGE),
                                               np.uint8(0))))
        oor[:] = out_r | slow | (bad & (code == Status.OUT_OF_RANGE) if anybad else False)
    # -- the last guard: an evaluated sample with a non-finite output (of the columns the
    # file defines) gets NaN outputs and NON_FINITE_RESULT
    if not math.isfinite(float(check)):
        checked = out if guard.every_row else out[guard.rows]
        broken = ~np.isfinite(checked).all(axis=0)
        if anybad:
            broken &= ~bad
        if broken.any():
            out[:, broken] = np.nan
            status[broken] = Status.NON_FINITE_RESULT


def _extremes(a: Num) -> tuple[float, float]:
    """(min, max) of an input chunk (NaN if it holds a NaN), or (a, a) for a float."""
    if type(a) is float:
        return a, a
    with np.errstate(invalid='ignore'):
        return float(a.min()), float(a.max())


def _core_np(core: Core, n: int, args: tuple[Num, ...]) -> tuple[Num, ...]:
    """The numpy back end; never raises. Inputs that are Python floats (uniform over the
    batch) can raise in Python arithmetic (``**`` overflow, division by zero): then again
    with every input an array, where IEEE rules give inf/NaN for the guard to catch."""
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        try:
            return core(*args)
        except (ArithmeticError, ValueError, TypeError):
            pass
        arrays = [np.full(n, a) if type(a) is float else a for a in args]
        try:
            return core(*arrays)
        except (ArithmeticError, ValueError):  # only the file's constants left: give up
            return (np.full(n, np.nan),) * _N_OUT
