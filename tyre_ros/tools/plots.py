"""Plots people want to look at: forces against time and slip, and the contact patch's
adhesion and sliding zones. PNG files via matplotlib's Agg backend (no display needed)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import numpy.typing as npt  # noqa: E402

from tyre_ros.core import BrushParams, brush_profile, evaluate_brush  # noqa: E402

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Series:
    """One wheel's time series: time [s] and named columns (fx, fy, mz, ...)."""

    t: FloatArray
    columns: Mapping[str, FloatArray]


def forces_vs_time(path: Path, live: Mapping[str, Series],
                   replay: Mapping[str, Series] | None = None,
                   events: Sequence[tuple[float, str]] = ()) -> Path:
    """Fx, Fy and Mz of every wheel against time; replay drawn over live, events marked."""
    fig, axes = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    labels = (('fx', 'Fx [N]'), ('fy', 'Fy [N]'), ('mz', 'Mz [N·m]'))
    for ax, (name, label) in zip(axes, labels, strict=True):
        for wheel, series in live.items():
            line, = ax.plot(series.t, series.columns[name], label=f'{wheel} live', lw=1.6)
            if replay and wheel in replay:
                rs = replay[wheel]
                ax.plot(rs.t, rs.columns[name], ls='--', lw=0.9, color='k', alpha=0.6,
                        label=f'{wheel} offline replay' if wheel == next(iter(live)) else None)
        for t_event, text in events:
            ax.axvline(t_event, color='tab:red', ls=':', lw=1.2)
            if ax is axes[0]:
                ax.annotate(text, (t_event, 1.0), xycoords=('data', 'axes fraction'),
                            xytext=(4, -12), textcoords='offset points', color='tab:red',
                            fontsize=8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(ncol=5, fontsize=7, loc='lower left')
    axes[-1].set_xlabel('time [s]')
    fig.suptitle('Tyre forces against time (ISO-W: Fx > 0 traction, Fy > 0 to the left)')
    return _save(fig, path)


def forces_vs_slip(path: Path, models: Mapping[str, BrushParams], fz: float,
                   vx: float = 20.0,
                   points: Mapping[str, Mapping[str, FloatArray]] | None = None) -> Path:
    """Fx against slip and Fy against slip angle for each parameter set at load ``fz``, with
    a run's operating points (``points[wheel]`` has slip, alpha, fx, fy) scattered over
    them (those are at their own load and combined slip, hence off the pure-slip curves)."""
    fig, (ax_x, ax_y) = plt.subplots(1, 2, figsize=(11, 4.5))
    slip = np.linspace(-1.0, 0.3, 661)
    alpha = np.radians(np.linspace(-12.0, 12.0, 481))
    for name, params in models.items():
        rx = evaluate_brush(params, vx=vx, slip=slip, alpha=0.0, fz=fz)
        ry = evaluate_brush(params, vx=vx, slip=0.0, alpha=alpha, fz=fz)
        ax_x.plot(slip, rx.fx, lw=2, label=f'{name}, pure slip, Fz = {fz:.0f} N')
        ax_y.plot(np.degrees(alpha), ry.fy, lw=2, label=f'{name}, pure slip, Fz = {fz:.0f} N')
    for marker, (wheel, cols) in zip('o^sv<>', (points or {}).items(), strict=False):
        ax_x.scatter(cols['slip'], cols['fx'], s=5, marker=marker, alpha=0.5,
                     label=f'{wheel} run')
        ax_y.scatter(np.degrees(cols['alpha']), cols['fy'], s=5, marker=marker, alpha=0.5,
                     label=f'{wheel} run')
    ax_x.set_xlabel('slip ratio [-]')
    ax_x.set_ylabel('Fx [N]')
    ax_x.set_title('Longitudinal force, pure slip')
    ax_y.set_xlabel('slip angle [deg]')
    ax_y.set_ylabel('Fy [N]')
    ax_y.set_title('Lateral force, pure side slip (α > 0 gives Fy < 0)')
    for ax in (ax_x, ax_y):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return _save(fig, path)


def contact_patch(path: Path, cases: Sequence[tuple[str, BrushParams, float, float, float,
                                                    float]]) -> Path:
    """Adhesion and sliding zones along the patch: for each case
    ``(label, params, vx, slip, alpha, fz)`` the distributed forces |q| against the
    friction limit mu*qz, with the sliding zone shaded."""
    fig, axes = plt.subplots(len(cases), 1, figsize=(9, 2.3 * len(cases)), squeeze=False)
    for ax, (label, params, vx, slip, alpha, fz) in zip(axes[:, 0], cases, strict=True):
        prof = brush_profile(params, vx=vx, slip=slip, alpha=alpha, fz=fz, points=401)
        r = prof.result
        x_mm = prof.x * 1e3
        q = np.hypot(prof.qx, prof.qy)
        ax.plot(x_mm, prof.qz * float(r.mu_adhesion), color='k', lw=1,
                label='adhesion limit μ_adh·qz')
        ax.plot(x_mm, q, color='tab:blue', lw=1.8, label='|q| tread force')
        ax.fill_between(x_mm, 0, q, where=prof.sliding, color='tab:orange', alpha=0.35,
                        label='sliding')
        ax.fill_between(x_mm, 0, q, where=~prof.sliding, color='tab:green', alpha=0.25,
                        label='adhesion')
        ax.set_title(f'{label}: slip {slip:.3f}, α {np.degrees(alpha):.2f}°, Fz {fz:.0f} N — '
                     f'adhesion {float(r.adhesion_fraction) * 100:.0f} %, '
                     f'xt = {float(r.transition_x) * 1e3:.0f} mm', fontsize=9)
        ax.set_ylabel('N/m')
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc='upper left')
    axes[-1, 0].set_xlabel('x along the patch [mm] (trailing edge −a … leading edge +a)')
    return _save(fig, path)


def _save(fig: plt.Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


@dataclass(frozen=True)
class StepLag:
    """One wheel's steering step under ``dynamics: relaxation``: time [s] and travelled
    distance [m] from the step, the node's (transient) and the steady Fy [N], the slip
    angle and the transient one [rad], and the relaxation length at the step [m]."""

    t: FloatArray
    x: FloatArray
    fy: FloatArray
    fy_steady: FloatArray
    alpha: FloatArray
    alpha_transient: FloatArray
    sigma_y: float        #: at the step (zero slip angle: the largest)
    sigma_y_end: float    #: at the end of the run
    x_63: float  #: travelled distance at which fy reached 63.2 % of its step (nan: never)
    x_63_alpha: float  #: the same for tan(alpha')


def dynamics_step(path: Path, wheels: Mapping[str, StepLag]) -> Path:
    """Steady against transient Fy over time, and alpha' over travelled distance, with the
    distance at 63.2 % (one relaxation length) marked."""
    fig, (ax_f, ax_a) = plt.subplots(2, 1, figsize=(10, 7.5))
    for k, (wheel, s) in enumerate(wheels.items()):
        color = f'C{k}'
        # 'pre': the new input is held over the interval before the sample that brings it
        ax_f.step(s.t * 1e3, s.fy_steady, where='pre', color=color, ls='--', lw=1.0,
                  label=f'{wheel} steady (dynamics: steady)')
        ax_f.plot(s.t * 1e3, s.fy, color=color, lw=1.8, marker='.', ms=4,
                  label=f'{wheel} transient (node, dynamics: relaxation)')
        level = s.fy_steady[0] + (1.0 - np.exp(-1.0)) * (s.fy_steady[-1] - s.fy_steady[0])
        ax_f.axhline(level, color=color, ls=':', lw=0.8)
        if np.isfinite(s.x_63):
            t_63 = float(np.interp(s.x_63, s.x, s.t))
            ax_f.plot([t_63 * 1e3], [level], marker='o', color=color, mfc='none', ms=9)
            ax_f.annotate(f'63.2 % after {s.x_63:.3f} m (σy {s.sigma_y:.3f} m)',
                          (t_63 * 1e3, level), xytext=(8, 6 - 14 * k),
                          textcoords='offset points', fontsize=8, color=color)
        ax_a.step(s.x, np.degrees(s.alpha), where='pre', color=color, ls='--', lw=1.0,
                  label=f'{wheel} α (input)')
        ax_a.plot(s.x, np.degrees(s.alpha_transient), color=color, lw=1.8, marker='.',
                  ms=4, label=f"{wheel} α' (transient)")
        ax_a.axvline(s.sigma_y, color=color, ls=':', lw=1.0)
        ax_a.annotate(f'x = σy at the step = {s.sigma_y:.3f} m', (s.sigma_y, 0.05 + 0.1 * k),
                      xycoords=('data', 'axes fraction'), xytext=(4, 0),
                      textcoords='offset points', fontsize=8, color=color)
    ax_f.set_xlabel('time from the step [ms]')
    ax_f.set_ylabel('Fy [N]')
    ax_f.set_title('Steering step: the side force builds up over the relaxation length')
    ax_a.set_xlabel('distance travelled from the step [m]')
    ax_a.set_ylabel('slip angle [deg]')
    ax_a.set_title("Transient slip angle α' (σy falls as the patch starts to slide, so 63.2 % "
                   'comes before one σy of the step)', fontsize=10)
    for ax in (ax_f, ax_a):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return _save(fig, path)
