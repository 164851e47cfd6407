"""``tyre-ros plot`` and ``tyre-ros fit --report``: PNG files are written and the plotted
arrays are the models' own numbers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tyre_ros.cli import main
from tyre_ros.core import BrushParams, evaluate_brush, evaluate_mf, load_tir
from tyre_ros.fit.curves import (brush_model, characteristic, friction_ellipse, mf_model)

REPO = Path(__file__).resolve().parents[1]
TIR = REPO / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir'
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


def _pngs(printed: str) -> list[Path]:
    paths = [Path(line.split('wrote ', 1)[-1]) for line in printed.splitlines()
             if line.endswith('.png')]
    for p in paths:
        assert p.read_bytes()[:8] == PNG_MAGIC and p.stat().st_size > 10_000, p
    return paths


def test_plot_brush_and_tir_overlaid(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                     ) -> None:
    params = tmp_path / 'p.yaml'
    params.write_text('tyre_node:\n  ros__parameters:\n    brush:\n      mu_x0: 1.2\n')
    out = tmp_path / 'plots'
    assert main(['plot', '--params', str(params), '--tir', str(TIR), '--out', str(out)]) == 0
    paths = _pngs(capsys.readouterr().out)
    assert sorted(p.name for p in paths) == ['carpets.png', 'characteristic.png',
                                             'friction_ellipse.png']
    assert all(p.parent == out for p in paths)


def test_plot_defaults_and_bad_options(tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['plot', '--out', str(tmp_path / 'a'), '--fz', '3000,5000']) == 0
    assert len(_pngs(capsys.readouterr().out)) == 3
    assert main(['plot', '--out', str(tmp_path / 'b'), '--fz', '3000,-1']) == 2
    assert 'loads must be positive' in capsys.readouterr().err
    assert main(['plot', '--out', str(tmp_path / 'c'), '--set', 'cpx0=1']) == 2
    assert "did you mean 'cpx'" in capsys.readouterr().err


def test_plotted_curves_are_the_models() -> None:
    params = BrushParams(mu_y0=1.1)
    c = characteristic(brush_model(params), [2000.0, 4000.0], 15.0)
    for i, fz in enumerate((2000.0, 4000.0)):
        rx = evaluate_brush(params, vx=15.0, slip=c.kappa, alpha=0.0, fz=fz)
        ry = evaluate_brush(params, vx=15.0, slip=0.0, alpha=c.alpha, fz=fz)
        np.testing.assert_array_equal(c.fx[i], rx.fx)
        np.testing.assert_array_equal(c.fy[i], ry.fy)
        np.testing.assert_array_equal(c.mz[i], ry.mz)
    tyre = load_tir(TIR)
    m = characteristic(mf_model(tyre), [4000.0], 16.7)
    r = evaluate_mf(tyre, vx=16.7, slip=0.0, alpha=m.alpha, fz=4000.0)
    np.testing.assert_allclose(m.fy[0], r.fy, rtol=1e-12, atol=1e-9)
    e = friction_ellipse(brush_model(params), 4000.0, 15.0)
    # the ellipse semi-axes are the pure-slip peaks on the plotted grid
    assert e.fx_max == pytest.approx(np.max(np.abs(e.fx[:, e.fx.shape[1] // 2])))
    assert e.fy_max == pytest.approx(np.max(np.abs(e.fy[e.fy.shape[0] // 2, :])))
    assert np.all(np.hypot(e.fx, e.fy) <= 4000.0 * 1.1 * 1.0001 + 1e-9)


def test_fit_report_writes_plots(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rep = tmp_path / 'report'
    assert main(['fit', '--tir', str(TIR), '--out', str(tmp_path / 'p.yaml'), '--starts', '1',
                 '--report', str(rep)]) == 0
    paths = _pngs(capsys.readouterr().out)
    assert sorted(p.name for p in paths) == ['carpets.png', 'characteristic.png',
                                             'fit_vs_data.png', 'friction_ellipse.png']


def test_fit_report_for_measured_data(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                      ) -> None:
    # combined-slip rows only: fit_vs_data falls back to measured-against-fitted scatter
    rng = np.random.default_rng(5)
    n = 300
    truth = BrushParams(cpx=6.0e6, mu_x0=1.1)
    slip = rng.uniform(-0.15, 0.15, n)
    alpha = rng.uniform(0.01, 0.15, n)
    fz = rng.uniform(2000.0, 6000.0, n)
    r = evaluate_brush(truth, vx=15.0, slip=slip, alpha=alpha, fz=fz)
    lines = ['vx,slip,alpha,fz,fx,fy,mz'] + [
        f'15.0,{slip[i]!r},{alpha[i]!r},{fz[i]!r},{r.fx[i]!r},{r.fy[i]!r},{r.mz[i]!r}'
        for i in range(n)]
    src = tmp_path / 'm.csv'
    src.write_text('\n'.join(lines) + '\n')
    rep = tmp_path / 'rep'
    assert main(['fit', '--data', str(src), '--out', str(tmp_path / 'p.yaml'), '--starts',
                 '1', '--report', str(rep), '--fix', 'cpy_reference_load=4000', '--fix',
                 'mu_reference_load=4000']) == 0
    printed = capsys.readouterr().out
    assert 'Fz=' in printed  # four load bins
    assert len(_pngs(printed)) == 4
