"""A straightforward numpy transcription of MODEL.md sections 2-3: the baseline the
optimised core is measured against (same results, written the obvious way)."""

from __future__ import annotations

import numpy as np

from tyre_ros.core import BrushParams


def naive_brush(p: BrushParams, vx, slip, alpha, fz):
    vx, s, alpha, fz = np.broadcast_arrays(*(np.asarray(v, float) for v in (vx, slip, alpha,
                                                                         fz)))
    with np.errstate(all='ignore'):
        dz = fz / p.vertical_stiffness                                   # (4)
        a = np.sqrt(p.unloaded_radius ** 2 - (p.unloaded_radius - dz) ** 2)  # (5)
        cpy = p.cpy_load_gradient * (fz - p.cpy_reference_load) + p.cpy0   # (44)
        dmu = p.mu_load_gradient * (fz - p.mu_reference_load)              # (43)
        sx = np.where(s > -1, s / (1 + s), np.inf)                          # (10)
        sy = np.where(s > -1, np.tan(alpha) / (1 + s), np.inf)             # (11)
        sig = np.hypot(sx, sy)
        theta = np.arctan2(cpy * np.tan(alpha), p.cpx * s)                 # (16)
        beta = np.arctan2(np.tan(alpha), s)                                # (20)
        vs = np.abs(vx) * np.hypot(s, np.tan(alpha))
        mu_adh = np.hypot(p.mu_x0 * np.cos(theta), p.mu_y0 * np.sin(theta)) + dmu  # (39)
        mu_sl = np.hypot(p.mu_x0 * np.cos(beta), p.mu_y0 * np.sin(beta)) / (
            1 + p.mu_speed_decay * vs) + dmu                               # (40), (42)
        big_theta = np.hypot(p.cpx * sx, cpy * sy)                        # (26)
        xt = (4 * a ** 3 * big_theta - 3 * a * mu_adh * fz) / (3 * mu_adh * fz)  # (27)
        total = (xt >= a) | (s <= -1)                                      # (28)
        xt = np.where(total, a, xt)
        slide = 3 * mu_sl * fz * (2 * a ** 3 / 3 + a ** 2 * xt - xt ** 3 / 3) / (4 * a ** 3)
        adh = a ** 2 / 2 - a * xt + xt ** 2 / 2
        cb = np.where(sig > 0, np.cos(beta), 0.0)
        sb = np.where(sig > 0, np.sin(beta), 0.0)
        fx = np.where(total, mu_sl * fz * cb, p.cpx * adh * sx + slide * cb)    # (32), (35)
        fy = np.where(total, mu_sl * fz * sb, cpy * adh * sy + slide * sb)      # (33), (36)
        mz = np.where(total, 0.0,
                      cpy * (a ** 3 / 6 - a * xt ** 2 / 2 + xt ** 3 / 3) * sy
                      + 3 * mu_sl * fz * (-a ** 4 / 4 + a ** 2 * xt ** 2 / 2 - xt ** 4 / 4)
                      / (4 * a ** 3) * sb)                                  # (34)
        air = fz <= 0
        fx, fy, mz = (np.where(air, 0.0, v) for v in (fx, -fy, -mz))
    return fx, fy, mz
