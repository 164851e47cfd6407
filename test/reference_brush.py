"""A slow, independent reference for the brush model: the distributed forces of MODEL.md
integrated numerically along the patch, one sample at a time, in plain Python.

Nothing of the closed form is reused: the contact length comes from the triangle of
eq. (5) as written, the transition point is found by bisection on the pointwise adhesion
condition (17), and the forces and moment are Gauss-Legendre quadratures of the
distributed forces (14)-(15), (18)-(19) over the adhesion and sliding parts of the patch.
"""

from __future__ import annotations

import math

import numpy as np

from tyre_ros.core import BrushParams

_GL_X, _GL_W = np.polynomial.legendre.leggauss(12)


def _quad(f, lo: float, hi: float) -> float:
    if hi <= lo:
        return 0.0
    half = 0.5 * (hi - lo)
    mid = 0.5 * (hi + lo)
    return float(sum(w * f(mid + half * t) for t, w in zip(_GL_X, _GL_W, strict=True))) * half


def reference_brush(p: BrushParams, vx: float, slip: float, alpha: float, fz: float):
    """(fx, fy, mz, a, xt) in the ISO-W frame, or None where the model does not apply."""
    s = slip
    if not all(math.isfinite(v) for v in (vx, s, alpha, fz)):
        return None
    if s < -1.0 or abs(alpha) >= math.pi / 2:
        return None
    if fz <= 0.0:
        return (0.0, 0.0, 0.0, 0.0, 0.0)
    r0 = p.unloaded_radius
    dz = fz / p.vertical_stiffness
    if dz >= r0:
        return None
    a = math.sqrt(r0 ** 2 - (r0 - dz) ** 2)                       # (5)
    cpy = p.cpy_load_gradient * (fz - p.cpy_reference_load) + p.cpy0   # (44)
    dmu = p.mu_load_gradient * (fz - p.mu_reference_load)              # (43)
    tan_a = math.tan(alpha)

    def qz(x: float) -> float:                                     # (9)
        return 3.0 * fz / (4.0 * a) * (1.0 - (x / a) ** 2)

    # sliding velocity direction and speed (section 1)
    vsx, vsy = s * abs(vx), tan_a * abs(vx)
    vs = math.sqrt(vsx ** 2 + vsy ** 2)
    beta = math.atan2(tan_a, s)                                    # (20)
    mu_sl = math.sqrt((p.mu_x0 * math.cos(beta)) ** 2 + (p.mu_y0 * math.sin(beta)) ** 2)
    mu_sl = mu_sl / (1.0 + p.mu_speed_decay * vs) + dmu            # (40), (42)
    if s > -1.0:
        sig_x, sig_y = s / (1.0 + s), tan_a / (1.0 + s)            # (10), (11)
        theta = math.atan2(cpy * sig_y, p.cpx * sig_x)             # (16)
    else:
        sig_x = sig_y = math.inf
        theta = math.atan2(cpy * tan_a, p.cpx * s)
    mu_adh = math.sqrt((p.mu_x0 * math.cos(theta)) ** 2
                       + (p.mu_y0 * math.sin(theta)) ** 2) + dmu   # (39)
    if cpy <= 0.0 or mu_adh <= 0.0 or mu_sl <= 0.0:
        return None

    def q_adh(x: float) -> tuple[float, float]:                    # (14), (15)
        return p.cpx * (a - x) * sig_x, cpy * (a - x) * sig_y

    def adheres(x: float) -> bool:                                 # (17)
        if s <= -1.0:
            return False
        qx, qy = q_adh(x)
        return math.sqrt(qx * qx + qy * qy) <= mu_adh * qz(x)

    # bisection for the transition point: sliding behind it, adhesion ahead of it
    lo, hi = -a, a
    if adheres(-a):
        xt = -a
    else:
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if adheres(mid):
                hi = mid
            else:
                lo = mid
        xt = hi
    if xt >= a * (1.0 - 1e-12):
        xt = a
    cb, sb = math.cos(beta), math.sin(beta)
    fx = _quad(lambda x: mu_sl * qz(x) * cb, -a, xt) + _quad(lambda x: q_adh(x)[0], xt, a)
    fy = _quad(lambda x: mu_sl * qz(x) * sb, -a, xt) + _quad(lambda x: q_adh(x)[1], xt, a)
    mz = (_quad(lambda x: x * mu_sl * qz(x) * sb, -a, xt)
          + _quad(lambda x: x * q_adh(x)[1], xt, a))
    return (fx, -fy, -mz, a, xt)                                    # ISO-W signs
