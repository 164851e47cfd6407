"""Brush identification (``tyre_ros.fit``, ``tyre-ros fit``): recovery of known parameters
from synthetic brush data, fits to real .tir files, the written params file through the
project's loader and a real node process, the paper's carpet observation, bad input."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from tyre_ros.cli import main
from tyre_ros.config import load_brush_params
from tyre_ros.core import BrushParams, evaluate_brush, load_tir
from tyre_ros.fit import FitResult, Samples, fit_brush, predict, samples_from_tir
from tyre_ros.fit.curves import brush_model, carpet, fy_at_fx
from tyre_ros.fit.data import grid_inputs

REPO = Path(__file__).resolve().parents[1]
REFDATA = Path('/work/shared/refdata')
TIR_FILES = sorted((REPO / 'config' / 'tyres').glob('*.tir')) + sorted(
    p for d in ('tir', 'mfeval') for p in (REFDATA / d).glob('*.tir'))
#: .tir files whose Fy the brush model cannot follow to 5 % (measured figures in
#: docs/identification.md): strict xfail, so a fix shows up.
BEYOND_BRUSH = {'Sedan_Pac02Tire.tir'}

TRUTH = BrushParams(cpx=6.0e6, cpy0=3.0e6, cpy_load_gradient=-250.0, mu_x0=1.1, mu_y0=0.9,
                    mu_speed_decay=0.03, mu_load_gradient=-3.0e-5)
#: far from the truth (factors 0.5-2 and an order of magnitude on the small terms)
AWAY = dataclasses.replace(BrushParams(), cpx=3.0e6, cpy0=5.5e6, cpy_load_gradient=-60.0,
                           mu_x0=0.8, mu_y0=1.3, mu_speed_decay=0.004, mu_load_gradient=-2e-6)


def synthetic(params: BrushParams, noise: float = 0.0, seed: int = 7) -> Samples:
    """The default grid (loads 2, 4, 6 kN) evaluated by the brush model, with Gaussian
    noise of ``noise`` times each channel's peak added."""
    g = grid_inputs(4000.0, 16.7)
    r = evaluate_brush(params, vx=g['vx'], slip=g['slip'], alpha=g['alpha'], fz=g['fz'])
    assert (r.status == 0).all()
    rng = np.random.default_rng(seed)
    out = {}
    for ch in ('fx', 'fy', 'mz'):
        clean = getattr(r, ch)
        out[ch] = clean + noise * np.max(np.abs(clean)) * rng.standard_normal(clean.size)
    return Samples(**g, **out)


def test_noise_free_recovery_to_1e_6() -> None:
    result = fit_brush(synthetic(TRUTH), start=AWAY, starts=1)
    assert result.success
    assert not result.unidentifiable and not result.poorly_determined
    for name in result.free:
        got, want = getattr(result.params, name), getattr(TRUTH, name)
        assert abs(got / want - 1.0) < 1e-6, (name, got, want)
    assert result.error('fx').rms_pct < 1e-6 and result.error('fy').rms_pct < 1e-6


def test_two_percent_noise_recovers_identifiable_and_names_the_rest() -> None:
    # free: the default set plus a parameter that only trades off with another
    # (cpy_reference_load with cpy0: Cpy = Cpy0 + K1 (Fz - Fz1) is linear) and one the
    # steady forces do not depend on (carcass_stiffness_x: dynamics only)
    free = ('cpx', 'cpy0', 'cpy_load_gradient', 'mu_x0', 'mu_y0', 'mu_speed_decay',
            'mu_load_gradient', 'cpy_reference_load', 'carcass_stiffness_x')
    result = fit_brush(synthetic(TRUTH, noise=0.02), start=AWAY, free=free, starts=3)
    assert set(result.unidentifiable) == {'cpy0', 'cpy_reference_load',
                                          'carcass_stiffness_x'}
    assert 'zero Jacobian' in result.unidentifiable['carcass_stiffness_x']
    assert 'cpy0' in result.unidentifiable['cpy_reference_load']
    # the combination that is identified: Cpy at zero load
    cpy_zero = result.params.cpy0 - result.params.cpy_load_gradient * \
        result.params.cpy_reference_load
    truth_zero = TRUTH.cpy0 - TRUTH.cpy_load_gradient * TRUTH.cpy_reference_load
    assert abs(cpy_zero / truth_zero - 1.0) < 0.02
    check_noisy_recovery(result)


def check_noisy_recovery(result: FitResult) -> None:
    """Well-determined parameters (1-sigma below 1 %) within 2 %; the poorly determined
    ones (the load and speed sensitivities here: 2-5 % standard error at this noise) within
    3 standard errors, and named."""
    assert set(result.well_determined) >= {'cpx', 'mu_x0', 'mu_y0'} & set(result.free)
    assert set(result.poorly_determined) <= {'cpy_load_gradient', 'mu_speed_decay',
                                             'mu_load_gradient'}
    for name in result.identified:
        got, want = getattr(result.params, name), getattr(TRUTH, name)
        std = result.std_errors[name]
        assert math.isfinite(std) and std > 0.0
        if name in result.well_determined:
            assert abs(got / want - 1.0) < 0.02, (name, got, want, std)
        else:
            assert abs(got - want) < 3.0 * std, (name, got, want, std)


def test_two_percent_noise_default_free_set_all_identified() -> None:
    result = fit_brush(synthetic(TRUTH, noise=0.02, seed=11), start=AWAY, starts=3)
    assert not result.unidentifiable
    assert 'cpy0' in result.well_determined
    check_noisy_recovery(result)


def test_robust_loss_resists_outliers() -> None:
    s = synthetic(TRUTH)
    fx = s.fx.copy()
    fx[::50] += 3000.0  # 2 % of the rows grossly wrong
    bad = dataclasses.replace(s, fx=fx)
    robust = fit_brush(bad, start=AWAY, loss='soft_l1', starts=2, f_scale=0.01)
    plain = fit_brush(bad, start=AWAY, loss='linear', starts=2)
    err_r = abs(robust.params.cpx / TRUTH.cpx - 1.0)
    err_p = abs(plain.params.cpx / TRUTH.cpx - 1.0)
    assert err_r < 0.01 and err_r < err_p


TIR_CASES = [pytest.param(p, id=p.name, marks=pytest.mark.xfail(
    strict=True, reason='the brush model cannot follow the Fy of this file to 5 % (figures: '
    'docs/identification.md)')) if p.name in BEYOND_BRUSH else pytest.param(p, id=p.name)
    for p in TIR_FILES]


@pytest.mark.parametrize('path', TIR_CASES)
def test_fit_to_tir_within_five_percent(path: Path, tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    if not path.exists():
        pytest.skip(f'{path} absent')
    out = tmp_path / 'fitted.yaml'
    assert main(['fit', '--tir', str(path), '--out', str(out)]) == 0
    printed = capsys.readouterr().out
    assert 'wrote' in printed
    params = load_brush_params(out)
    tyre = load_tir(path)
    assert params.unloaded_radius == tyre['UNLOADED_RADIUS']
    assert params.vertical_stiffness == tyre['VERTICAL_STIFFNESS']
    assert params.cpy_reference_load == params.mu_reference_load == tyre['FNOMIN']
    for key, name in (('LONGITUDINAL_STIFFNESS', 'carcass_stiffness_x'),
                      ('LATERAL_STIFFNESS', 'carcass_stiffness_y')):
        want = tyre[key] if tyre.given(key) else getattr(BrushParams(), name)
        assert getattr(params, name) == want, name
    samples = samples_from_tir(tyre)
    model = predict(params, samples)
    pure = (samples.slip == 0.0) | (samples.alpha == 0.0)
    for ch in ('fx', 'fy'):
        data = getattr(samples, ch)
        peak = np.max(np.abs(data))
        for mask in (pure, ~pure):
            rms = np.sqrt(np.mean((model[ch][mask] - data[mask]) ** 2)) / peak
            assert rms <= 0.05, (path.name, ch, rms)


def test_beyond_brush_file_is_reported_honestly() -> None:
    path = REFDATA / 'tir' / 'Sedan_Pac02Tire.tir'
    if not path.exists():
        pytest.skip(f'{path} absent')
    tyre = load_tir(path)
    fixed = {'unloaded_radius': tyre['UNLOADED_RADIUS'],
             'vertical_stiffness': tyre['VERTICAL_STIFFNESS'],
             'cpy_reference_load': tyre['FNOMIN'], 'mu_reference_load': tyre['FNOMIN']}
    result = fit_brush(samples_from_tir(tyre), fixed=fixed)
    assert result.error('fy', 'combined').rms_pct > 5.0  # the figure the docs report


def test_params_file_loads_and_gives_the_fitted_forces(tmp_path: Path) -> None:
    s = synthetic(TRUTH)
    csv = tmp_path / 'data.csv'
    rows = ['vx,slip,alpha,fz,fx,fy,mz']
    rows += [f'{s.vx[i]!r},{s.slip[i]!r},{s.alpha[i]!r},{s.fz[i]!r},{s.fx[i]!r},'
             f'{s.fy[i]!r},{s.mz[i]!r}' for i in range(len(s)) if s.mz is not None]
    csv.write_text('\n'.join(rows) + '\n')
    out = tmp_path / 'fitted.yaml'
    assert main(['fit', '--data', str(csv), '--out', str(out), '--fix',
                 'cpy_reference_load=4000', '--fix', 'mu_reference_load=4000']) == 0
    params = load_brush_params(out)
    for name in ('cpx', 'cpy0', 'mu_x0', 'mu_y0'):
        assert abs(getattr(params, name) / getattr(TRUTH, name) - 1.0) < 1e-6
    fitted = predict(params, s)
    np.testing.assert_allclose(fitted['fx'], s.fx, rtol=0, atol=1e-6 * np.abs(s.fx).max())
    text = out.read_text()
    assert text.count('ros__parameters:') == 1 and '    brush:\n' in text
    # tyre-ros replay --params takes it as it is: every brush key, the fitted values
    from tyre_ros.cli import build_parser
    from tyre_ros.tools.replay import overrides_from_args
    args = build_parser().parse_args(['replay', 'bag', '--out', str(tmp_path / 'o'),
                                      '--params', str(out)])
    assert overrides_from_args(args) == {f'brush.{k}': v for k, v in params.as_dict().items()}


def test_params_file_in_a_real_node(tmp_path: Path) -> None:
    pytest.importorskip('rclpy')
    from test_node_support import WHEELS, NodeProcess, Tester, inputs_for

    out = tmp_path / 'fitted.yaml'
    tir = REPO / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir'
    assert main(['fit', '--tir', str(tir), '--out', str(out), '--starts', '1']) == 0
    params = load_brush_params(out)
    assert params != BrushParams()
    ns = '/test_fit_node'
    proc = NodeProcess(tmp_path, ns, params_file=out)
    tester = Tester('fit_tester')
    try:
        tester.publishers(ns, WHEELS)
        tester.listen(ns, WHEELS)
        tester.wait_discovery()
        tester.warm_up(WHEELS)
        counts = {w: len(tester.wrenches[w]) for w in WHEELS}
        sent = {w: inputs_for(3, i) for i, w in enumerate(WHEELS)}
        for w in WHEELS:
            tester.send(w, sent[w])
        assert tester.spin_until(
            lambda: all(len(tester.wrenches[w]) > counts[w] for w in WHEELS)), proc.stderr()
        for w in WHEELS:
            v = sent[w]
            r = evaluate_brush(params, vx=v['speed'], slip=v['slip'], alpha=v['alpha'],
                               fz=v['fz'])
            f = tester.wrenches[w][-1].wrench.force
            assert (f.x, f.y) == (float(r.fx), float(r.fy))
    finally:
        tester.close()
        rc = proc.stop()
    assert rc == 0, proc.stderr()
    assert 'Traceback' not in proc.stderr()


def test_carpet_braking_gives_more_side_force_than_driving() -> None:
    # the paper's Figs 7-8: at the same |Fx| and a small slip angle, |Fy| is larger when
    # braking than when driving (the 1/(1 + kappa) in the slip of the brush model)
    params = TRUTH
    tir = REPO / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir'
    if tir.exists():
        s = samples_from_tir(load_tir(tir))
        params = fit_brush(s, fixed={'unloaded_radius': 0.3135,
                                     'vertical_stiffness': 2.0e5}, starts=1).params
    c = carpet(brush_model(params), 4000.0, 16.7, alphas_deg=(1.0, 2.0, 3.0))
    for i in range(c.alphas.size):
        peak = min(np.max(c.fx_by_alpha[i]), -np.min(c.fx_by_alpha[i]))
        for level in (0.3, 0.5, 0.7, 0.9):
            fx_abs = level * peak
            brake = fy_at_fx(c.fx_by_alpha[i], c.fy_by_alpha[i], fx_abs, braking=True)
            drive = fy_at_fx(c.fx_by_alpha[i], c.fy_by_alpha[i], fx_abs, braking=False)
            assert brake > drive > 0.0, (np.degrees(c.alphas[i]), level, brake, drive)
    # and the carpet arrays are the model's
    r = evaluate_brush(params, vx=16.7, slip=c.kappa, alpha=c.alphas[1], fz=4000.0)
    np.testing.assert_array_equal(c.fx_by_alpha[1], r.fx)
    np.testing.assert_array_equal(c.fy_by_alpha[1], r.fy)


# -- bad input: one-line errors, exit 2 ----------------------------------------------------

def _run_bad(args: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.count('\n') == 0, err
    assert err.startswith('tyre-ros fit: error: ')
    return err


def test_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = str(tmp_path / 'p.yaml')
    empty = tmp_path / 'empty.csv'
    empty.write_text('')
    assert 'empty CSV' in _run_bad(['fit', '--data', str(empty), '--out', out], capsys)
    header_only = tmp_path / 'header.csv'
    header_only.write_text('vx,slip,alpha,fz,fx,fy\n')
    assert 'no data rows' in _run_bad(['fit', '--data', str(header_only), '--out', out],
                                      capsys)
    missing = tmp_path / 'missing.csv'
    missing.write_text('vx,slip,alpha,fz,fx\n10,0.1,0,4000,100\n')
    assert 'missing column(s) fy' in _run_bad(['fit', '--data', str(missing), '--out', out],
                                              capsys)
    invalid = tmp_path / 'invalid.csv'
    invalid.write_text('vx,slip,alpha,fz,fx,fy\n10,abc,0,4000,1,1\n10,0.1,0,-5,1,1\n'
                       '10,0.1,nan,4000,1,1\n')
    err = _run_bad(['fit', '--data', str(invalid), '--out', out], capsys)
    assert 'no valid row' in err and 'fz outside' in err and 'not a number' in err
    tir = tmp_path / 'bare.tir'
    tir.write_text('[MODEL]\nFITTYP = 61\n[DIMENSION]\nUNLOADED_RADIUS = 0.3\n'
                   '[VERTICAL]\nFNOMIN = 4000\n')
    err = _run_bad(['fit', '--tir', str(tir), '--out', out], capsys)
    assert 'LONGITUDINAL_COEFFICIENTS' in err
    good = REPO / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir'
    err = _run_bad(['fit', '--tir', str(good), '--out', out, '--fix', 'cpx0=1e6'], capsys)
    assert "did you mean 'cpx'" in err
    err = _run_bad(['fit', '--tir', str(good), '--out', out, '--free', 'mu_x,cpx'], capsys)
    assert "did you mean 'mu_x0'" in err
    err = _run_bad(['fit', '--tir', str(good), '--out', out, '--fix', 'cpx=-1'], capsys)
    assert 'outside the allowed range' in err
    assert not Path(out).exists()


def test_bad_rows_are_counted_and_skipped(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    s = synthetic(TRUTH)
    lines = ['vx,slip,alpha,fz,fx,fy,camber,weight']
    lines += [f'{s.vx[i]!r},{s.slip[i]!r},{s.alpha[i]!r},{s.fz[i]!r},{s.fx[i]!r},'
              f'{s.fy[i]!r},0,1' for i in range(len(s))]
    lines += ['10,x,0,4000,1,1,0,1', '10,0.1,0,4000,1,inf,0,1', '10,-2,0,4000,1,1,0,1']
    src = tmp_path / 'd.csv'
    src.write_text('\n'.join(lines) + '\n')
    out = tmp_path / 'p.yaml'
    assert main(['fit', '--data', str(src), '--out', str(out), '--starts', '1', '--fix',
                 'cpy_reference_load=4000', '--fix', 'mu_reference_load=4000']) == 0
    printed = capsys.readouterr().out
    assert f'{len(s)} samples' in printed
    assert '1 row(s) skipped: column slip: not a number' in printed
    assert '1 row(s) skipped: column fy: not finite' in printed
    assert '1 row(s) skipped: slip outside' in printed
    assert abs(load_brush_params(out).cpx / TRUTH.cpx - 1.0) < 1e-6


def test_cli_names_the_unidentifiable(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                      ) -> None:
    tir = REPO / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir'
    out = tmp_path / 'p.yaml'
    assert main(['fit', '--tir', str(tir), '--out', str(out), '--starts', '1', '--free',
                 'cpx,cpy0,mu_x0,mu_y0,cpy_reference_load,carcass_stiffness_y']) == 0
    printed = capsys.readouterr().out
    table = printed.split('not identifiable from these data:', 1)[1]
    assert 'carcass_stiffness_y: no effect on the fitted forces' in table
    assert 'cpy_reference_load: only a combination with cpy0 is determined' in table
    params = load_brush_params(out)
    tyre = load_tir(tir)
    # not free, so fixed at the file's values / the start
    assert params.mu_reference_load == tyre['FNOMIN']
    assert params.mu_speed_decay == BrushParams().mu_speed_decay


def test_zero_weight_rows_do_not_count() -> None:
    s = synthetic(TRUTH)
    fy = s.fy.copy()
    fy[::7] *= 1.5  # wrong rows, weighted out
    weight = np.ones(len(s))
    weight[::7] = 0.0
    result = fit_brush(dataclasses.replace(s, fy=fy, weight=weight), start=AWAY, starts=1)
    for name in result.free:
        assert abs(getattr(result.params, name) / getattr(TRUTH, name) - 1.0) < 1e-6, name


def test_api_errors_name_the_problem() -> None:
    s = synthetic(TRUTH)
    with pytest.raises(ValueError, match="loss 'huber' is not one of linear, soft_l1"):
        fit_brush(s, loss='huber')
    with pytest.raises(ValueError, match='starts must be at least 1'):
        fit_brush(s, starts=0)
    with pytest.raises(ValueError, match="did you mean 'mu_y0'"):
        fit_brush(s, free=('mu_y',))
    with pytest.raises(ValueError, match='nothing to fit'):
        fit_brush(s, fixed={'cpx': 5e6}, free=())
    with pytest.raises(ValueError, match='cpx: both fixed and free'):
        fit_brush(s, fixed={'cpx': 5e6}, free=('cpx',))
