"""The brush model against closed-form limits, symmetries and an independent reference."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from reference_brush import reference_brush

from tyre_ros.core import (BRUSH_SCHEMA, BrushParams, Regime, Status, TyreModelError,
                           brush_profile, evaluate_brush)
from tyre_ros.core.brush import SMALL_BATCH

P = BrushParams()
FZ = 4000.0


def _a(p: BrushParams, fz: float) -> float:
    dz = fz / p.vertical_stiffness
    return math.sqrt(p.unloaded_radius ** 2 - (p.unloaded_radius - dz) ** 2)


def random_params(rng: np.random.Generator) -> BrushParams:
    """A random but physically sensible parameter set."""
    return BrushParams(
        unloaded_radius=rng.uniform(0.2, 0.6), vertical_stiffness=rng.uniform(1e5, 6e5),
        cpx=10 ** rng.uniform(5.5, 7.5), cpy0=10 ** rng.uniform(5.5, 7.5),
        cpy_load_gradient=rng.uniform(-150.0, 400.0),
        cpy_reference_load=rng.uniform(1000.0, 8000.0),
        mu_x0=rng.uniform(0.2, 1.6), mu_y0=rng.uniform(0.2, 1.6),
        mu_speed_decay=rng.uniform(0.0, 0.1), mu_load_gradient=rng.uniform(-4e-5, 4e-5),
        mu_reference_load=rng.uniform(1000.0, 8000.0))


def random_inputs(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    slip = rng.uniform(-1.0, 1.0, n)
    small = rng.random(n) < 0.4
    slip[small] = rng.normal(0.0, 0.02, small.sum())
    alpha = rng.uniform(-0.6, 0.6, n)
    alpha[rng.random(n) < 0.4] *= 0.05
    alpha[rng.random(n) < 0.1] = 0.0
    slip[rng.random(n) < 0.1] = 0.0
    slip[rng.random(n) < 0.03] = -1.0
    return {'vx': rng.uniform(-5.0, 60.0, n), 'slip': np.clip(slip, -1.0, None),
            'alpha': alpha, 'fz': rng.uniform(50.0, 12000.0, n)}


# --- the independent reference ------------------------------------------------------------

@pytest.mark.parametrize('seed', range(6))
def test_closed_form_matches_numerical_integration(seed: int) -> None:
    rng = np.random.default_rng(seed)
    params = P if seed == 0 else random_params(rng)
    inputs = random_inputs(rng, 700)
    inputs['fz'] = np.minimum(inputs['fz'], 0.5 * params.vertical_stiffness
                              * params.unloaded_radius)
    inputs['fz'][::50] = 1.1 * params.vertical_stiffness * params.unloaded_radius
    res = evaluate_brush(params, **inputs)
    checked = 0
    for i in range(700):
        sample = {k: float(v[i]) for k, v in inputs.items()}
        ref = reference_brush(params, **sample)
        if ref is None:
            assert res.status[i] != Status.OK, sample
            assert math.isnan(res.fx[i])
            continue
        assert res.status[i] == Status.OK, (sample, res.status[i])
        fx, fy, mz, a, xt = ref
        tol = 1e-6 * sample['fz']
        assert abs(res.fx[i] - fx) <= tol, (sample, res.fx[i], fx)
        assert abs(res.fy[i] - fy) <= tol, (sample, res.fy[i], fy)
        assert abs(res.mz[i] - mz) <= tol * a, (sample, res.mz[i], mz)
        assert res.contact_half_length[i] == pytest.approx(a, rel=1e-9)
        assert abs(res.transition_x[i] - xt) <= 1e-9 * a
        checked += 1
    assert checked > 450


@pytest.mark.parametrize('seed', range(3))
def test_scalar_path_equals_vector_path(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    params = random_params(rng)
    inputs = random_inputs(rng, 4000)
    inputs['fz'][::37] = -10.0
    inputs['slip'][::41] = -1.5
    inputs['alpha'][::43] = np.nan
    big = evaluate_brush(params, **inputs)
    for lo in range(0, 4000, SMALL_BATCH):
        small = evaluate_brush(params, **{k: v[lo:lo + SMALL_BATCH] for k, v in inputs.items()})
        for name, col in small.columns().items():
            np.testing.assert_allclose(col, big.columns()[name][lo:lo + SMALL_BATCH],
                                       rtol=1e-12, atol=1e-9, err_msg=name)


# --- closed-form limits and symmetries ----------------------------------------------------

def test_small_slip_limits_and_pneumatic_trail() -> None:
    a = _a(P, FZ)
    s = 1e-7
    r = evaluate_brush(P, vx=20.0, slip=s, alpha=0.0, fz=FZ)
    assert r.fx == pytest.approx(2 * P.cpx * a * a * s / (1 + s), rel=1e-5)
    alpha = 1e-7
    r = evaluate_brush(P, vx=20.0, slip=0.0, alpha=alpha, fz=FZ)
    sy = math.tan(alpha)
    assert r.fy == pytest.approx(-2 * P.cpy0 * a * a * sy, rel=1e-5)
    assert r.mz == pytest.approx(2 / 3 * P.cpy0 * a ** 3 * sy, rel=1e-5)
    assert r.mz / -r.fy == pytest.approx(a / 3, rel=1e-5)
    assert r.fy < 0 < r.mz


def test_saturation_at_mu_fz() -> None:
    # locked wheel: total sliding along the sliding velocity, |F| = mu_sl Fz, Mz = 0
    r = evaluate_brush(P, vx=20.0, slip=-1.0, alpha=0.0, fz=FZ)
    mu = P.mu_x0 / (1 + P.mu_speed_decay * 20.0)
    assert r.regime == Regime.TOTAL_SLIDING
    assert r.fx == pytest.approx(-mu * FZ, rel=1e-12)
    assert r.fy == 0.0 and r.mz == 0.0
    # pure side slip at large angle with no speed decay: |Fy| = mu_y0 Fz
    p = BrushParams(mu_speed_decay=0.0)
    r = evaluate_brush(p, vx=20.0, slip=0.0, alpha=1.2, fz=FZ)
    assert r.fy == pytest.approx(-p.mu_y0 * FZ, rel=1e-12)
    assert r.adhesion_fraction == 0.0


def test_symmetries() -> None:
    rng = np.random.default_rng(7)
    inputs = random_inputs(rng, 2000)
    plus = evaluate_brush(P, **inputs)
    minus = evaluate_brush(P, **{**inputs, 'alpha': -inputs['alpha']})
    np.testing.assert_allclose(minus.fy, -plus.fy, atol=1e-9)
    np.testing.assert_allclose(minus.mz, -plus.mz, atol=1e-9)
    np.testing.assert_allclose(minus.fx, plus.fx, atol=1e-9)
    np.testing.assert_allclose(minus.adhesion_fraction, plus.adhesion_fraction, atol=1e-12)


def test_continuity_across_total_sliding_threshold() -> None:
    alpha = 0.03
    lo, hi = 0.0, 1.0   # bisection on the regime the model reports
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if evaluate_brush(P, vx=20.0, slip=mid, alpha=alpha, fz=FZ).regime == \
                Regime.TOTAL_SLIDING:
            hi = mid
        else:
            lo = mid
    below = evaluate_brush(P, vx=20.0, slip=lo, alpha=alpha, fz=FZ)
    above = evaluate_brush(P, vx=20.0, slip=hi, alpha=alpha, fz=FZ)
    assert below.regime == Regime.PARTIAL_SLIDING and above.regime == Regime.TOTAL_SLIDING
    for name in ('fx', 'fy', 'mz'):
        assert abs(getattr(below, name) - getattr(above, name)) < 1e-6 * FZ, name
    assert not np.isnan(below.fx) and not np.isnan(above.fx)
    # the exact threshold of (28) is finite too: a sweep across it has no NaN and no jump
    slips = np.linspace(lo - 1e-3, hi + 1e-3, 20001)
    r = evaluate_brush(P, vx=20.0, slip=slips, alpha=alpha, fz=FZ)
    assert np.isfinite(r.fx).all() and np.max(np.abs(np.diff(r.fx))) < 1.0


def test_special_points_give_no_nan() -> None:
    r = evaluate_brush(P, vx=np.array([0.0, 20.0, 20.0, 0.0, 20.0]),
                       slip=np.array([0.0, 0.0, -1.0, -1.0, -1.0]),
                       alpha=np.array([0.0, 0.0, 0.0, 0.0, 0.4]), fz=FZ)
    for name, col in r.columns().items():
        assert np.isfinite(col).all(), name
    assert r.fx[0] == r.fy[0] == r.mz[0] == 0.0
    assert r.regime[0] == Regime.ROLLING
    assert (r.regime[2:] == Regime.TOTAL_SLIDING).all()
    # locked wheel with side slip: the force points along (s, tan alpha)
    assert math.atan2(-r.fy[4], r.fx[4]) == pytest.approx(math.atan2(math.tan(0.4), -1.0))


def test_bad_samples_are_flagged_one_by_one() -> None:
    fz = np.full(8, FZ)
    slip = np.array([0.05, np.nan, -1.5, 0.05, 0.05, 0.05, np.inf, 0.05])
    alpha = np.array([0.0, 0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0, 0.0])
    fz[4] = 0.9 * P.vertical_stiffness * P.unloaded_radius * 1.2  # deflection > R0
    fz[5] = -20.0
    res = evaluate_brush(P, vx=20.0, slip=slip, alpha=alpha, fz=fz)
    assert list(res.status) == [Status.OK, Status.NAN_INPUT, Status.SLIP_BELOW_LOCKED,
                                Status.ALPHA_OUT_OF_RANGE, Status.LOAD_BEYOND_MODEL,
                                Status.OK, Status.INF_INPUT, Status.OK]
    assert res.regime[5] == Regime.AIRBORNE and res.fx[5] == 0.0 and res.fy[5] == 0.0
    ok = res.status == Status.OK
    assert np.isfinite(res.fx[ok]).all() and np.isnan(res.fx[~ok]).all()
    assert res.fx[0] == res.fx[7]
    assert 'NaN' in res.reasons()[1] and res.reasons()[0] == 'ok'


def test_load_dependent_friction_and_stiffness_limits_are_flagged() -> None:
    p = BrushParams(cpy_load_gradient=-1e3)   # cpy = 3.5e6 - 1e3 (fz - 4000)
    res = evaluate_brush(p, vx=10.0, slip=0.02, alpha=0.01, fz=np.array([4000.0, 8000.0]))
    assert list(res.status) == [Status.OK, Status.STIFFNESS_NOT_POSITIVE]
    p = BrushParams(mu_load_gradient=-1e-4)   # mu = 1 - 1e-4 (fz - 4000)
    res = evaluate_brush(p, vx=10.0, slip=0.02, alpha=0.01, fz=np.array([4000.0, 15000.0]))
    assert list(res.status) == [Status.OK, Status.FRICTION_NOT_POSITIVE]


def test_load_and_speed_dependence() -> None:
    lo = evaluate_brush(P, vx=5.0, slip=-1.0, alpha=0.0, fz=2000.0)
    hi = evaluate_brush(P, vx=5.0, slip=-1.0, alpha=0.0, fz=8000.0)
    dmu_lo = P.mu_load_gradient * (2000.0 - P.mu_reference_load)
    assert lo.mu_sliding == pytest.approx(P.mu_x0 / (1 + 5.0 * P.mu_speed_decay) + dmu_lo)
    assert hi.mu_sliding < lo.mu_sliding
    fast = evaluate_brush(P, vx=40.0, slip=-1.0, alpha=0.0, fz=2000.0)
    assert fast.sliding_speed == pytest.approx(40.0)
    assert fast.mu_sliding < lo.mu_sliding
    assert float(hi.cpy) == pytest.approx(P.cpy0 + P.cpy_load_gradient * 4000.0)


def test_result_shapes_broadcast() -> None:
    r = evaluate_brush(P, vx=20.0, slip=np.zeros((3, 1)), alpha=np.zeros((1, 4)), fz=FZ)
    assert r.fx.shape == (3, 4) and r.status.shape == (3, 4)
    r = evaluate_brush(P, vx=20.0, slip=0.01, alpha=0.0, fz=FZ)
    assert r.fx.shape == () and float(r.fx) > 0
    big = evaluate_brush(P, vx=20.0, slip=np.full((50, 40), 0.01), alpha=0.0, fz=FZ)
    assert big.fx.shape == (50, 40) and np.all(big.fx == float(r.fx))


def test_profile_integrates_to_the_forces() -> None:
    for slip, alpha in ((0.02, 0.01), (-0.05, -0.04), (0.0, 0.02), (-1.0, 0.1)):
        prof = brush_profile(P, vx=20.0, slip=slip, alpha=alpha, fz=FZ, points=20001)
        r = prof.result
        assert np.trapz(prof.qz, prof.x) == pytest.approx(FZ, rel=1e-6)
        assert np.trapz(prof.qx, prof.x) == pytest.approx(float(r.fx), abs=2e-3 * FZ)
        assert np.trapz(prof.qy, prof.x) == pytest.approx(float(r.fy), abs=2e-3 * FZ)
        assert np.trapz(prof.x * prof.qy, prof.x) == pytest.approx(float(r.mz), abs=1e-3 * FZ)
        assert prof.sliding[0] and not prof.sliding[-1] or r.regime == Regime.TOTAL_SLIDING
        np.testing.assert_allclose(prof.u * P.cpx, prof.qx, rtol=1e-12, atol=1e-9)


# --- property tests over the valid domain -------------------------------------------------

finite = {'allow_nan': False, 'allow_infinity': False}
params_st = st.builds(
    BrushParams, unloaded_radius=st.floats(0.15, 0.8), vertical_stiffness=st.floats(5e4, 1e6),
    cpx=st.floats(1e5, 1e8), cpy0=st.floats(1e5, 1e8), cpy_load_gradient=st.floats(-100, 100),
    cpy_reference_load=st.floats(0, 1e4), mu_x0=st.floats(0.1, 2.0),
    mu_y0=st.floats(0.1, 2.0), mu_speed_decay=st.floats(0.0, 1.0),
    mu_load_gradient=st.floats(-1e-6, 1e-6), mu_reference_load=st.floats(0, 1e4))


@settings(max_examples=300, deadline=None)
@given(params=params_st, vx=st.floats(-100, 100, **finite), slip=st.floats(-1.0, 10.0),
       alpha=st.floats(-1.5, 1.5), fz=st.floats(-1e3, 2e4))
def test_valid_domain_properties(params: BrushParams, vx: float, slip: float, alpha: float,
                                 fz: float) -> None:
    r = evaluate_brush(params, vx=np.array([vx]), slip=np.array([slip]),
                       alpha=np.array([alpha]), fz=np.array([fz]))
    if fz > 0.0:
        if fz / params.vertical_stiffness >= params.unloaded_radius:
            assert r.status[0] == Status.LOAD_BEYOND_MODEL
            return
        cpy = params.cpy0 + params.cpy_load_gradient * (fz - params.cpy_reference_load)
        vs = abs(vx) * math.hypot(slip, math.tan(alpha))
        mu_low = (min(params.mu_x0, params.mu_y0) / (1 + params.mu_speed_decay * vs)
                  + params.mu_load_gradient * (fz - params.mu_reference_load))
        assume(cpy > 0.0 and mu_low > 0.0)   # beyond that the model flags the sample
    assert r.status[0] == Status.OK, r.reasons()
    for name, col in r.columns().items():
        assert np.isfinite(col).all(), name
    mu_max = max(float(r.mu_adhesion[0]), float(r.mu_sliding[0]))
    assert math.hypot(r.fx[0], r.fy[0]) <= mu_max * max(fz, 0.0) * (1 + 1e-9) + 1e-9
    assert 0.0 <= r.adhesion_fraction[0] <= 1.0
    assert -r.contact_half_length[0] <= r.transition_x[0] <= r.contact_half_length[0]


# --- parameters ---------------------------------------------------------------------------

def test_invalid_parameters_name_key_value_and_constraint() -> None:
    with pytest.raises(TyreModelError) as err:
        BrushParams(mu_x0=-0.5)
    assert 'mu_x0' in str(err.value) and '-0.5' in str(err.value) and '(0, 5]' in str(err.value)
    assert isinstance(err.value, ValueError)
    with pytest.raises(TyreModelError, match='cpx.*not finite'):
        BrushParams(cpx=math.nan)
    with pytest.raises(TyreModelError, match='did you mean'):
        BrushParams.from_mapping({'mu_x': 1.0})
    with pytest.raises(TyreModelError, match='not a number'):
        BrushParams.from_mapping({'cpx': 'stiff'})
    with pytest.raises(TyreModelError, match='boolean|bool'):
        BrushParams(mu_y0=True)


def test_schema_and_dataclass_agree() -> None:
    names = [spec.name for spec in BRUSH_SCHEMA]
    assert names == ['unloaded_radius', 'vertical_stiffness', 'cpx', 'cpy0',
                     'cpy_load_gradient', 'cpy_reference_load', 'mu_x0', 'mu_y0',
                     'mu_speed_decay', 'mu_load_gradient', 'mu_reference_load',
                     'carcass_stiffness_x', 'carcass_stiffness_y']
    defaults = BrushParams()
    for spec in BRUSH_SCHEMA:
        assert getattr(defaults, spec.name) == spec.default
        assert spec.description and spec.unit
    assert BrushParams(mu_x0=1).mu_x0 == 1.0 and isinstance(BrushParams(mu_x0=1).mu_x0, float)
    assert defaults.with_overrides(['mu_x0=0.7']).mu_x0 == 0.7


def test_readme_parameter_table_is_the_schema() -> None:
    """The README's brush-parameter table is ``schema_markdown()``, word for word."""
    from tyre_ros.core.params import schema_markdown
    readme = (Path(__file__).resolve().parents[1] / 'README.md').read_text()
    table = schema_markdown()
    assert table.count('\n') == len(BRUSH_SCHEMA) + 1
    assert table in readme, 'README table out of date: paste schema_markdown() output'


def test_explicit_paths_and_batch_invariance_of_the_scalar_path() -> None:
    rng = np.random.default_rng(11)
    inputs = random_inputs(rng, 300)
    whole = evaluate_brush(P, **inputs, path='scalar')
    vector = evaluate_brush(P, **inputs, path='vector')
    for i in range(0, 300, 7):   # one sample at a time, as the node computes
        one = evaluate_brush(P, **{k: v[i:i + 1] for k, v in inputs.items()})
        for name in ('fx', 'fy', 'mz', 'transition_x', 'theta'):
            assert getattr(one, name)[0] == getattr(whole, name)[i], name   # bit for bit
    np.testing.assert_allclose(vector.fx, whole.fx, rtol=1e-11, atol=1e-8)
    empty = evaluate_brush(P, vx=np.zeros(0), slip=np.zeros(0), alpha=np.zeros(0),
                           fz=np.zeros(0), path='scalar')
    assert empty.fx.shape == (0,)
    with pytest.raises(ValueError, match='path'):
        evaluate_brush(P, vx=1.0, slip=0.0, alpha=0.0, fz=1.0, path='fast')


def test_list_inputs_take_the_same_path_as_arrays() -> None:
    rng = np.random.default_rng(12)
    inputs = random_inputs(rng, 6)
    inputs['fz'][2] = -1.0
    inputs['slip'][3] = np.nan
    from_arrays = evaluate_brush(P, **inputs)
    from_lists = evaluate_brush(P, **{k: v.tolist() for k, v in inputs.items()})
    for name, col in from_arrays.columns().items():
        np.testing.assert_array_equal(getattr(from_lists, name), col, err_msg=name)
    mixed = evaluate_brush(P, vx=[20.0, 10.0], slip=0.01, alpha=[0.0, 0.1], fz=4000.0)
    assert mixed.fx.shape == (2,)
