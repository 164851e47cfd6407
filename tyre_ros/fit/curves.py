"""The arrays behind ``tyre-ros plot`` and the fit report: characteristic curves, carpet
plots (the paper's Figs 7-8) and the friction ellipse, for a brush parameter set or a
``.tir`` file. Plotting (report.py) only draws what these functions return, so tests can
check the plotted numbers against the models."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tyre_ros.core.brush import evaluate_brush
from tyre_ros.core.magic_formula import evaluate_mf
from tyre_ros.core.params import BrushParams
from tyre_ros.core.tir import TirTyre

FloatArray = npt.NDArray[np.float64]
#: A tyre model as a function of broadcast (vx, slip, alpha, fz) -> (fx, fy, mz).
ForceModel = Callable[[FloatArray, FloatArray, FloatArray, FloatArray],
                      tuple[FloatArray, FloatArray, FloatArray]]


def brush_model(params: BrushParams) -> ForceModel:
    """The brush model (numpy path) as a ``ForceModel``."""
    def model(vx: FloatArray, slip: FloatArray, alpha: FloatArray,
              fz: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        vx, slip, alpha, fz = np.broadcast_arrays(vx, slip, alpha, fz)
        r = evaluate_brush(params, vx=vx, slip=slip, alpha=alpha, fz=fz, path='vector')
        return r.fx, r.fy, r.mz
    return model


def mf_model(tyre: TirTyre) -> ForceModel:
    """The Magic Formula of ``tyre`` (camber 0, the file's pressure) as a ``ForceModel``."""
    def model(vx: FloatArray, slip: FloatArray, alpha: FloatArray,
              fz: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        vx, slip, alpha, fz = np.broadcast_arrays(vx, slip, alpha, fz)
        r = evaluate_mf(tyre, vx=vx, slip=slip, alpha=alpha, fz=fz, path='vector')
        return r.fx, r.fy, r.mz
    return model


@dataclass(frozen=True)
class Characteristic:
    """Pure-slip curves at each load: ``fx[i]`` over ``kappa``, ``fy[i]``/``mz[i]`` over
    ``alpha`` [rad] at ``loads[i]``."""

    loads: FloatArray
    kappa: FloatArray
    alpha: FloatArray
    fx: FloatArray
    fy: FloatArray
    mz: FloatArray


def characteristic(model: ForceModel, loads: Sequence[float], vx: float, *,
                   kappa_max: float = 0.3, alpha_max_deg: float = 12.0,
                   points: int = 121) -> Characteristic:
    """Fx-kappa (alpha 0), Fy-alpha and Mz-alpha (kappa 0) at each load."""
    fz = np.asarray(loads, dtype=np.float64)[:, None]
    kappa = np.linspace(-kappa_max, kappa_max, points)
    alpha = np.radians(np.linspace(-alpha_max_deg, alpha_max_deg, points))
    fx, _, _ = model(np.full((fz.size, points), vx), kappa[None, :] + 0.0 * fz,
                     np.zeros((fz.size, points)), fz + 0.0 * kappa)
    _, fy, mz = model(np.full((fz.size, points), vx), np.zeros((fz.size, points)),
                      alpha[None, :] + 0.0 * fz, fz + 0.0 * alpha)
    return Characteristic(loads=fz[:, 0].copy(), kappa=kappa, alpha=alpha, fx=fx, fy=fy,
                          mz=mz)


@dataclass(frozen=True)
class Carpet:
    """Fy against Fx at load ``fz``: ``by_alpha`` lines at constant slip angle
    ``alphas`` [rad] (kappa swept over ``kappa``), ``by_kappa`` lines at constant slip
    ratio ``kappas`` (alpha swept over ``alpha``). Arrays ``[line, point]``."""

    fz: float
    alphas: FloatArray
    kappa: FloatArray
    fx_by_alpha: FloatArray
    fy_by_alpha: FloatArray
    kappas: FloatArray
    alpha: FloatArray
    fx_by_kappa: FloatArray
    fy_by_kappa: FloatArray


def carpet(model: ForceModel, fz: float, vx: float, *,
           alphas_deg: Sequence[float] = (1.0, 2.0, 4.0, 6.0, 8.0, 10.0),
           kappas: Sequence[float] = (-0.2, -0.1, -0.05, -0.02, 0.0, 0.02, 0.05, 0.1, 0.2),
           kappa_max: float = 0.3, alpha_max_deg: float = 12.0,
           points: int = 121) -> Carpet:
    """The carpet plots of the paper's Figs 7-8 at one load."""
    al = np.radians(np.asarray(alphas_deg, dtype=np.float64))[:, None]
    kappa = np.linspace(-kappa_max, kappa_max, points)[None, :]
    fx_a, fy_a, _ = model(np.asarray(vx), kappa, al, np.asarray(fz))
    kp = np.asarray(kappas, dtype=np.float64)[:, None]
    alpha = np.radians(np.linspace(0.0, alpha_max_deg, points))[None, :]
    fx_k, fy_k, _ = model(np.asarray(vx), kp, alpha, np.asarray(fz))
    return Carpet(fz=float(fz), alphas=al[:, 0], kappa=kappa[0], fx_by_alpha=fx_a,
                  fy_by_alpha=fy_a, kappas=kp[:, 0], alpha=alpha[0], fx_by_kappa=fx_k,
                  fy_by_kappa=fy_k)


@dataclass(frozen=True)
class FrictionEllipse:
    """Combined-slip force cloud (``fx``, ``fy``) over a kappa-alpha grid at load ``fz``,
    and the ellipse with the pure-slip peaks ``fx_max``, ``fy_max`` as semi-axes."""

    fz: float
    fx: FloatArray
    fy: FloatArray
    fx_max: float
    fy_max: float


def friction_ellipse(model: ForceModel, fz: float, vx: float, *, kappa_max: float = 0.3,
                     alpha_max_deg: float = 12.0, points: int = 61) -> FrictionEllipse:
    kappa = np.linspace(-kappa_max, kappa_max, points)[:, None]
    alpha = np.radians(np.linspace(-alpha_max_deg, alpha_max_deg, points))[None, :]
    fx, fy, _ = model(np.asarray(vx), kappa, alpha, np.asarray(fz))
    pure_x = np.abs(fx[:, points // 2])
    pure_y = np.abs(fy[points // 2, :])
    return FrictionEllipse(fz=float(fz), fx=fx, fy=fy, fx_max=float(np.nanmax(pure_x)),
                           fy_max=float(np.nanmax(pure_y)))


def fy_at_fx(fx_line: FloatArray, fy_line: FloatArray, fx_abs: float,
             braking: bool) -> float:
    """|Fy| on one constant-alpha carpet line where |Fx| = ``fx_abs``, on the braking
    (Fx < 0) or the driving side, by linear interpolation on the monotonic part nearest
    Fx = 0 (NaN when the line does not reach ``fx_abs``)."""
    fx = np.asarray(fx_line)
    fy = np.abs(np.asarray(fy_line))
    i0 = int(np.argmin(np.abs(fx)))
    step = -1 if braking else 1
    idx = [i0]
    i = i0
    while 0 <= i + step < fx.size and abs(fx[i + step]) > abs(fx[i]) and (
            (fx[i + step] < 0) == braking or fx[i + step] == 0.0):
        i += step
        idx.append(i)
    xs = np.abs(fx[idx])
    if fx_abs > xs[-1] or fx_abs < xs[0]:
        return float('nan')
    return float(np.interp(fx_abs, xs, fy[idx]))
