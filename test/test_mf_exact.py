"""``core.mf_exact.evaluate_mf_exact`` = ``evaluate_mf(path='scalar')`` bit for bit (every
float output as raw bits, NaN included, status and both flags), on every property file,
grids, hostile floats and parameters set beyond any file; None exactly where the scalar
path raises (``_evaluate_py``: ``evaluate_mf`` then evaluates the batch with numpy). The
scalar path, a Python loop over the core's ``math`` back end, is the independent truth."""

from __future__ import annotations

import inspect
import itertools
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from tyre_ros.core import mf_exact
from tyre_ros.core import magic_formula as mf
from tyre_ros.core.conventions import Status
from tyre_ros.core.magic_formula import OUTPUT_FIELDS, MFResult, evaluate_mf
from tyre_ros.core.mf_exact import evaluate_mf_exact
from tyre_ros.core.tir import TirTyre, load_tir, parse_tir

REPO = Path(__file__).resolve().parents[1]
REFDATA = REPO.parent / 'shared' / 'refdata'
CONFIG_TIR = REPO / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir'
_FIELDS = OUTPUT_FIELDS + ('status', 'out_of_range', 'clipped')


def _files() -> list[Path]:
    found = sorted((REPO / 'config' / 'tyres').glob('*.tir'))
    for sub in ('tir', 'mfeval'):
        found += sorted((REFDATA / sub).glob('*.tir'))
    return found


_FILES = _files()
_TYRES = {p.name: load_tir(p) for p in _FILES}

#: The optional terms of the core (each skipped where its coefficients are all zero), the
#: low-load (FZMIN), speed (LMUV), radius (Q_V1) and relaxation (PTX/PTY) branches: all on.
_ALL_TERMS = {
    'PHX1': 0.002, 'PHX2': -0.001, 'PVX1': 0.01, 'PVX2': 0.005, 'PEX1': 0.2, 'PEX2': 0.1,
    'PEX3': 0.05, 'PEX4': 0.1, 'PHY1': 0.003, 'PHY2': 0.001, 'PHY3': 0.02, 'PVY1': 0.02,
    'PVY2': 0.01, 'PVY3': -0.3, 'PVY4': 0.1, 'PEY1': -0.5, 'PEY2': -0.2, 'PEY3': 0.1,
    'PEY4': 0.5, 'PEY5': 0.2, 'PKY6': -0.9, 'PKY7': -0.2, 'RBX1': 13.0, 'RBX2': 9.7,
    'RBX3': 0.1, 'RCX1': 1.0, 'REX1': -0.4, 'REX2': 0.2, 'RHX1': 0.004, 'RBY1': 10.6,
    'RBY2': 7.8, 'RBY3': 0.002, 'RBY4': 0.1, 'RCY1': 1.05, 'REY1': -0.3, 'REY2': 0.1,
    'RHY1': 0.01, 'RHY2': 0.005, 'RVY1': 0.05, 'RVY2': 0.03, 'RVY3': -0.2, 'RVY4': 90.0,
    'RVY5': 1.9, 'RVY6': 10.7, 'QEZ1': -0.8, 'QEZ2': 0.7, 'QEZ3': 0.1, 'QEZ4': 0.3,
    'QEZ5': -0.5, 'SSZ1': 0.03, 'SSZ2': 0.02, 'SSZ3': 0.5, 'SSZ4': -0.2, 'QSX12': 0.1,
    'QSX13': 0.02, 'QSX14': 0.03, 'LMUV': 0.05, 'FZMIN': 300.0, 'Q_V1': 7e-4,
    'QSY7': 0.85, 'QSY8': -0.4, 'QSY5': 0.01, 'QSY6': 0.02, 'QSY3': 0.001, 'QSY4': 1e-5,
}


def _with(text: str, values: dict[str, Any], source: str) -> TirTyre:
    extra = '\n'.join(f'{k} = {v!r}' for k, v in values.items())
    return parse_tir(f'{text}\n[EXTRA]\n{extra}\n', source=source)


FULL = _with(CONFIG_TIR.read_text(), _ALL_TERMS, 'every-term')
FULL52 = (_with((REFDATA / 'tir' / 'Sedan_Pac02Tire.tir').read_text(), _ALL_TERMS,
                'every-term-52') if (REFDATA / 'tir' / 'Sedan_Pac02Tire.tir').exists()
          else None)
_ALL = {**_TYRES, 'every-term': FULL, **({'every-term-52': FULL52} if FULL52 else {})}


def _bits(a: Any) -> bytes:
    return np.ascontiguousarray(a).tobytes()


def _same(ref: MFResult, got: MFResult, where: str = '') -> None:
    for name in _FIELDS:
        mine, theirs = np.asarray(getattr(got, name)), np.asarray(getattr(ref, name))
        assert mine.dtype == theirs.dtype and mine.shape == theirs.shape, (name, where)
        if _bits(mine) != _bits(theirs):
            view = np.uint64 if mine.dtype == np.float64 else mine.dtype
            bad = np.flatnonzero(mine.view(view) != theirs.view(view))
            raise AssertionError(f'{where} {name}: {bad.size} samples differ, first {bad[:5]}: '
                                 f'{mine[bad[:3]]} != {theirs[bad[:3]]}')


def _scalar_raises(tyre: TirTyre, cols: list[Any], low_speed: bool, range_mode: str) -> bool:
    """Whether ``_evaluate_py`` (the scalar path) raises on these samples."""
    _np, core_py, lim, guard = mf._cores(tyre)
    cols = [lim['INFLPRES'] if c is None else c for c in cols]
    arrays = np.broadcast_arrays(*[np.asarray(c, dtype=np.float64) for c in cols])
    lists = [a.tolist() for a in arrays]
    try:
        mf._evaluate_py(core_py, lim, guard, lists, arrays[0].shape, low_speed, range_mode)
    except (ArithmeticError, ValueError, TypeError):
        return True
    return False


def _check(tyre: TirTyre, cols: list[Any], *, low_speed: bool = True,
           range_mode: str = 'flag', where: str = '', allow_none: bool = False) -> bool:
    """The exact path against the scalar path; True where both ran (no None)."""
    vx, slip, alpha, fz, camber, pressure = cols
    # the array path (scalar_below=0) and the default (small calls: the scalar loop itself)
    got, default = (evaluate_mf_exact(tyre, vx, slip, alpha, fz, camber, pressure,
                                      low_speed=low_speed, range_mode=range_mode,
                                      scalar_below=below) for below in (0, 128))
    if got is None:
        assert default is None, where
        assert _scalar_raises(tyre, cols, low_speed, range_mode), f'None, no raise: {where}'
        assert allow_none, f'None: {where}'
        return False
    assert default is not None, where
    assert not _scalar_raises(tyre, cols, low_speed, range_mode), where
    ref = evaluate_mf(tyre, vx, slip, alpha, fz, camber, pressure, low_speed=low_speed,
                      range_mode=range_mode, path='scalar')
    _same(ref, got, where)
    _same(ref, default, where)
    return True


def _lim(tyre: TirTyre, key: str) -> list[float]:
    v = tyre[key]
    return [v, math.nextafter(v, math.inf), math.nextafter(v, -math.inf)] \
        if math.isfinite(v) else []


def _hostile(tyre: TirTyre) -> dict[str, list[float]]:
    """Per input: domain and file-range limits and their neighbours, zeros of both signs,
    tiny, huge, NaN and infinities."""
    inf, nan, half_pi = math.inf, math.nan, 0.5 * math.pi
    vxlow = tyre['VXLOW']
    common = [0.0, -0.0, 5e-324, -5e-324, 1e-300, nan, inf, -inf]
    return {
        'vx': common + [vxlow, -vxlow, vxlow * (1 - 1e-9), -vxlow * (1 + 1e-12), 0.5 * vxlow,
                        -0.3 * vxlow, 1e-9, 2.0, -2.0, 20.0, -35.0, 1e3, -1e3,
                        math.nextafter(1e3, inf), 1e300],
        'slip': common + [-1.0, math.nextafter(-1.0, -inf), -0.999, 1.0, 1.5, 10.0, 1e6,
                          math.nextafter(1e6, inf), 0.05, -0.2, *_lim(tyre, 'KPUMIN'),
                          *_lim(tyre, 'KPUMAX')],
        'alpha': common + [half_pi, -half_pi, math.nextafter(half_pi, 0.0),
                           math.nextafter(-half_pi, 0.0), 1.5, -1.5, 0.5, -0.05, 0.2,
                           *_lim(tyre, 'ALPMIN'), *_lim(tyre, 'ALPMAX')],
        'fz': common + [-100.0, 50.0, 4000.0, 1e7, math.nextafter(1e7, inf), 1e300,
                        *_lim(tyre, 'FZMIN'), *_lim(tyre, 'FZMAX'), 1.0, 12000.0],
        'camber': common + [half_pi, -half_pi, math.nextafter(half_pi, 0.0), 0.05, -0.1,
                            *_lim(tyre, 'CAMMIN'), *_lim(tyre, 'CAMMAX')],
        'pressure': common + [1e8, math.nextafter(1e8, inf), -1.0, tyre['INFLPRES'],
                              *_lim(tyre, 'PRESMIN'), *_lim(tyre, 'PRESMAX')],
    }


_NAMES = ('vx', 'slip', 'alpha', 'fz', 'camber', 'pressure')


def _hostile_batch(tyre: TirTyre, n: int, seed: int) -> list[np.ndarray]:
    """Valid random samples (low speeds, zero cambers of both signs, loads below FZMIN and
    airborne included) with every hostile value of every input in some of them, and random
    mixes of hostile values."""
    rng = np.random.default_rng(seed)
    cols = [rng.uniform(-40, 40, n), rng.uniform(-1, 1, n), rng.uniform(-0.6, 0.6, n),
            rng.uniform(-500, 12000, n), rng.uniform(-0.15, 0.15, n),
            rng.uniform(1.5e5, 3e5, n)]
    vxlow = tyre['VXLOW']
    cols[0][: n // 5] = rng.uniform(-2 * vxlow, 2 * vxlow, n // 5)
    cols[4][rng.random(n) < 0.3] = 0.0
    cols[4][rng.random(n) < 0.1] = -0.0
    cols[3][rng.random(n) < 0.05] = rng.uniform(0, 2 * max(tyre['FZMIN'], 100.0))
    cols[5][rng.random(n) < 0.5] = tyre['INFLPRES']
    hostile = _hostile(tyre)
    for j, name in enumerate(_NAMES):
        for value in hostile[name]:
            at = rng.integers(0, n, 3)
            cols[j][at] = value
        pick = rng.random(n) < 0.02
        cols[j][pick] = rng.choice(hostile[name], int(pick.sum()))
    return cols


def _raising(tyre: TirTyre, cols: list[np.ndarray], low_speed: bool = True,
             range_mode: str = 'flag') -> np.ndarray:
    """The samples on which the scalar path raises, each evaluated alone."""
    _np, core_py, lim, guard = mf._cores(tyre)
    out = np.zeros(cols[0].size, dtype=bool)
    for i in range(cols[0].size):
        try:
            mf._evaluate_py(core_py, lim, guard, [[float(c[i])] for c in cols], (1,),
                            low_speed, range_mode)
        except (ArithmeticError, ValueError, TypeError):
            out[i] = True
    return out


def _safe_batch(tyre: TirTyre, n: int, seed: int, low_speed: bool = True,
                range_mode: str = 'flag') -> list[np.ndarray]:
    """``_hostile_batch`` without the samples on which the scalar path raises (a tiny
    pressure to a negative QSY8, a load of 1e7 N overflowing ``exp`` or ``**``: there the
    whole batch goes to numpy, see ``test_none_exactly_where_samples_raise``)."""
    cols = _hostile_batch(tyre, n, seed)
    keep = ~_raising(tyre, cols, low_speed, range_mode)
    return [c[keep] for c in cols]


@pytest.mark.parametrize('name', list(_ALL))
@pytest.mark.parametrize('low_speed,range_mode', [(True, 'flag'), (True, 'clip'),
                                                  (False, 'flag'), (False, 'clip')])
def test_every_file_hostile_batch(name: str, low_speed: bool, range_mode: str) -> None:
    """Every property file (and two with every optional term on), 20000 samples (more than
    two chunks) of which a few thousand hostile."""
    tyre = _ALL[name]
    cols = _safe_batch(tyre, 20000, 7, low_speed, range_mode)
    assert _check(tyre, cols, low_speed=low_speed, range_mode=range_mode, where=name)
    statuses = set(evaluate_mf_exact(tyre, *cols, low_speed=low_speed,  # type: ignore
                                     range_mode=range_mode).status.tolist())
    assert {Status.OK, Status.NAN_INPUT, Status.INF_INPUT, Status.SLIP_BELOW_LOCKED,
            Status.ALPHA_OUT_OF_RANGE, Status.OUT_OF_RANGE,
            Status.INPUT_BEYOND_DOMAIN} <= statuses


@pytest.mark.parametrize('name', list(_ALL))
def test_every_file_dense_grid(name: str) -> None:
    """A dense grid over the whole input domain: speeds from reverse through the low-speed
    region to fast, slip -1..1.5, alpha to the domain limit, loads from airborne to beyond
    FZMAX, camber zero (both signs) and not, the file's pressure."""
    tyre = _ALL[name]
    vxlow = tyre['VXLOW']
    vx = [-30.0, -vxlow, -0.4 * vxlow, -0.0, 0.0, 1e-6, 0.5 * vxlow, vxlow, 1.5 * vxlow, 12.0,
          60.0]
    slip = np.linspace(-1.0, 1.5, 11).tolist() + [0.0, -0.0]
    alpha = np.linspace(-1.57, 1.57, 9).tolist() + [0.0, -0.0]
    fz = [-10.0, 0.0, 0.5 * tyre['FZMIN'], 800.0, 4000.0, 9000.0, 2 * tyre['FZMAX']]
    camber = [0.0, -0.0, 0.08, -0.3]
    grid = np.array(list(itertools.product(vx, slip, alpha, fz, camber))).T
    cols = [*grid, tyre['INFLPRES']]
    for low_speed in (True, False):
        assert _check(tyre, cols, low_speed=low_speed, where=name)
    assert _check(tyre, cols, range_mode='clip', where=name)


@pytest.mark.parametrize('name', list(_ALL))
def test_sample_by_sample_equals_batch(name: str) -> None:
    """The scalar path one sample a call (shape ()) gives the batch's bits, and so does the
    exact path, for hostile samples."""
    tyre = _ALL[name]
    cols = _safe_batch(tyre, 600, 11)
    got = evaluate_mf_exact(tyre, *cols, scalar_below=0)
    assert got is not None
    batch = evaluate_mf(tyre, *cols, path='scalar')
    _same(batch, got, name)
    for i in range(cols[0].size):
        one = evaluate_mf(tyre, *(float(c[i]) for c in cols), path='scalar')
        for field in _FIELDS:
            assert _bits(getattr(one, field)) == _bits(getattr(got, field)[i]), (i, field)


def test_held_inputs_runs_and_chunks() -> None:
    """Samples repeated in runs (inputs held between updates: evaluated once a run), a
    uniform camber and pressure, more than one chunk."""
    rng = np.random.default_rng(3)
    base = _safe_batch(FULL, 3000, 5)
    counts = rng.integers(1, 9, base[0].size)
    cols = [np.repeat(c, counts) for c in base]
    assert cols[0].size > mf_exact.CHUNK
    assert _check(FULL, cols, where='runs')
    cols[4] = np.zeros(cols[0].size)
    cols[5] = np.full(cols[0].size, FULL['INFLPRES'])
    assert _check(FULL, cols, where='runs, zero camber')
    assert _check(FULL, [*cols[:4], -0.0, None], where='runs, camber -0.0 scalar')
    # few distinct samples in long runs: the scalar loop on the runs' first samples
    assert _check(FULL, [np.repeat(c[:10], 20) for c in base], where='short, held')


@pytest.mark.parametrize('camber', [0.0, -0.0, 0.05])
def test_low_speed_region_and_rs_one(camber: float) -> None:
    """Speeds across VXLOW, with the samples where the smooth factor rounds to exactly 1.0
    (the scalar path then takes its rs == 1 shortcut for Fy0 at zero camber)."""
    tyre = FULL
    vxlow = tyre['VXLOW']
    vx = np.concatenate([np.linspace(-1.2 * vxlow, 1.2 * vxlow, 4001),
                         vxlow * (1 - np.logspace(-16, -6, 200)),
                         -vxlow * (1 - np.logspace(-16, -6, 200))])
    rng = np.random.default_rng(1)
    n = vx.size
    rs = 0.5 * (1.0 - np.cos(np.pi * vx / vxlow))
    assert np.count_nonzero((rs == 1.0) & (np.abs(vx) < vxlow)) > 10
    cols = [vx, rng.uniform(-1, 1, n), rng.uniform(-0.6, 0.6, n), rng.uniform(0, 8000, n),
            camber, None]
    assert _check(tyre, cols, where='low speed')


def test_zero_camber_groups_matter() -> None:
    """The grouping is needed: at zero camber the scalar path takes shortcuts which an array
    camber does not take (so the twin hands the float 0.0 over); the bits differ somewhere."""
    core = mf_exact._exact_core(FULL)
    rng = np.random.default_rng(2)
    n = 4000
    vx, kappa, alpha, fz = (rng.uniform(lo, hi, n).view(mf_exact._Exact) for lo, hi in
                            ((2, 30), (-0.5, 0.5), (-0.5, 0.5), (500, 8000)))
    press = FULL['INFLPRES']
    as_float = core(vx, kappa, alpha, 0.0, fz, press, 1.0, kappa)
    as_array = core(vx, kappa, alpha, np.zeros(n).view(mf_exact._Exact), fz, press, 1.0,
                    kappa)
    assert any(_bits(np.broadcast_to(a, (n,))) != _bits(np.broadcast_to(b, (n,)))
               for a, b in zip(as_float, as_array, strict=True))


def test_fails_when_the_core_is_evaluated_with_numpy_power(monkeypatch: Any) -> None:
    """The comparison can fail: numpy's own ``**`` (x * x for a square) in place of Python's
    float power gives different bits on the every-term tyre."""
    cols = _safe_batch(FULL, 20000, 8)
    monkeypatch.setattr(mf_exact._Exact, '__pow__',
                        lambda self, other: np.power(np.asarray(self), other)
                        .view(mf_exact._Exact))
    got = evaluate_mf_exact(FULL, *cols, scalar_below=0)
    ref = evaluate_mf(FULL, *cols, path='scalar')
    assert got is not None
    with pytest.raises(AssertionError):
        _same(ref, got)


def test_fails_when_libm_calls_are_numpy_simd(monkeypatch: Any) -> None:
    """The comparison can fail: numpy's SIMD atan in place of libm's gives different bits."""
    cols = _safe_batch(FULL, 20000, 9)
    monkeypatch.setattr(mf_exact, '_loop',
                        lambda uf, x, *more: uf(np.asarray(x), *more))
    got = evaluate_mf_exact(FULL, *cols, scalar_below=0)
    ref = evaluate_mf(FULL, *cols, path='scalar')
    assert got is not None
    with pytest.raises(AssertionError):
        _same(ref, got)


def test_per_element_fallback_is_exact_too(monkeypatch: Any) -> None:
    """Where numpy's loops are not libm's (another numpy), every libm call goes element by
    element through ``math`` / ``pow``: the same bits."""
    monkeypatch.setattr(mf_exact, '_libm_loops', lambda: False)
    for name in ('every-term', *(['every-term-52'] if FULL52 else [])):
        assert _check(_ALL[name], _safe_batch(_ALL[name], 5000, 4), where=name)


def test_the_core_branches_only_on_the_types_the_twin_groups_by() -> None:
    """``mf_exact`` groups samples by the two type-dependent tests of the core (camber a
    float zero; rs the float 1.0) and hands over every other input as an array or, where
    uniform, a float: a new test on an input's type or a new direct ``math`` call in the
    core must be mirrored there (this fails to say so)."""
    source = inspect.getsource(mf._build_core)
    body = source[source.index('    def core('):]
    assert sorted(set(re.findall(r'type\((\w+)\) is float', body))) == ['gamma', 'rs']
    assert 'isinstance' not in body
    assert sorted(set(re.findall(r'math\.(\w+)', body))) == ['pi']
    assert not re.search(r'\b(min|max|round|int|float|bool)\(', body)


@pytest.mark.filterwarnings('ignore::RuntimeWarning')
def test_libm_claims() -> None:
    """numpy's sqrt is libm's (IEEE, correctly rounded); ``_loop`` gives ``math``'s atan,
    tan, exp, sin, cos and Python's pow; numpy's default SIMD atan, tan, exp do not."""
    rng = np.random.default_rng(99)
    x = np.concatenate([rng.uniform(-3, 3, 100000), rng.standard_normal(50000) * 300,
                        np.exp(rng.uniform(-740, 700, 50000))])
    pos = np.abs(x)
    assert _bits(np.sqrt(pos)) == _bits(np.fromiter(map(math.sqrt, pos.tolist()), float))
    assert mf_exact._libm_loops()
    small = x[np.abs(x) < 700]
    for uf, fn in mf_exact._UNARY:
        arg = small if fn is math.exp else x
        ref = np.fromiter(map(fn, arg.tolist()), float)
        assert _bits(mf_exact._loop(uf, arg)) == _bits(ref), fn
    for uf in (np.arctan, np.tan, np.exp):
        assert _bits(uf(small)) != _bits(mf_exact._loop(uf, small))
    base = pos[(pos > 1e-100) & (pos < 1e100)]
    for y in (2, 0.85, -0.4, 3.0):
        ref = np.fromiter((b ** y for b in base.tolist()), float)
        assert _bits(mf_exact._pow(base.view(mf_exact._Exact), y)) == _bits(ref), y
    neg = -base[:20000]
    for y in (2, 3.0, 2.5):
        try:
            ref = np.fromiter((b ** y for b in neg.tolist()), float)
        except TypeError:
            with pytest.raises(TypeError):
                mf_exact._pow(neg.view(mf_exact._Exact), y)
            continue
        assert _bits(mf_exact._pow(neg.view(mf_exact._Exact), y)) == _bits(ref), y
    # x ** 2 is not x * x: why the power goes through pow
    assert _bits(base * base) != _bits(np.fromiter((b ** 2 for b in base.tolist()), float))


_SPECIAL = [0.0, -0.0, 1.0, -1.0, 2.0, -2.0, 0.5, 1e-170, -1e-170, 1e170, -1e170, 1e-320,
            5e-324, 1e308, math.inf, -math.inf, math.nan, 3.0, -3.0, 0.85, -0.85]


@pytest.mark.filterwarnings('ignore::RuntimeWarning')
def test_pow_special_cases() -> None:
    """Every pair of special bases and exponents: Python's value bit for bit or an error."""
    for y in _SPECIAL:
        for b_pair in itertools.combinations_with_replacement(_SPECIAL, 2):
            base = np.array(b_pair)
            try:
                ref = np.fromiter((b ** y for b in b_pair), float)
            except (ArithmeticError, TypeError):
                # an error for some element (which one raises first, and so its type, may
                # differ: any error makes evaluate_mf_exact return None)
                with pytest.raises((ArithmeticError, TypeError)):
                    mf_exact._pow(base.view(mf_exact._Exact), y)
                continue
            assert _bits(mf_exact._pow(base.view(mf_exact._Exact), y)) == _bits(ref), (b_pair, y)
            arr_y = np.array([y, y])
            assert _bits(mf_exact._pow(base.view(mf_exact._Exact),
                                       arr_y.view(mf_exact._Exact))) == _bits(ref), (b_pair, y)


def test_none_where_the_scalar_path_raises() -> None:
    """Parameters beyond any sensible file: an airborne sample raises 0.0 ** negative in
    the scalar path (QSY7 < 0), so the whole batch goes to numpy there; None here."""
    tyre = _with(CONFIG_TIR.read_text(), {'QSY7': -0.5}, 'negative-qsy7')
    cols = [np.array([10.0, 20.0, 5.0]), 0.01, 0.02, np.array([3000.0, -5.0, 4000.0]), 0.0,
            None]
    assert evaluate_mf_exact(tyre, *cols) is None
    assert evaluate_mf_exact(tyre, *cols, scalar_below=0) is None
    assert _scalar_raises(tyre, cols, True, 'flag')
    cols[3] = np.array([3000.0, 5.0, 4000.0])
    assert _check(tyre, cols, where='no airborne sample')


@pytest.mark.parametrize('name', list(_ALL))
def test_none_exactly_where_samples_raise(name: str) -> None:
    """Hostile samples on which the scalar path raises (for the shipped files: a pressure of
    5e-324 underflowing to 0.0 ** QSY8 < 0, a load of 1e7 N overflowing exp or **): None for
    a batch holding any of them, alone or among others, and the bits without them."""
    tyre = _ALL[name]
    cols = _hostile_batch(tyre, 4000, 12)
    bad = _raising(tyre, cols)
    assert bad.any()
    assert _check(tyre, cols, where=name, allow_none=True) is False
    for i in np.flatnonzero(bad)[:5]:
        assert _check(tyre, [c[i:i + 1] if i else c[:2] for c in cols], where=name,
                      allow_none=True) is False
    assert _check(tyre, [c[~bad] for c in cols], where=name)


def test_shapes_and_arguments() -> None:
    """Scalars broadcast against 1-D arrays; other shapes and empty inputs give None; a bad
    range_mode raises as ``evaluate_mf`` does."""
    tyre = FULL
    assert _check(tyre, [np.linspace(1, 30, 50), 0.05, [0.01] * 50, 4000.0, 0.0, None],
                  where='broadcast')
    assert evaluate_mf_exact(tyre, 20.0, 0.05, 0.01, 4000.0) is None
    assert evaluate_mf_exact(tyre, np.ones((2, 3)), 0.05, 0.01, 4000.0) is None
    assert evaluate_mf_exact(tyre, np.ones(0), 0.05, 0.01, 4000.0) is None
    assert evaluate_mf_exact(tyre, np.ones(3), np.ones(2), 0.01, 4000.0) is None
    with pytest.raises(ValueError):
        evaluate_mf_exact(tyre, np.ones(3), 0.05, 0.01, 4000.0, range_mode='nope')


_HOSTILE = [0.0, -0.0, 5e-324, -5e-324, 1e-300, -1e-300, 1e300, -1e300, math.inf, -math.inf,
            math.nan, 1.0, -1.0, 0.5 * math.pi, -0.5 * math.pi, 1e3, 1e6, 1e7, 2e7,
            math.nextafter(-1.0, -2.0), math.nextafter(0.5 * math.pi, 0.0)]


def _floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.one_of(st.floats(lo, hi), st.sampled_from(_HOSTILE),
                     st.floats(allow_nan=True, allow_infinity=True))


_ROWS = st.lists(st.tuples(_floats(-40, 40), _floats(-1.2, 1.5), _floats(-1.6, 1.6),
                           _floats(-500, 12000), st.one_of(st.sampled_from([0.0, -0.0]),
                                                           _floats(-0.3, 0.3)),
                           _floats(1e5, 4e5)),
                 min_size=1, max_size=40)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=st.sampled_from(list(_ALL)), rows=_ROWS, low_speed=st.booleans(),
       range_mode=st.sampled_from(['flag', 'clip']), repeat=st.integers(1, 4))
def test_hypothesis_hostile_floats(name: str, rows: list[tuple[float, ...]], low_speed: bool,
                                   range_mode: str, repeat: int) -> None:
    """The bits, or None exactly where the scalar path raises (e.g. a pressure of 5e-324)."""
    cols = [np.repeat(np.array(c), repeat) for c in zip(*rows, strict=True)]
    _check(_ALL[name], cols, low_speed=low_speed, range_mode=range_mode, where=name,
           allow_none=True)


_WILD = st.one_of(st.sampled_from([0.0, -0.0, 1e300, -1e300, 1e-300, 5e-324, 1e154, -1e154,
                                   -1.0, -0.5, 1e3, -1e3]),
                  st.floats(-1e3, 1e3), st.floats(allow_nan=False, allow_infinity=False))


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(changes=st.dictionaries(st.sampled_from(sorted(_ALL_TERMS) + [
    'PKX1', 'PKX3', 'PDX1', 'PCX1', 'PKY1', 'PKY2', 'PKY4', 'PDY1', 'QBZ1', 'QDZ1', 'QCZ1',
    'QSX1', 'QSX6', 'QSY1', 'VERTICAL_STIFFNESS', 'BREFF', 'PTX1', 'PTY2', 'LMUX', 'LMUY',
    'PPX1', 'PPY1', 'QSX5', 'QSX9', 'PFZ1']), _WILD, min_size=1, max_size=6),
       rows=_ROWS, low_speed=st.booleans())
def test_hypothesis_wild_parameters(changes: dict[str, float], rows: list[tuple[float, ...]],
                                    low_speed: bool) -> None:
    """Coefficients beyond any file (huge, tiny, negative, zero): overflows, divisions by
    zero, complex powers in the scalar path. The bits where it runs, None where it raises."""
    try:
        tyre = _with(CONFIG_TIR.read_text(), changes, 'wild')
    except ValueError:
        assume(False)
        raise
    cols = [np.array(c) for c in zip(*rows, strict=True)]
    _check(tyre, cols, low_speed=low_speed, where=str(changes), allow_none=True)
