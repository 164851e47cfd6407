"""Output of a fit: the printed table, the ROS params file, and PNG plots (matplotlib Agg)
of data against fit per load and of the carpets; also the plots of ``tyre-ros plot``."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tyre_ros.core.params import BRUSH_SCHEMA  # noqa: E402

from .brush_fit import FitResult, load_groups, predict  # noqa: E402
from .curves import (Carpet, Characteristic, ForceModel, FrictionEllipse,  # noqa: E402
                     brush_model, carpet, characteristic, friction_ellipse)
from .data import Samples  # noqa: E402

#: The node name key of the written params file (as config/tyre_node.yaml: any namespace).
NODE_KEY = '/**/tyre_node'


def yaml_float(value: float) -> str:
    """A float both PyYAML and ROS 2's parser read as a float (repr, with a '.' in the
    mantissa: PyYAML reads '1e-05' as a string and ROS reads '4000' as an integer)."""
    text = repr(float(value))
    mantissa, e, exponent = text.partition('e')
    if '.' not in mantissa:
        mantissa += '.0'
    return mantissa + (e + exponent if e else '')


def params_yaml(result: FitResult, *, source: str) -> str:
    """The fitted parameters as a ROS params file in the node's layout."""
    lines = [f'# Brush parameters fitted by tyre-ros fit to {source}',
             f'# ({result.n_samples} samples, loss {result.loss}, {result.starts} start(s)).']
    for ch in ('fx', 'fy', 'mz'):
        try:
            row = result.error(ch)
        except KeyError:
            continue
        lines.append(f'# {ch}: RMS {row.rms_pct:.2f} %, max {row.max_pct:.2f} % of the peak '
                     f'{result.peaks[ch]:.1f}')
    if result.unidentifiable:
        lines.append(f'# not identified by the data: {", ".join(result.unidentifiable)}')
    lines += [f'{NODE_KEY}:', '  ros__parameters:', '    brush:']
    values = result.params.as_dict()
    for spec in BRUSH_SCHEMA:
        state = 'fitted' if spec.name in result.free else 'fixed'
        lines.append(f'      {spec.name}: {yaml_float(values[spec.name])}  # {spec.unit}, '
                     f'{state}')
    return '\n'.join(lines) + '\n'


def format_table(result: FitResult, *, fixed_notes: Mapping[str, str] | None = None) -> str:
    """The printed summary: errors per channel and group, parameters with standard errors,
    the unidentifiable ones and the strongest correlations."""
    out = [f'{"channel":<8}{"group":<16}{"n":>6}{"RMS %":>9}{"max %":>9}']
    for row in result.errors:
        out.append(f'{row.channel:<8}{row.group:<16}{row.n:>6}{row.rms_pct:>9.2f}'
                   f'{row.max_pct:>9.2f}')
    out.append('(errors in % of the channel peak: '
               + ', '.join(f'{k} {v:.1f}' for k, v in result.peaks.items()) + ')')
    out.append('')
    out.append(f'{"parameter":<22}{"value":>14}{"std error":>12}{"rel %":>9}  unit / note')
    values = result.params.as_dict()
    notes = dict(fixed_notes or {})
    for spec in BRUSH_SCHEMA:
        v = values[spec.name]
        if spec.name in result.free:
            s = result.std_errors[spec.name]
            rel = abs(s / v) * 100.0 if v != 0.0 and math.isfinite(s) else math.nan
            note = result.unidentifiable.get(spec.name, 'fitted')
            out.append(f'{spec.name:<22}{v:>14.6g}{s:>12.3g}{rel:>9.3g}  {spec.unit}; {note}')
        else:
            out.append(f'{spec.name:<22}{v:>14.6g}{"":>12}{"":>9}  {spec.unit}; fixed'
                       + (f' ({notes[spec.name]})' if spec.name in notes else ''))
    out.append('')
    if result.unidentifiable:
        out.append('not identifiable from these data:')
        out += [f'  {k}: {v}' for k, v in result.unidentifiable.items()]
    else:
        out.append('every fitted parameter is identified by the data')
    poor = result.poorly_determined
    if poor:
        out.append('poorly determined (standard error > 1 % of the value): ' + ', '.join(
            f'{n} ({result.relative_std(n):.1%})' for n in poor))
    corr = result.correlation
    pairs = []
    for i in range(len(result.free)):
        for j in range(i + 1, len(result.free)):
            if math.isfinite(corr[i, j]):
                pairs.append((abs(corr[i, j]), result.free[i], result.free[j], corr[i, j]))
    pairs.sort(reverse=True)
    if pairs:
        out.append('strongest correlations: ' + ', '.join(
            f'{a}/{b} {c:+.3f}' for _, a, b, c in pairs[:3]))
    return '\n'.join(out)


# -- plots ----------------------------------------------------------------------------------

def _save(fig: plt.Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_characteristic(path: Path, curves: Mapping[str, Characteristic]) -> Path:
    """Fx-kappa, Fy-alpha, Mz-alpha at each load, one line style per model."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    styles = ('-', '--', ':', '-.')
    for (name, c), ls in zip(curves.items(), styles, strict=False):
        for i, fz in enumerate(c.loads):
            label = f'{name}, Fz {fz:.0f} N'
            axes[0].plot(c.kappa, c.fx[i], ls=ls, color=f'C{i}', label=label)
            axes[1].plot(np.degrees(c.alpha), c.fy[i], ls=ls, color=f'C{i}', label=label)
            axes[2].plot(np.degrees(c.alpha), c.mz[i], ls=ls, color=f'C{i}', label=label)
    for ax, (xl, yl, title) in zip(axes, (
            ('slip ratio κ [-]', 'Fx [N]', 'Fx–κ (α = 0)'),
            ('slip angle α [deg]', 'Fy [N]', 'Fy–α (κ = 0)'),
            ('slip angle α [deg]', 'Mz [N·m]', 'Mz–α (κ = 0)')), strict=True):
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.set_title(title)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    return _save(fig, path)


def plot_carpets(path: Path, carpets: Mapping[str, Carpet]) -> Path:
    """Fy against Fx at constant alpha (left) and constant kappa (right), the paper's
    Figs 7-8 (Fy shown as -Fy, positive for positive slip angles, as in the paper)."""
    fig, (ax_a, ax_k) = plt.subplots(1, 2, figsize=(13, 5.2))
    styles = ('-', '--', ':', '-.')
    for (name, c), ls in zip(carpets.items(), styles, strict=False):
        for i, a in enumerate(c.alphas):
            ax_a.plot(c.fx_by_alpha[i], -c.fy_by_alpha[i], ls=ls, color=f'C{i}',
                      label=f'{name}, α {np.degrees(a):.0f}°')
        for i, k in enumerate(c.kappas):
            ax_k.plot(c.fx_by_kappa[i], -c.fy_by_kappa[i], ls=ls, color=f'C{i}',
                      label=f'{name}, κ {k:+.2f}')
    fz = next(iter(carpets.values())).fz
    ax_a.set_title(f'Constant slip angle, κ swept (Fz {fz:.0f} N)')
    ax_k.set_title(f'Constant slip ratio, α swept (Fz {fz:.0f} N)')
    for ax in (ax_a, ax_k):
        ax.set_xlabel('Fx [N] (< 0 braking)')
        ax.set_ylabel('−Fy [N]')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, ncol=2, loc='lower center')
    return _save(fig, path)


def plot_ellipse(path: Path, ellipses: Mapping[str, FrictionEllipse]) -> Path:
    """The combined-slip force cloud and the friction ellipse of the pure-slip peaks."""
    fig, ax = plt.subplots(figsize=(6.5, 6.5))
    t = np.linspace(0.0, 2.0 * np.pi, 361)
    for i, (name, e) in enumerate(ellipses.items()):
        ax.scatter(e.fx.ravel(), e.fy.ravel(), s=2, color=f'C{i}', alpha=0.35,
                   label=f'{name}: combined slip')
        ax.plot(e.fx_max * np.cos(t), e.fy_max * np.sin(t), color=f'C{i}', lw=1.8,
                label=f'{name}: ellipse {e.fx_max:.0f} × {e.fy_max:.0f} N')
    ax.set_title(f'Friction ellipse (Fz {next(iter(ellipses.values())).fz:.0f} N)')
    ax.set_xlabel('Fx [N]')
    ax.set_ylabel('Fy [N]')
    ax.set_aspect('equal')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, path)


def plot_fit_vs_data(path: Path, samples: Samples, result: FitResult) -> Path:
    """Per load: data against fit for Fx-kappa (rows with alpha = 0), Fy-alpha and Mz-alpha
    (rows with kappa = 0), the paper's Figs 9-10; measured-vs-fitted scatter when the data
    have no pure-slip rows."""
    groups = load_groups(samples.fz)
    fig, axes = plt.subplots(len(groups), 3, figsize=(15, 3.6 * len(groups)), squeeze=False)
    model = brush_model(result.params)
    fitted = predict(result.params, samples)
    for row, (label, mask) in zip(axes, groups, strict=True):
        fz = float(np.mean(samples.fz[mask]))
        vx = float(np.mean(samples.vx[mask]))
        px = mask & (np.abs(samples.alpha) < np.radians(0.25))
        py = mask & (np.abs(samples.slip) < 0.0025)
        panels = (('fx', px, samples.slip, 'κ [-]'),
                  ('fy', py, np.degrees(samples.alpha), 'α [deg]'),
                  ('mz', py, np.degrees(samples.alpha), 'α [deg]'))
        for ax, (ch, sel, xv, xl) in zip(row, panels, strict=True):
            data = {'fx': samples.fx, 'fy': samples.fy, 'mz': samples.mz}[ch]
            if data is None:
                ax.set_visible(False)
                continue
            unit = 'N·m' if ch == 'mz' else 'N'
            if sel.sum() >= 3:
                ax.plot(xv[sel], data[sel], 'o', ms=3, color='k', label='data')
                lo, hi = float(np.min(xv[sel])), float(np.max(xv[sel]))
                xs = np.linspace(lo, hi, 201)
                if ch == 'fx':
                    f = model(np.asarray(vx), xs, np.asarray(0.0), np.asarray(fz))[0]
                else:
                    f = model(np.asarray(vx), np.asarray(0.0), np.radians(xs),
                              np.asarray(fz))[1 if ch == 'fy' else 2]
                ax.plot(xs, f, color='tab:red', lw=1.8, label=f'brush fit at {fz:.0f} N')
                ax.set_xlabel(xl)
                ax.set_ylabel(f'{ch} [{unit}]')
            else:
                ax.plot(data[mask], fitted[ch][mask], '.', ms=3, label='samples')
                lim = float(np.max(np.abs(data[mask])))
                ax.plot([-lim, lim], [-lim, lim], 'k:', lw=1, label='fitted = measured')
                ax.set_xlabel(f'measured {ch} [{unit}]')
                ax.set_ylabel(f'fitted {ch} [{unit}]')
            try:
                err = result.error(ch, label)
                ax.set_title(f'{ch}, {label}: RMS {err.rms_pct:.1f} %, max {err.max_pct:.1f} %',
                             fontsize=9)
            except KeyError:
                ax.set_title(f'{ch}, {label}', fontsize=9)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    return _save(fig, path)


def model_plots(out_dir: Path, models: Mapping[str, ForceModel], loads: Sequence[float],
                vx: float, *, prefix: str = '') -> list[Path]:
    """Characteristic curves, carpets (at the middle load) and the friction ellipse of every
    model, overlaid, as PNGs in ``out_dir``; returns their paths."""
    mid = float(loads[len(loads) // 2])
    curves = {n: characteristic(m, loads, vx) for n, m in models.items()}
    carpets = {n: carpet(m, mid, vx) for n, m in models.items()}
    ellipses = {n: friction_ellipse(m, mid, vx) for n, m in models.items()}
    return [plot_characteristic(out_dir / f'{prefix}characteristic.png', curves),
            plot_carpets(out_dir / f'{prefix}carpets.png', carpets),
            plot_ellipse(out_dir / f'{prefix}friction_ellipse.png', ellipses)]

