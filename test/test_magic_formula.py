"""The Magic Formula evaluator: MFeval reference, closed forms, edge cases, back ends."""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tyre_ros.core.conventions import Status
from tyre_ros.core.errors import TyreModelError
from tyre_ros.core.magic_formula import (
    OUTPUT_FIELDS,
    PATCH_FIELDS,
    SCALAR_PATH_MAX,
    MFResult,
    evaluate_mf,
)
from tyre_ros.core.tir import TirTyre, load_tir, parse_tir

REPO = Path(__file__).resolve().parents[1]
REFDATA = REPO.parent / 'shared' / 'refdata'
MFEVAL_DIR = REFDATA / 'mfeval'
MFEVAL_TIR = MFEVAL_DIR / 'MagicFormula61_Parameters.tir'
MFEVAL_CSV = MFEVAL_DIR / 'mf61_mfeval_reference.csv'
TIR_DIR = REFDATA / 'tir'
CONFIG_TIR = REPO / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir'

#: reference column -> MFResult field
REF_COLUMNS = {
    'Fx': 'fx', 'Fy': 'fy', 'Mx': 'mx', 'My': 'my', 'Mz': 'mz', 'Kxk': 'kxk', 'Kya': 'kya',
    'mux': 'mu_x', 'muy': 'mu_y', 't': 'trail', 'Mzr': 'mzr', 'sigmax': 'sigma_x',
    'sigmay': 'sigma_y', 'Re': 'effective_radius', 'omega': 'omega',
    'two_a': 'contact_length',
}
#: tolerance relative to the per-set peak magnitude. Fx, Fy, My 1e-6 and Mz, Mx, t 1e-5
#: are the brief's; the rest are tighter than the brief asks because we reach ~1e-13.
TOLERANCE = {'Fx': 1e-6, 'Fy': 1e-6, 'My': 1e-6, 'Mz': 1e-5, 'Mx': 1e-5, 't': 1e-5}
OTHER_TOLERANCE = 1e-9


def _need(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f'reference data not available: {path}')
    return path


def _reference() -> tuple[np.ndarray, dict[str, np.ndarray]]:
    with _need(MFEVAL_CSV).open(newline='') as handle:
        rows = [row for row in csv.reader(handle) if row and not row[0].startswith('#')]
    header, body = rows[0], rows[1:]
    sets = np.array([row[0] for row in body])
    data = {name: np.array([float(row[i]) for row in body])
            for i, name in enumerate(header) if i > 0}
    return sets, data


def _evaluate_reference(tyre: TirTyre, data: dict[str, np.ndarray]) -> MFResult:
    # MFeval useMode 221: no limit checks and no low-speed reduction ('flag' does not clip)
    return evaluate_mf(tyre, vx=data['vx'], slip=data['kappa'], alpha=data['alpha'],
                       fz=data['fz'], camber=data['gamma'], pressure=data['pressure'],
                       low_speed=False, range_mode='flag')


def _errors(result: MFResult, sets: np.ndarray,
            data: dict[str, np.ndarray]) -> dict[str, float]:
    errors = {}
    for ref, name in REF_COLUMNS.items():
        got, want = getattr(result, name), data[ref]
        worst = 0.0
        for label in np.unique(sets):
            sel = sets == label
            peak = float(np.max(np.abs(want[sel])))
            worst = max(worst, float(np.max(np.abs(got[sel] - want[sel]))) / peak)
        errors[ref] = worst
    return errors


@pytest.fixture(scope='module')
def mfeval_tyre() -> TirTyre:
    return load_tir(_need(MFEVAL_TIR))


@pytest.fixture(scope='module')
def book_tyre() -> TirTyre:
    return load_tir(CONFIG_TIR)


# -- MFeval reference ---------------------------------------------------------------------------

def test_reference_table_has_118_rows() -> None:
    sets, data = _reference()
    assert len(sets) == 118
    assert {str(s) for s in sets} == {'random', 'kappa_sweep', 'alpha_sweep'}


def test_matches_mfeval_reference(mfeval_tyre: TirTyre) -> None:
    sets, data = _reference()
    result = _evaluate_reference(mfeval_tyre, data)
    errors = _errors(result, sets, data)
    for ref, error in errors.items():
        assert error <= TOLERANCE.get(ref, OTHER_TOLERANCE), (ref, error)
    assert np.all(np.isin(result.status, (Status.OK, Status.OUT_OF_RANGE)))


def test_reference_comparison_can_fail(mfeval_tyre: TirTyre) -> None:
    """A 0.1 % change of one coefficient per group must break the comparison."""
    sets, data = _reference()
    text = _need(MFEVAL_TIR).read_text()
    for key, column in (('PDX1', 'Fx'), ('PKY1', 'Fy'), ('QSY1', 'My'), ('QDZ1', 'Mz'),
                        ('QSX3', 'Mx'), ('QBZ1', 't')):
        line = next(ln for ln in text.splitlines() if ln.startswith(key + ' '))
        value = mfeval_tyre[key]
        changed = text.replace(line, f'{key} = {value * 1.001!r}')
        result = _evaluate_reference(parse_tir(changed), data)
        assert _errors(result, sets, data)[column] > TOLERANCE[column], key


def test_mf62_file_gives_the_same_forces_as_mf61(mfeval_tyre: TirTyre) -> None:
    mf62 = load_tir(_need(TIR_DIR / 'MagicFormula62_Parameters.tir'))
    sets, data = _reference()
    a, b = _evaluate_reference(mfeval_tyre, data), _evaluate_reference(mf62, data)
    np.testing.assert_allclose(b.fx, a.fx, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(b.fy, a.fy, rtol=1e-12, atol=1e-9)


# -- closed forms ---------------------------------------------------------------------------------

def _kxk_formula(t: TirTyre, fz: float) -> float:
    fz0 = t['FNOMIN'] * t['LFZO']
    dfz = (fz - fz0) / fz0
    return fz * (t['PKX1'] + t['PKX2'] * dfz) * math.exp(t['PKX3'] * dfz) * t['LKX']


def _kya_formula(t: TirTyre, fz: float) -> float:
    fz0 = t['FNOMIN'] * t['LFZO']
    return t['PKY1'] * fz0 * math.sin(t['PKY4'] * math.atan(fz / (fz0 * t['PKY2']))) * t['LKY']


@pytest.mark.parametrize('fz', [2000.0, 4000.0, 7000.0])
@pytest.mark.parametrize(('inp', 'force', 'stiffness', 'formula'), [
    ('slip', 'fx', 'kxk', _kxk_formula),     # slip stiffness: dFx/dkappa at kappa = 0
    ('alpha', 'fy', 'kya', _kya_formula),    # cornering stiffness: dFy/dalpha at 0 (< 0)
])
def test_stiffness_is_the_slope_at_zero(book_tyre: TirTyre, fz: float, inp: str, force: str,
                                        stiffness: str,
                                        formula: Callable[[TirTyre, float], float]) -> None:
    h = 1e-6
    r = evaluate_mf(book_tyre, vx=20.0, fz=fz, **{inp: np.array([-h, 0.0, h])})
    values = getattr(r, force)
    slope = (values[2] - values[0]) / (2 * h)
    assert slope == pytest.approx(formula(book_tyre, fz), rel=1e-6)
    assert getattr(r, stiffness)[1] == pytest.approx(formula(book_tyre, fz), rel=1e-12)
    if inp == 'alpha':
        assert r.kya[1] < 0.0


def test_slopes_with_shifts_at_the_shifted_origin(mfeval_tyre: TirTyre) -> None:
    """With PHX/PHY shifts the slope BCD = Kxk sits at kappa = -SHx (alpha* = -SHy)."""
    t = mfeval_tyre
    fz, h = 5000.0, 1e-7
    fz0 = t['FNOMIN'] * t['LFZO']
    dfz = (fz - fz0) / fz0
    shx = (t['PHX1'] + t['PHX2'] * dfz) * t['LHX']
    k = -shx + np.array([-h, h])
    r = evaluate_mf(t, vx=t['LONGVL'], slip=k, fz=fz, pressure=t['NOMPRES'], low_speed=False)
    assert (r.fx[1] - r.fx[0]) / (2 * h) == pytest.approx(r.kxk[0], rel=1e-6)
    shy = (t['PHY1'] + t['PHY2'] * dfz) * t['LHY']
    a = np.arctan(-shy + np.array([-h, h]))
    r = evaluate_mf(t, vx=t['LONGVL'], alpha=a, fz=fz, pressure=t['NOMPRES'], low_speed=False)
    assert (r.fy[1] - r.fy[0]) / (np.tan(a[1]) - np.tan(a[0])) == pytest.approx(r.kya[0],
                                                                                 rel=1e-6)


@pytest.mark.parametrize('fz', [2500.0, 4000.0, 6000.0])
def test_pure_slip_peaks_equal_d(book_tyre: TirTyre, fz: float) -> None:
    t = book_tyre
    fz0 = t['FNOMIN']
    dfz = (fz - fz0) / fz0
    slip = np.linspace(-0.6, 0.6, 24001)
    r = evaluate_mf(t, vx=20.0, slip=slip, fz=fz)
    dx = (t['PDX1'] + t['PDX2'] * dfz) * fz
    assert np.max(np.abs(r.fx)) == pytest.approx(dx, rel=1e-6)
    assert r.mu_x[0] * fz == pytest.approx(dx, rel=1e-12)
    alpha = np.linspace(-0.8, 0.8, 24001)
    r = evaluate_mf(t, vx=20.0, alpha=alpha, fz=fz)
    dy = (t['PDY1'] + t['PDY2'] * dfz) * fz
    assert np.max(np.abs(r.fy)) == pytest.approx(dy, rel=1e-6)
    assert r.mu_y[0] * fz == pytest.approx(dy, rel=1e-12)


def _all_tyres() -> list[TirTyre]:
    files = sorted(TIR_DIR.glob('*.tir')) + sorted(MFEVAL_DIR.glob('*.tir')) + [CONFIG_TIR]
    return [load_tir(p) for p in files]


@pytest.mark.parametrize('tyre', _all_tyres(), ids=lambda t: Path(t.source).name)
def test_small_positive_alpha_gives_negative_fy_and_positive_mz(tyre: TirTyre) -> None:
    r = evaluate_mf(tyre, vx=tyre['LONGVL'], alpha=np.radians([1.0, 2.0, 3.0]),
                    fz=tyre['FNOMIN'])
    assert np.all(r.fy < 0.0)
    assert np.all(r.mz > 0.0)
    assert np.all(r.trail > 0.0)
    r = evaluate_mf(tyre, vx=tyre['LONGVL'], slip=np.array([0.05, -0.05]), fz=tyre['FNOMIN'])
    assert r.fx[0] > 0.0 > r.fx[1]


@pytest.mark.parametrize('tyre', _all_tyres(), ids=lambda t: Path(t.source).name)
@pytest.mark.parametrize('low_speed', [True, False])
@pytest.mark.parametrize('range_mode', ['flag', 'clip'])
def test_every_file_is_finite_over_a_grid(tyre: TirTyre, low_speed: bool,
                                          range_mode: str) -> None:
    vx, slip, alpha, fz, camber = np.meshgrid(
        [-30.0, -1.0, -0.3, 0.0, 0.3, 1.0, 5.0, 40.0], np.linspace(-1.0, 1.5, 7),
        np.linspace(-1.4, 1.4, 7), tyre['FNOMIN'] * np.array([0.0, 0.05, 0.5, 1.0, 2.0]),
        [-0.1, 0.0, 0.1], indexing='ij')
    r = evaluate_mf(tyre, vx=vx, slip=slip, alpha=alpha, fz=fz, camber=camber,
                    low_speed=low_speed, range_mode=range_mode)
    for name in OUTPUT_FIELDS:
        value = getattr(r, name)
        if name in ('sigma_x', 'sigma_y') and not (
                tyre.given('LONGITUDINAL_STIFFNESS') or tyre.given('PTX1')):
            continue  # the file has no relaxation data: documented NaN
        assert np.all(np.isfinite(value)), (name, np.argwhere(~np.isfinite(value))[:3])
    assert np.all(np.isin(r.status, (Status.OK, Status.OUT_OF_RANGE,
                                     Status.SPEED_BELOW_MODEL)))


def test_own_config_tyre_is_plausible(book_tyre: TirTyre) -> None:
    fz = 4000.0
    r = evaluate_mf(book_tyre, vx=25.0, slip=np.linspace(-1, 1, 2001), fz=fz)
    peak_mu = float(np.max(np.abs(r.fx))) / fz
    assert 0.8 < peak_mu < 1.3
    r = evaluate_mf(book_tyre, vx=25.0, alpha=0.0, fz=fz)
    assert r.kya < 0.0 < r.kxk
    assert 0.2 < float(r.kxk) / fz / 10 < 5.0  # 16 Fz: typical car tyre
    assert 0.9 * book_tyre['UNLOADED_RADIUS'] < r.effective_radius < book_tyre[
        'UNLOADED_RADIUS']
    assert 0.05 < r.contact_length < 0.3
    assert r.my < 0.0  # rolling resistance opposes forward rolling
    assert 0.1 < r.sigma_x < 1.0 and 0.1 < r.sigma_y < 1.0


# -- pressure and camber ----------------------------------------------------------------

def test_pressure_effect_on_stiffness(mfeval_tyre: TirTyre) -> None:
    t = mfeval_tyre
    p0 = t['NOMPRES']
    r = evaluate_mf(t, vx=16.6, fz=t['FNOMIN'], pressure=np.array([p0, 1.2 * p0]),
                    low_speed=False)
    dpi = 0.2
    ratio = 1.0 + t['PPX1'] * dpi + t['PPX2'] * dpi ** 2
    assert r.kxk[1] / r.kxk[0] == pytest.approx(ratio, rel=1e-12)
    # default pressure is INFLPRES
    r0 = evaluate_mf(t, vx=16.6, fz=t['FNOMIN'], low_speed=False)
    assert r0.kxk == pytest.approx(r.kxk[0], rel=1e-14)


def test_camber_changes_lateral_force(mfeval_tyre: TirTyre) -> None:
    r = evaluate_mf(mfeval_tyre, vx=16.6, fz=6000.0, camber=np.array([-0.05, 0.0, 0.05]))
    assert r.fy[0] != r.fy[1] != r.fy[2]
    assert np.all(np.isfinite(r.mx))


# -- low speed, reverse ---------------------------------------------------------------------------

@pytest.mark.parametrize('tyre', _all_tyres(), ids=lambda t: Path(t.source).name)
def test_speed_sweep_through_zero_is_finite_and_continuous(tyre: TirTyre) -> None:
    vx = np.linspace(-3.0, 3.0, 6001)  # includes 0 and +-VXLOW
    fz = tyre['FNOMIN']
    for slip, alpha in ((0.1, 0.0), (0.0, 0.1), (0.05, 0.05), (-0.3, -0.2)):
        r = evaluate_mf(tyre, vx=vx, slip=slip, alpha=alpha, fz=fz, low_speed=True)
        assert np.all(r.status == Status.OK)
        for name in ('fx', 'fy', 'mz', 'mx', 'my', 'trail', 'mzr', 'effective_radius'):
            value = getattr(r, name)
            assert np.all(np.isfinite(value)), name
            scale = fz * (tyre['UNLOADED_RADIUS'] if name.startswith('m') else 1.0)
            if name in ('trail', 'effective_radius'):
                scale = tyre['UNLOADED_RADIUS']
            assert np.max(np.abs(np.diff(value))) < 0.01 * scale, name
        i0 = int(np.argmin(np.abs(vx)))
        assert vx[i0] == 0.0
        assert r.fx[i0] == 0.0 and r.my[i0] == 0.0
        assert abs(r.fy[i0]) < 1e-9 * fz and abs(r.mz[i0]) < 1e-9 * fz


def test_without_reduction_low_speed_is_flagged_but_finite(book_tyre: TirTyre) -> None:
    r = evaluate_mf(book_tyre, vx=np.array([0.0, 0.5, 2.0]), slip=0.1, fz=4000.0,
                    low_speed=False)
    assert list(r.status) == [Status.SPEED_BELOW_MODEL] * 2 + [Status.OK]
    assert list(r.out_of_range) == [True, True, False]
    assert np.all(np.isfinite(r.fx))


def test_reverse_driving_signs(book_tyre: TirTyre) -> None:
    kw = dict(slip=np.array([0.1, -0.1, 0.0]), alpha=np.array([0.0, 0.0, 0.05]), fz=4000.0)
    fwd = evaluate_mf(book_tyre, vx=10.0, **kw)  # type: ignore[arg-type]
    rev = evaluate_mf(book_tyre, vx=-10.0, **kw)  # type: ignore[arg-type]
    # symmetric tyre: Fx follows the direction of travel, Fy the sign of alpha
    np.testing.assert_allclose(rev.fx, -fwd.fx, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(rev.fy, fwd.fy, rtol=1e-12, atol=1e-9)
    assert rev.fy[2] < 0.0
    assert fwd.my[2] < 0.0 < rev.my[2]


# -- invalid inputs, airborne, ranges ----------------------------------------------------

@pytest.mark.parametrize('n', [4, 40])  # the scalar path and the numpy path
def test_bad_samples_give_nan_and_their_status_only(book_tyre: TirTyre, n: int) -> None:
    rng = np.random.default_rng(3)
    vx = rng.uniform(5, 30, n)
    slip = rng.uniform(-0.2, 0.2, n)
    alpha = rng.uniform(-0.2, 0.2, n)
    fz = rng.uniform(2000, 6000, n)
    pressure = np.full(n, 2.2e5)
    good = evaluate_mf(book_tyre, vx=vx, slip=slip, alpha=alpha, fz=fz, pressure=pressure)
    vx[0], slip[1], alpha[2], fz[3] = np.nan, -1.5, math.pi / 2, np.inf
    expected = [Status.NAN_INPUT, Status.SLIP_BELOW_LOCKED, Status.ALPHA_OUT_OF_RANGE,
                Status.INF_INPUT]
    if n > 4:
        pressure[4] = -1.0
        fz[5] = 0.0
        fz[6] = -50.0
        expected.append(Status.OUT_OF_RANGE)
    r = evaluate_mf(book_tyre, vx=vx, slip=slip, alpha=alpha, fz=fz, pressure=pressure)
    bad = len(expected)
    assert list(r.status[:bad]) == expected
    for name in OUTPUT_FIELDS:
        assert np.all(np.isnan(getattr(r, name)[:bad])), name
    rest = slice(7 if n > 4 else 4, n)
    for name in OUTPUT_FIELDS:
        np.testing.assert_array_equal(getattr(r, name)[rest], getattr(good, name)[rest])
    if n > 4:
        for i in (5, 6):  # airborne: zero forces and moments, status OK
            assert r.status[i] == Status.OK
            for name in ('fx', 'fy', 'mz', 'mx', 'my', 'kxk', 'kya', 'mu_x', 'mu_y'):
                assert getattr(r, name)[i] == 0.0, name


@pytest.mark.parametrize('fz', [0.0, 50.0, 4000.0, 20000.0])
@pytest.mark.parametrize('range_mode', ['flag', 'clip'])
@pytest.mark.parametrize('low_speed', [True, False])
def test_uniform_load_in_a_large_batch(book_tyre: TirTyre, fz: float, range_mode: str,
                                       low_speed: bool) -> None:
    vx = np.linspace(-2.0, 30.0, 50)
    big = evaluate_mf(book_tyre, vx=vx, slip=0.05, alpha=0.03, fz=fz, range_mode=range_mode,
                      low_speed=low_speed)
    for i in (0, 10, 49):
        one = evaluate_mf(book_tyre, vx=float(vx[i]), slip=0.05, alpha=0.03, fz=fz,
                          range_mode=range_mode, low_speed=low_speed)
        for name in OUTPUT_FIELDS:
            np.testing.assert_allclose(getattr(big, name)[i], getattr(one, name), rtol=1e-11,
                                       atol=1e-9, err_msg=name)
        assert big.status[i] == one.status and big.out_of_range[i] == one.out_of_range
        assert big.clipped[i] == one.clipped
    assert big.status.dtype == np.uint8 and big.out_of_range.dtype == np.bool_
    assert (big.fx == 0.0).all() == (fz == 0.0)


def test_airborne_scalar(book_tyre: TirTyre) -> None:
    r = evaluate_mf(book_tyre, vx=10.0, slip=0.1, alpha=0.1, fz=0.0)
    assert r.status == Status.OK
    assert r.fx == 0.0 and r.fy == 0.0 and r.mz == 0.0 and r.my == 0.0 and r.mx == 0.0


def test_range_flag_and_clip() -> None:
    tyre = load_tir(_need(TIR_DIR / 'ExternData_sample_MF61_205_60R15.tir'))
    alpha = np.array([0.1, 0.7])  # ALPMAX = 0.5
    flag = evaluate_mf(tyre, vx=20.0, alpha=alpha, fz=4000.0, range_mode='flag')
    assert list(flag.status) == [Status.OK, Status.OUT_OF_RANGE]
    assert list(flag.out_of_range) == [False, True] and not flag.clipped.any()
    as_given = evaluate_mf(tyre, vx=20.0, alpha=0.7, fz=4000.0)
    assert flag.fy[1] == as_given.fy
    clip = evaluate_mf(tyre, vx=20.0, alpha=alpha, fz=4000.0, range_mode='clip')
    assert list(clip.status) == [Status.OK, Status.OUT_OF_RANGE]
    assert list(clip.clipped) == [False, True]
    at_limit = evaluate_mf(tyre, vx=20.0, alpha=0.5, fz=4000.0)
    assert clip.fy[1] == pytest.approx(float(at_limit.fy), rel=1e-14)
    assert clip.fy[0] == flag.fy[0]
    # fz above FZMAX is clipped to FZMAX; below FZMIN only flagged
    fz = evaluate_mf(tyre, vx=20.0, alpha=0.1, fz=np.array([50.0, 20000.0]), range_mode='clip')
    assert list(fz.clipped) == [True, True]
    top = evaluate_mf(tyre, vx=20.0, alpha=0.1, fz=10000.0)
    assert fz.fy[1] == pytest.approx(float(top.fy), rel=1e-14)
    with pytest.raises(TyreModelError, match='range_mode'):
        evaluate_mf(tyre, vx=20.0, fz=4000.0, range_mode='ignore')


def test_files_without_nompres_ignore_pressure() -> None:
    tyre = load_tir(_need(TIR_DIR / 'Sedan_Pac02Tire.tir'))
    a = evaluate_mf(tyre, vx=20.0, alpha=0.05, fz=4000.0)
    b = evaluate_mf(tyre, vx=20.0, alpha=0.05, fz=4000.0, pressure=3e5)
    assert a.status == b.status == Status.OK and a.fy == b.fy


# -- back ends, shapes, result ------------------------------------------------------------------

_FINITE: dict[str, Any] = dict(allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-40, 40, **_FINITE), st.floats(-1.2, 1.5, **_FINITE),
                          st.floats(-1.6, 1.6, **_FINITE), st.floats(-100, 12000, **_FINITE),
                          st.floats(-0.2, 0.2, **_FINITE), st.floats(1e5, 4e5, **_FINITE)),
                min_size=1, max_size=SCALAR_PATH_MAX),
       st.booleans(), st.sampled_from(['flag', 'clip']), st.integers(0, 1))
def test_scalar_path_agrees_with_numpy_path(
        rows: list[tuple[float, ...]], low_speed: bool, range_mode: str, which: int) -> None:
    tyre = _TYRES[which]
    cols = [np.array(c) for c in zip(*rows, strict=True)]
    small = evaluate_mf(tyre, *cols, low_speed=low_speed, range_mode=range_mode)
    padded = [np.concatenate([c, np.repeat(c[:1], SCALAR_PATH_MAX + 1)]) for c in cols]
    big = evaluate_mf(tyre, *padded, low_speed=low_speed, range_mode=range_mode)
    n = len(rows)
    for name in OUTPUT_FIELDS:
        np.testing.assert_allclose(getattr(small, name), getattr(big, name)[:n], rtol=1e-11,
                                   atol=1e-9, equal_nan=True, err_msg=name)
    np.testing.assert_array_equal(small.status, big.status[:n])
    np.testing.assert_array_equal(small.out_of_range, big.out_of_range[:n])
    np.testing.assert_array_equal(small.clipped, big.clipped[:n])


_TYRES = [load_tir(MFEVAL_TIR) if MFEVAL_TIR.exists() else load_tir(CONFIG_TIR),
          load_tir(CONFIG_TIR)]


@pytest.mark.parametrize('path', [CONFIG_TIR, TIR_DIR / 'Sedan_Pac02Tire.tir'],
                         ids=lambda p: p.name)
def test_skipping_zero_coefficient_terms_changes_nothing(path: Path) -> None:
    """Terms whose coefficients are all zero are skipped; a tiny non-zero value (1e-300)
    forces the full expressions and must give the same numbers."""
    text = _need(path).read_text()
    folded = parse_tir(text, source='folded')
    zero = [k for k in ('PHX1', 'PVX1', 'PEX1', 'PHY1', 'PVY1', 'PEY1', 'RCX1', 'RCY1',
                        'RVY1', 'RVY5', 'RVY6', 'QEZ1', 'SSZ1') if folded[k] == 0.0]
    assert len(zero) >= 5
    extra = '\n'.join(f'{k} = 1e-300' for k in zero)
    full = parse_tir(text + '\n[EXTRA]\n' + extra + '\n', source='full')
    rng = np.random.default_rng(5)
    n = 200
    kw = dict(vx=rng.uniform(-30, 30, n), slip=rng.uniform(-0.9, 0.9, n),
              alpha=rng.uniform(-0.5, 0.5, n), fz=rng.uniform(0, 9000, n),
              camber=rng.uniform(-0.1, 0.1, n))
    for size in (n, 4):
        part: dict[str, Any] = {k: v[:size] for k, v in kw.items()}
        a, b = evaluate_mf(folded, **part), evaluate_mf(full, **part)
        for name in OUTPUT_FIELDS:
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12,
                                       atol=1e-9, equal_nan=True, err_msg=name)


def test_scalars_and_broadcasting(book_tyre: TirTyre) -> None:
    r = evaluate_mf(book_tyre, vx=20.0, slip=0.05, alpha=0.02, fz=4000.0)
    assert isinstance(r, MFResult)
    assert r.fx.shape == () and r.status.shape == () and r.status.dtype == np.uint8
    grid = evaluate_mf(book_tyre, vx=20.0, slip=np.linspace(-0.1, 0.1, 3)[:, None],
                       alpha=np.linspace(-0.1, 0.1, 4)[None, :], fz=4000.0)
    assert grid.fx.shape == (3, 4) and grid.status.shape == (3, 4)
    single = evaluate_mf(book_tyre, vx=20.0, slip=0.1, alpha=0.1, fz=4000.0)
    assert grid.fx[2, 3] == pytest.approx(float(single.fx), rel=1e-12)
    with pytest.raises(TyreModelError, match='broadcast'):
        evaluate_mf(book_tyre, vx=np.ones(3), slip=np.ones(4), fz=4000.0)


def test_result_columns(book_tyre: TirTyre) -> None:
    r = evaluate_mf(book_tyre, vx=20.0, slip=np.array([0.0, 0.1]), fz=4000.0)
    cols = r.columns()
    assert list(cols)[:len(OUTPUT_FIELDS)] == list(OUTPUT_FIELDS)
    assert {'status', 'out_of_range', 'clipped'} <= set(cols)
    assert all(c.dtype == np.float64 and c.shape == (2,) for c in cols.values())
    assert list(r.patch_columns()) == list(PATCH_FIELDS)
    assert set(PATCH_FIELDS) == {'contact_length', 'trail', 'mu_x', 'mu_y', 'kxk', 'kya',
                                 'sigma_x', 'sigma_y'}
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.fx = r.fy  # type: ignore[misc]


def test_scalar_path_is_batch_invariant_for_exact_replay() -> None:
    """What the node computes one sample at a time, a replay gets in one call."""
    from tyre_ros.core import load_tir as _load
    tyre = _load(Path(__file__).resolve().parents[1] / 'config' / 'tyres'
                 / 'pacejka2012_205_60R15.tir')
    rng = np.random.default_rng(5)
    n = 50
    inputs = {'vx': rng.uniform(1, 40, n), 'slip': rng.uniform(-0.5, 0.5, n),
              'alpha': rng.uniform(-0.2, 0.2, n), 'fz': rng.uniform(1000, 7000, n)}
    whole = evaluate_mf(tyre, **inputs, path='scalar')
    for i in range(n):
        one = evaluate_mf(tyre, **{k: v[i:i + 1] for k, v in inputs.items()})
        for name in ('fx', 'fy', 'mz', 'mx', 'my'):
            assert getattr(one, name)[0] == getattr(whole, name)[i], name
    vector = evaluate_mf(tyre, **inputs, path='vector')
    np.testing.assert_allclose(vector.fx, whole.fx, rtol=1e-10, atol=1e-8)


def test_clip_mode_leaves_airborne_samples_alone_on_both_paths() -> None:
    """Found by the property test above: in 'clip' mode the numpy path clipped the slip of
    an airborne sample (changing omega and Re) when another sample was out of range."""
    tyre = _TYRES[0]
    rows = [(0.0, 0.0, 0.0, 1.0, 0.0, 1e5)] * 8 + [(1.0, 1.5, 0.0, 0.0, 0.0, 1e5)]
    cols = [np.array(c) for c in zip(*rows, strict=True)]
    scalar = evaluate_mf(tyre, *cols, range_mode='clip', path='scalar')
    vector = evaluate_mf(tyre, *cols, range_mode='clip', path='vector')
    for name in OUTPUT_FIELDS:
        np.testing.assert_allclose(getattr(scalar, name), getattr(vector, name), rtol=1e-11,
                                   atol=1e-9, equal_nan=True, err_msg=name)
    assert not vector.clipped[-1] and scalar.status[-1] == vector.status[-1]


def test_small_call_fast_input_path_equals_the_general_one() -> None:
    """Floats, 1-D float64 arrays and lists of floats take a shortcut past broadcasting;
    tuples and np.float64 scalars take the general path: the values must be identical."""
    tyre = load_tir(CONFIG_TIR)
    rng = np.random.default_rng(11)
    for n in (1, 4, SCALAR_PATH_MAX):
        cols = [rng.uniform(-30, 30, n), rng.uniform(-0.5, 0.5, n), rng.uniform(-0.3, 0.3, n),
                rng.uniform(-100, 9000, n), rng.uniform(-0.1, 0.1, n)]
        cols[0][0] = -0.0
        vx, slip, alpha, fz = cols[:4]
        for camber in (0.0, 0.02, cols[4]):
            listed: Any = camber.tolist() if isinstance(camber, np.ndarray) else camber
            fast = [evaluate_mf(tyre, vx, slip, alpha, fz, camber),
                    evaluate_mf(tyre, vx.tolist(), slip.tolist(), alpha.tolist(), fz.tolist(),
                                listed)]
            general = evaluate_mf(tyre, tuple(vx.tolist()), tuple(slip.tolist()),
                                  tuple(alpha.tolist()), tuple(fz.tolist()),
                                  np.float64(camber) if isinstance(camber, float)
                                  else tuple(listed))
            for r in fast:
                for name in (*OUTPUT_FIELDS, 'status', 'out_of_range', 'clipped'):
                    a, b = getattr(r, name), getattr(general, name)
                    assert a.shape == b.shape == (n,) and a.dtype == b.dtype, name
                    np.testing.assert_array_equal(a, b, err_msg=name)
                    assert (np.signbit(a) == np.signbit(b)).all(), name
    one = evaluate_mf(tyre, vx=20.0, slip=0.05, alpha=0.02, fz=4000.0)
    one_general = evaluate_mf(tyre, vx=np.float64(20.0), slip=0.05, alpha=0.02, fz=4000)
    assert one.fx.shape == () and one.fx == one_general.fx and one.mz == one_general.mz


def test_python_min_helper_is_builtin_min() -> None:
    from tyre_ros.core.magic_formula import _py_min
    values = [math.nan, -math.inf, -1.0, -0.0, 0.0, 1.0, math.inf]
    for a in values:
        for b in values:
            assert _py_min(a, b) is min(a, b), (a, b)
