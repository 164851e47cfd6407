"""Fuzz tests of every model and path over hostile floats (issue 13 item 2).

For the brush model (scalar path, numpy path, 'auto', list inputs) and the Magic Formula
(Python small-batch path, numpy path, single floats; ``low_speed`` on/off; ``range_mode``
flag/clip) on the shipped and reference property files and on mutated copies:

* never raises, never warns, never hangs (a generous per-case alarm: a hang guard, not a
  speed assertion);
* a status that is ``OK`` means every output is finite (MF: every output the file defines);
* ``fz <= 0`` with an ``OK`` status means zero forces (airborne), and ``fz <= 0`` with
  inputs inside the domain is always ``OK``;
* the status of the input checks is the one an independent classifier written here from
  ``docs/input_domain.md`` gives;
* the scalar and vector paths agree on the status of every sample;
* the issue's reproducers, as regression tests.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import signal
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tyre_ros.core import BRUSH_SCHEMA, BrushParams, Regime, Status, evaluate_brush, status_text
from tyre_ros.core.conventions import (
    ALPHA_LIMIT,
    CAMBER_LIMIT,
    FZ_MAX,
    PRESSURE_MAX,
    SLIP_LOCKED,
    SLIP_MAX,
    VX_MAX,
)
from tyre_ros.core.magic_formula import OUTPUT_FIELDS, MFResult, evaluate_mf, undefined_outputs
from tyre_ros.core.models import TyreModel
from tyre_ros.core.params import ParamSpec
from tyre_ros.core.tir import TirTyre, load_tir, parse_tir

REPO = Path(__file__).resolve().parents[1]
REFDATA = REPO.parent / 'shared' / 'refdata'
CONFIG_TIR = REPO / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir'
REF_TIRS = [REFDATA / 'mfeval' / 'MagicFormula61_Parameters.tir',
            REFDATA / 'tir' / 'Sedan_Pac02Tire.tir',
            REFDATA / 'tir' / 'ExternData_sample_MF61_205_60R15.tir',
            REFDATA / 'tir' / 'MagicFormula62_Parameters.tir']

CASE_TIMEOUT_S = 20.0


@contextlib.contextmanager
def hang_guard(seconds: float = CASE_TIMEOUT_S) -> Iterator[None]:
    """Fail a case that takes ``seconds`` (a hang), and turn every warning into an error."""
    def on_alarm(_signum: int, _frame: Any) -> None:
        raise TimeoutError(f'a fuzz case ran for more than {seconds} s')
    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('error')
            yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


# -- hostile floats ----------------------------------------------------------------------------

TINY = 5e-324
HOSTILE = [0.0, -0.0, TINY, -TINY, 1e-300, 1.0, -1.0, 1e308, -1e308, 1e200, -1e200,
           math.inf, -math.inf, math.nan, 2.0 ** 1023, -(2.0 ** 1023)]
EDGES = [VX_MAX, -VX_MAX, math.nextafter(VX_MAX, math.inf), SLIP_MAX,
         math.nextafter(SLIP_MAX, math.inf), FZ_MAX, math.nextafter(FZ_MAX, math.inf),
         PRESSURE_MAX, math.nextafter(PRESSURE_MAX, math.inf)]
SLIP_NEAR = [SLIP_LOCKED, math.nextafter(SLIP_LOCKED, -math.inf),
             math.nextafter(SLIP_LOCKED, 0.0), -0.999999, -1.0 + 1e-12, 1e6, 1e5]
ALPHA_NEAR = [ALPHA_LIMIT, -ALPHA_LIMIT, math.nextafter(ALPHA_LIMIT, 0.0),
              -math.nextafter(ALPHA_LIMIT, 0.0), 1.5707963, -1.5707963, 3.14159, 1e3]
FZ_NEAR = [4000.0, 1e5, 1e6, 1e7, -4000.0, -1e7, 1e-3, 1e-200]

hostile = st.sampled_from(HOSTILE + EDGES) | st.floats()
vx_st = hostile | st.floats(-60.0, 60.0) | st.sampled_from([0.0, 0.5, -0.5, 1e3, 999.0])
slip_st = hostile | st.sampled_from(SLIP_NEAR) | st.floats(-1.5, 2.0)
alpha_st = hostile | st.sampled_from(ALPHA_NEAR) | st.floats(-1.6, 1.6)
fz_st = hostile | st.sampled_from(FZ_NEAR) | st.floats(-1e4, 2e4)
camber_st = hostile | st.sampled_from([0.0, 0.05, -0.1, CAMBER_LIMIT, 1.5]) | st.floats(-0.3,
                                                                                          0.3)
pressure_st = hostile | st.sampled_from([2.2e5, 1e5, 4e5, 1.0, 1e8]) | st.floats(1e4, 6e5)
row = st.tuples(vx_st, slip_st, alpha_st, fz_st)
mf_row = st.tuples(vx_st, slip_st, alpha_st, fz_st, camber_st, pressure_st)
FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def expected_input_status(vx: float, slip: float, alpha: float, fz: float,
                          camber: float = 0.0, pressure: float | None = None) -> Status | None:
    """The input check of docs/input_domain.md, written independently of the models: the
    first reason that applies, or None inside the domain."""
    values = [vx, slip, alpha, fz, camber] + ([] if pressure is None else [pressure])
    if any(math.isnan(v) for v in values):
        return Status.NAN_INPUT
    if any(math.isinf(v) for v in values):
        return Status.INF_INPUT
    if slip < -1.0:
        return Status.SLIP_BELOW_LOCKED
    if not abs(alpha) < math.pi / 2:
        return Status.ALPHA_OUT_OF_RANGE
    if pressure is not None and pressure <= 0.0:
        return Status.OUT_OF_RANGE
    if (abs(vx) > 1e3 or slip > 1e6 or fz > 1e7 or not abs(camber) < math.pi / 2
            or (pressure is not None and pressure > 1e8)):
        return Status.INPUT_BEYOND_DOMAIN
    return None


# -- brush -------------------------------------------------------------------------------------

BRUSH_PARAMS = [BrushParams(), BrushParams(cpy_load_gradient=1e6, mu_load_gradient=1e-2),
                BrushParams(cpy_load_gradient=-1e6, mu_load_gradient=-1e-2, cpx=1e10,
                            cpy0=1e10, vertical_stiffness=1e8, unloaded_radius=2.0),
                BrushParams(vertical_stiffness=1e-3, unloaded_radius=1e-3, mu_x0=5.0,
                            mu_y0=1e-3, mu_speed_decay=10.0)]


def _brush_all(params: BrushParams, cols: list[list[float]]) -> dict[str, Any]:
    vx, slip, alpha, fz = (np.array(c, dtype=np.float64) for c in cols)
    return {path: evaluate_brush(params, vx=vx, slip=slip, alpha=alpha, fz=fz, path=path)
            for path in ('scalar', 'vector', 'auto')} | {
        'lists': evaluate_brush(params, vx=cols[0], slip=cols[1], alpha=cols[2], fz=cols[3])}


def _check_brush(params: BrushParams, rows: list[tuple[float, ...]], every: int = 1) -> None:
    """Every path on ``rows``; one sample at a time (Python floats) for every ``every``-th."""
    cols = [list(c) for c in zip(*rows, strict=True)]
    with hang_guard():
        results = _brush_all(params, cols)
        singles = {i: evaluate_brush(params, vx=v, slip=s, alpha=a, fz=f)
                   for i, (v, s, a, f) in enumerate(rows) if i % every == 0}
    ref = results['scalar'].status
    for name, res in results.items():
        np.testing.assert_array_equal(res.status, ref, err_msg=f'{name} vs scalar status')
        ok = res.status == Status.OK
        for field, col in res.columns().items():
            assert np.isfinite(col[ok]).all(), (name, field, res.status)
            if field not in ('regime', 'status'):
                assert np.isnan(col[~ok]).all(), (name, field)
        assert (res.regime[~ok] == Regime.INVALID).all()
    for i, (vx, slip, alpha, fz) in enumerate(rows):
        code = int(ref[i])
        if i in singles:
            assert int(singles[i].status) == code, (rows[i], status_text(code))
        want = expected_input_status(vx, slip, alpha, fz)
        if want is not None:
            assert code == want, (rows[i], status_text(code), want)
        elif fz <= 0.0:  # inside the domain and off the ground: zero forces, ok
            assert code == Status.OK, (rows[i], status_text(code))
        if code == Status.OK and fz <= 0.0:
            for res in results.values():
                assert res.fx[i] == res.fy[i] == res.mz[i] == 0.0
                assert res.regime[i] == Regime.AIRBORNE and res.friction_used[i] == 0.0
        if code == Status.OK and fz > 0.0:
            assert results['vector'].regime[i] != Regime.AIRBORNE


@FUZZ
@given(st.lists(row, min_size=1, max_size=24), st.sampled_from(range(len(BRUSH_PARAMS))))
def test_brush_hostile_batches(rows: list[tuple[float, ...]], which: int) -> None:
    _check_brush(BRUSH_PARAMS[which], rows)


def _schema_value(spec: ParamSpec) -> st.SearchStrategy[float]:
    """Any value the schema accepts, its ends (when included) and powers of ten."""
    lo, hi = spec.minimum, spec.maximum
    ends = [v for v, inc in ((lo, spec.min_inclusive), (hi, spec.max_inclusive)) if inc]
    near = [math.nextafter(lo, hi), math.nextafter(hi, lo), spec.default]
    inside = st.floats(lo, hi, exclude_min=not spec.min_inclusive,
                       exclude_max=not spec.max_inclusive)
    return st.sampled_from(ends + near) | inside


schema_params = st.fixed_dictionaries({spec.name: _schema_value(spec) for spec in BRUSH_SCHEMA})


@FUZZ
@given(st.lists(row, min_size=1, max_size=12), schema_params)
def test_brush_hostile_batches_any_schema_parameters(rows: list[tuple[float, ...]],
                                                     values: dict[str, float]) -> None:
    """Any parameter set the schema accepts (its extremes included)."""
    _check_brush(BrushParams(**values), rows)


@pytest.mark.parametrize('which', range(len(BRUSH_PARAMS)))
def test_brush_every_combination_of_hostile_values(which: int) -> None:
    """Seeded and exhaustive: every combination of a hostile set, in one numpy batch and
    sample by sample through the scalar path."""
    values = [0.0, -0.0, TINY, 1.0, -1.0, 20.0, 1e308, -1e308, math.inf, -math.inf, math.nan,
              math.nextafter(-1.0, -2.0), math.nextafter(ALPHA_LIMIT, 0.0), ALPHA_LIMIT,
              4000.0, VX_MAX, math.nextafter(VX_MAX, 2e3), SLIP_MAX, FZ_MAX,
              math.nextafter(FZ_MAX, 2e7)]
    rows = list(itertools.product(values, repeat=4))
    _check_brush(BRUSH_PARAMS[which], rows, every=101)


def test_brush_guard_turns_non_finite_outputs_into_a_status() -> None:
    """Parameters beyond the schema (set behind its back) that make the equations overflow:
    both paths give NON_FINITE_RESULT and NaN, never OK with inf or NaN."""
    params = BrushParams()
    object.__setattr__(params, 'mu_speed_decay', -1.0)  # 1 + a_mu * vs = 0 at vs = 1 m/s
    vx = [10.0, 10.0, 20.0]
    slip = [0.1, 0.05, 0.1]   # vs = |vx| * |slip| = 1 m/s for the first sample
    results = _brush_all(params, [vx, slip, [0.0] * 3, [4000.0] * 3])
    for name, res in results.items():
        assert res.status[0] == Status.NON_FINITE_RESULT, name
        assert np.isnan(res.fx[0]) and res.regime[0] == Regime.INVALID
        assert 'non-finite' in res.reasons()[0]
    np.testing.assert_array_equal(results['vector'].status, results['scalar'].status)


def test_brush_reproducer_slip_1e308_numpy_path() -> None:
    """A 10-row batch with slip = 1e308 gave NaN marked ok on the numpy path, where the
    scalar path gave a finite force."""
    kw = {'vx': np.full(10, 10.0), 'slip': np.full(10, 1e308), 'alpha': np.full(10, 0.1),
          'fz': np.full(10, 100.0)}
    for path in ('vector', 'scalar', 'auto'):
        res = evaluate_brush(BrushParams(), **kw, path=path)
        assert (res.status == Status.INPUT_BEYOND_DOMAIN).all(), path
        assert np.isnan(res.fx).all()
    edge = evaluate_brush(BrushParams(), **dict(kw, slip=np.full(10, SLIP_MAX)), path='vector')
    assert (edge.status == Status.OK).all() and np.isfinite(edge.fx).all()


def test_brush_airborne_is_evaluated_at_zero_load() -> None:
    """fz = -1e308 (any finite fz <= 0): zero forces, and the load-dependent outputs are
    those at zero load (they were inf/NaN with status ok)."""
    p = BrushParams(cpy_load_gradient=1e6, mu_load_gradient=1e-2)
    for path in ('scalar', 'vector'):
        res = evaluate_brush(p, vx=np.full(3, 10.0), slip=np.full(3, 0.1),
                             alpha=np.full(3, 0.05), fz=np.array([-1e308, -1.0, 0.0]),
                             path=path)
        assert (res.status == Status.OK).all() and (res.fx == 0.0).all()
        for col in (res.cpy, res.mu_adhesion, res.mu_sliding):
            assert np.isfinite(col).all() and (col == col[2]).all()


# -- Magic Formula -----------------------------------------------------------------------------

def _mutated(text: str, **values: float) -> str:
    """``text`` with the given keys' values replaced (or appended to a section)."""
    lines = text.splitlines()
    for key, value in values.items():
        for i, line in enumerate(lines):
            if line.split('=')[0].strip().upper() == key:
                lines[i] = f'{key} = {value!r}'
                break
        else:
            lines.append(f'[FUZZ_EXTRA]\n{key} = {value!r}')
    return '\n'.join(lines) + '\n'


def _tyres() -> list[TirTyre]:
    base = CONFIG_TIR.read_text()
    tyres = [load_tir(CONFIG_TIR)] + [load_tir(p) for p in REF_TIRS if p.exists()]
    # no vertical stiffness and no relaxation data: effective_radius, contact_length, omega,
    # sigma_x, sigma_y NaN in every sample; no ranges, so nothing is flagged out of range
    bare = base
    for key in ('VERTICAL_STIFFNESS', 'LONGITUDINAL_STIFFNESS', 'LATERAL_STIFFNESS', 'FZMIN',
                'FZMAX', 'KPUMIN', 'KPUMAX', 'ALPMIN', 'ALPMAX', 'CAMMIN', 'CAMMAX',
                'PRESMIN', 'PRESMAX'):
        bare = '\n'.join(ln for ln in bare.splitlines()
                         if ln.split('=')[0].strip().upper() != key) + '\n'
    tyres.append(parse_tir(bare, source='bare.tir'))
    # coefficients that overflow inside the domain: exp(PKX3 dfz) = inf at 1e7 N
    tyres.append(parse_tir(_mutated(bare, PKX3=1.0, QSY8=-3.0, Q_V1=1e3), source='wild.tir'))
    return tyres


TYRES = _tyres()


def _mf_check(tyre: TirTyre, rows: list[tuple[float, ...]], low_speed: bool, range_mode: str,
              with_pressure: bool, every: int = 1) -> None:
    """Every path on ``rows``; one sample at a time (Python floats) for every ``every``-th."""
    cols = [np.array(c, dtype=np.float64) for c in zip(*rows, strict=True)]
    names = ('vx', 'slip', 'alpha', 'fz', 'camber', 'pressure')
    kw: dict[str, Any] = dict(low_speed=low_speed, range_mode=range_mode)
    undefined = set(undefined_outputs(tyre))

    def inputs(values: list[Any]) -> dict[str, Any]:
        given = dict(zip(names, values, strict=True))
        if not with_pressure:
            given['pressure'] = None
        return given

    with hang_guard():
        results: dict[str, MFResult] = {
            path: evaluate_mf(tyre, **inputs(cols), path=path, **kw)
            for path in ('scalar', 'vector', 'auto')}
        results['lists'] = evaluate_mf(tyre, **inputs([c.tolist() for c in cols]), **kw)
        singles = {i: evaluate_mf(tyre, **inputs(list(r)), **kw)
                   for i, r in enumerate(rows) if i % every == 0}
    ref = results['scalar']
    for name, res in results.items():
        np.testing.assert_array_equal(res.status, ref.status, err_msg=f'{name} vs scalar')
        np.testing.assert_array_equal(res.out_of_range, ref.out_of_range, err_msg=name)
        np.testing.assert_array_equal(res.clipped, ref.clipped, err_msg=name)
        ok = res.status == Status.OK
        for field in OUTPUT_FIELDS:
            col = getattr(res, field)
            if field in undefined:
                assert np.isnan(col).all(), (name, field)
            else:
                assert np.isfinite(col[ok]).all(), (name, field, tyre.source)
    for i, r in enumerate(rows):
        code = int(ref.status[i])
        if i in singles:
            assert int(singles[i].status) == code, (r, status_text(code))
        press = r[5] if with_pressure else None
        if tyre['NOMPRES'] <= 0.0:  # no pressure effects: the pressure is not checked
            press = None if press is None or math.isfinite(press) else press
        want = expected_input_status(r[0], r[1], r[2], r[3], r[4], pressure=press)
        if want is not None:
            assert code == want, (r, status_text(code), want)
        if want is None and r[3] <= 0.0:  # inside the domain and off the ground
            assert code in (Status.OK, Status.SPEED_BELOW_MODEL, Status.NON_FINITE_RESULT), r
        evaluated = (Status.OK, Status.SPEED_BELOW_MODEL, Status.OUT_OF_RANGE)
        if want is None and code in evaluated and r[3] <= 0.0:  # airborne: zero forces
            for name in ('fx', 'fy', 'mz', 'mx', 'my'):
                assert getattr(ref, name)[i] == 0.0, (name, r)


@FUZZ
@given(st.lists(mf_row, min_size=1, max_size=12), st.sampled_from(range(len(TYRES))),
       st.booleans(), st.sampled_from(['flag', 'clip']), st.booleans())
def test_mf_hostile_batches(rows: list[tuple[float, ...]], which: int, low_speed: bool,
                            range_mode: str, with_pressure: bool) -> None:
    _mf_check(TYRES[which], rows, low_speed, range_mode, with_pressure)


@pytest.mark.parametrize('low_speed', [True, False])
@pytest.mark.parametrize('range_mode', ['flag', 'clip'])
@pytest.mark.parametrize('which', range(len(TYRES)), ids=lambda i: Path(TYRES[i].source).name)
def test_mf_every_combination_of_hostile_values(which: int, low_speed: bool,
                                                range_mode: str) -> None:
    values = [0.0, TINY, 0.5, -1.0, 20.0, 1e308, -1e308, math.inf, math.nan,
              math.nextafter(-1.0, -2.0), math.nextafter(ALPHA_LIMIT, 0.0), 4000.0, 1e6,
              VX_MAX, FZ_MAX, math.nextafter(FZ_MAX, 2e7)]
    # 2850 of the 65536 combinations (23 is prime: every value is there), with a seeded
    # hostile camber and pressure each
    rows4 = list(itertools.product(values, repeat=4))[::23]
    rng = np.random.default_rng(which)
    cambers = rng.choice([0.0, 0.05, -1.0, 1e300, np.nan, CAMBER_LIMIT], len(rows4)).tolist()
    pressures = rng.choice([2.2e5, 1.0, TINY, 1e300, -1.0, np.inf, PRESSURE_MAX],
                           len(rows4)).tolist()
    rows = [(*r, c, p) for r, c, p in zip(rows4, cambers, pressures, strict=True)]
    _mf_check(TYRES[which], rows, low_speed, range_mode, with_pressure=True, every=11)


def test_mf_undefined_outputs_are_the_nan_columns() -> None:
    for tyre in TYRES:
        res = evaluate_mf(tyre, vx=20.0, slip=0.05, alpha=0.05, fz=4000.0)
        nan = tuple(name for name in OUTPUT_FIELDS if math.isnan(float(getattr(res, name))))
        assert nan == undefined_outputs(tyre), tyre.source
    assert undefined_outputs(TYRES[-2]) == ('sigma_x', 'sigma_y', 'effective_radius',
                                            'contact_length', 'omega')


def test_mf_guard_turns_overflow_into_a_status() -> None:
    """exp(PKX3 dfz) overflows at a load inside the domain: NON_FINITE_RESULT on every
    path (the Python path raises OverflowError inside and falls back), never OK + inf."""
    wild = TYRES[-1]
    fz = [4000.0, 9e6, 4000.0]
    for path in ('scalar', 'vector', 'auto'):
        res = evaluate_mf(wild, vx=[20.0] * 3, slip=[0.05] * 3, alpha=[0.05] * 3, fz=fz,
                          path=path)
        assert list(res.status) == [Status.OK, Status.NON_FINITE_RESULT, Status.OK], path
        assert np.isnan(res.fx[1]) and np.isfinite(res.fx[[0, 2]]).all()
    one = evaluate_mf(wild, vx=20.0, slip=0.05, alpha=0.05, fz=9e6)
    assert one.status == Status.NON_FINITE_RESULT


# -- the Magic Formula reproducers ------------------------------------------------------

@pytest.fixture(scope='module')
def config_tyre() -> TirTyre:
    return load_tir(CONFIG_TIR)


def test_mf_reproducer_tick_vx_1e200(config_tyre: TirTyre) -> None:
    """The node's 4-wheel tick (vx = 1e200, slip = 0, alpha = 0.1, fz = 4000) gave
    torque.y = -inf with status ok."""
    model = TyreModel('magic_formula', BrushParams(), config_tyre)
    res = model.evaluate(vx=[1e200] * 4, slip=[0.0] * 4, alpha=[0.1] * 4, fz=[4000.0] * 4,
                         camber=[0.0] * 4)
    assert list(res.status) == [Status.INPUT_BEYOND_DOMAIN] * 4
    assert np.isnan(res.my).all()
    edge = model.evaluate(vx=[VX_MAX] * 4, slip=[0.0] * 4, alpha=[0.1] * 4, fz=[4000.0] * 4)
    assert (edge.status == Status.OK).all() and np.isfinite(edge.my).all()


def test_mf_reproducer_airborne_with_huge_speed_and_slip(config_tyre: TirTyre) -> None:
    """evaluate_mf(vx=1e308, slip=1e308, alpha=-0.6, fz=0) gave all NaN with status ok.
    Beyond the domain it is now INPUT_BEYOND_DOMAIN; inside it fz <= 0 means zeros."""
    res = evaluate_mf(config_tyre, vx=1e308, slip=1e308, alpha=-0.6, fz=0.0)
    assert res.status == Status.INPUT_BEYOND_DOMAIN and math.isnan(float(res.fx))
    for vx, slip in ((20.0, 0.3), (VX_MAX, SLIP_MAX), (-VX_MAX, -1.0)):
        air = evaluate_mf(config_tyre, vx=vx, slip=slip, alpha=-0.6, fz=0.0)
        assert air.status == Status.OK, (vx, slip)
        assert air.fx == air.fy == air.mz == air.mx == air.my == 0.0
        assert all(math.isfinite(float(getattr(air, n))) for n in OUTPUT_FIELDS)


def test_mf_reproducer_fz_1e308_single_sample(config_tyre: TirTyre) -> None:
    """fz = 1e308 raised OverflowError in the single-sample path."""
    for path in ('auto', 'scalar', 'vector'):
        res = evaluate_mf(config_tyre, vx=10.0, slip=0.0, alpha=0.1, fz=1e308, path=path)
        assert res.status == Status.INPUT_BEYOND_DOMAIN, path
    for fz in (FZ_MAX, 1e6, -1e308):
        res = evaluate_mf(config_tyre, vx=10.0, slip=0.0, alpha=0.1, fz=fz)
        assert res.status in (Status.OK, Status.OUT_OF_RANGE)
        assert all(math.isfinite(float(getattr(res, n))) for n in OUTPUT_FIELDS)


def test_status_texts_name_the_domain() -> None:
    text = status_text(Status.INPUT_BEYOND_DOMAIN)
    for part in ('1000 m/s', '1e+06', '1e+07 N', '90 deg', '1e+08 Pa'):
        assert part in text
    assert status_text(Status.NON_FINITE_RESULT) != status_text(99)
