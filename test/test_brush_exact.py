"""``core.brush_exact.evaluate_scalar_exact`` = ``evaluate_brush(path='scalar')`` bit for bit
(every float output, regime and status), on hostile inputs and random valid parameters; with
``angles=False`` the same but theta and beta NaN. The scalar path, a Python loop of ``math``
calls sample by sample, is the independent truth."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tyre_ros.core import BrushParams, Status, evaluate_brush
from tyre_ros.core import brush_exact
from tyre_ros.core.brush_exact import evaluate_scalar_exact
from tyre_ros.core.params import BRUSH_SCHEMA

_HOSTILE = [0.0, -0.0, 1e-300, -1e-300, 5e-324, 1e300, -1e300, math.inf, -math.inf,
            math.nan, 1.0, -1.0, 0.5 * math.pi, -0.5 * math.pi, 1e3, 1e6, 1e7, 2e7,
            -1.0000000000000002, 1.5707963267948963]
_ANGLES = ('theta', 'beta')


def _floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.one_of(st.floats(lo, hi), st.sampled_from(_HOSTILE),
                     st.floats(allow_nan=True, allow_infinity=True))


@st.composite
def params(draw: st.DrawFn) -> BrushParams:
    base = BrushParams()
    if draw(st.booleans()):
        return base
    changes = {}
    for spec in BRUSH_SCHEMA:
        if draw(st.integers(0, 3)) == 0:
            lo, hi = spec.minimum, spec.maximum
            value = draw(st.one_of(st.sampled_from([lo, hi, 0.5 * (lo + hi),
                                                    float(spec.default)]),
                                   st.floats(lo, hi)))
            changes[spec.name] = value
    try:
        return BrushParams.from_mapping({**base.as_dict(), **changes})
    except ValueError:
        return base


def _same(p: BrushParams, vx, s, a, fz) -> None:
    """Both variants (every column; the wrench only) against the scalar path."""
    ref = evaluate_brush(p, vx=np.asarray(vx, float), slip=np.asarray(s, float),
                         alpha=np.asarray(a, float), fz=np.asarray(fz, float), path='scalar')
    for angles in (True, False):
        got = evaluate_scalar_exact(p, vx, s, a, fz, angles=angles)
        assert got is not None
        for name in ref._fields:
            mine, theirs = np.asarray(getattr(got, name)), np.asarray(getattr(ref, name))
            assert mine.dtype == theirs.dtype, name
            if not angles and name in _ANGLES:
                assert np.isnan(mine).all(), name
                continue
            assert mine.tobytes() == theirs.tobytes(), (name, angles)


@settings(max_examples=500, deadline=None)
@given(p=params(), rows=st.lists(st.tuples(_floats(-60, 60), _floats(-1.2, 1.5),
                                           _floats(-1.6, 1.6), _floats(-500, 12000)),
                                 min_size=1, max_size=40))
def test_exact_vector_equals_scalar_path(p, rows) -> None:
    vx, s, a, fz = (list(c) for c in zip(*rows, strict=True))
    _same(p, vx, s, a, fz)


def _in(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.one_of(st.floats(lo, hi), st.sampled_from([0.0, -0.0, lo, hi]))


@settings(max_examples=300, deadline=None)
@given(p=params(), rows=st.lists(st.tuples(_in(-60, 60), _in(-1.0, 1.5), _in(-1.5, 1.5),
                                           _in(1.0, 12000)),
                                 min_size=1, max_size=80))
def test_exact_vector_equals_scalar_path_inside_the_domain(p, rows) -> None:
    """Inputs inside the domain and loaded: the common path (no masks, the last guard
    checked at once) where every sample is valid, the detailed one where one is not."""
    vx, s, a, fz = (list(c) for c in zip(*rows, strict=True))
    _same(p, vx, s, a, fz)


@st.composite
def any_params(draw: st.DrawFn) -> BrushParams:
    """Parameters set around the validation (the frozen dataclass's fields overwritten):
    huge, tiny, negative, infinite or NaN; the vertical stiffness positive and the friction
    decay not negative, where the scalar path cannot raise."""
    p = BrushParams()
    wild = st.one_of(st.sampled_from([1e300, -1e300, 1e-300, 5e-324, math.inf, -math.inf,
                                      math.nan, 0.0, -0.0, 1e154, -1e154]),
                     st.floats(allow_nan=True, allow_infinity=True))
    for spec in BRUSH_SCHEMA:
        if draw(st.integers(0, 2)) == 0:
            value = draw(wild)
            if spec.name == 'vertical_stiffness' and not value > 0.0:
                continue
            if spec.name == 'mu_speed_decay' and not value >= 0.0:
                continue
            object.__setattr__(p, spec.name, value)
    return p


@settings(max_examples=300, deadline=None)
@given(p=any_params(), rows=st.lists(st.tuples(_floats(-60, 60), _floats(-1.2, 1.5),
                                               _floats(-1.6, 1.6), _floats(-500, 12000)),
                                     min_size=1, max_size=30))
def test_exact_vector_equals_scalar_path_beyond_the_schema(p, rows) -> None:
    """Outputs that overflow, a last guard whose sum overflows, NaN parameters: still the
    scalar path's bits (and never None here: nothing raises in the scalar path)."""
    vx, s, a, fz = (list(c) for c in zip(*rows, strict=True))
    _same(p, vx, s, a, fz)


def test_a_negative_friction_decay_that_divides_by_zero_gives_none() -> None:
    p = BrushParams()
    object.__setattr__(p, 'mu_speed_decay', -0.5)   # 1 + a_mu |Vs| = 0 at |Vs| = 2
    assert evaluate_scalar_exact(p, [2.0], [1.0], [0.0], [1000.0]) is None
    ref = evaluate_brush(p, vx=[2.0], slip=[1.0], alpha=[0.0], fz=[1000.0], path='scalar')
    assert int(ref.status[0]) == Status.NON_FINITE_RESULT       # the loop's ZeroDivisionError
    ok = evaluate_scalar_exact(p, [3.0], [1.0], [0.0], [1000.0])  # 1 + a_mu |Vs| < 0
    assert ok is not None and int(ok.status[0]) == Status.FRICTION_NOT_POSITIVE
    _same(p, [3.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.1, 0.0], [1000.0, 1000.0, -1.0])


def _grid(n: int, seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    vx = rng.uniform(-40, 40, n)
    s = rng.uniform(-1.0, 1.0, n)
    a = rng.uniform(-0.6, 0.6, n)
    fz = rng.uniform(-200, 9000, n)
    s[::97] = 0.0
    a[::89] = 0.0
    fz[::83] = 0.0
    return vx, s, a, fz


def test_exact_vector_on_a_dense_grid() -> None:
    vx, s, a, fz = _grid(20000, 3)
    _same(BrushParams(), vx, s, a, fz)
    _same(dataclasses.replace(BrushParams(), mu_speed_decay=0.0), vx, s, a, fz)


def test_exact_vector_over_many_chunks() -> None:
    """Chunks that are all valid, chunks with samples outside the domain (a NaN, a slip below
    -1, a speed beyond the domain: their inputs replaced for the computation), with airborne
    or invalid samples (the detailed path) and an empty chunk, in one call."""
    chunk = brush_exact.CHUNK
    n = 5 * chunk + 17
    rng = np.random.default_rng(11)
    vx = rng.uniform(1.0, 40.0, n)
    s = rng.uniform(-0.3, 0.3, n)
    a = rng.uniform(-0.3, 0.3, n)
    fz = rng.uniform(500.0, 8000.0, n)
    c1, c2, c3, c4 = chunk + 5, 2 * chunk + 9, 3 * chunk + 1, 4 * chunk
    s[c1], s[c1 + 3], vx[c1 + 7] = math.nan, -1.5, 2e3          # outside, otherwise valid
    fz[c2], fz[c2 + 1], fz[c2 + 2] = -5.0, 0.0, 2e6             # airborne, load beyond
    s[c3], a[c3 + 1] = -1.0, 0.0                               # locked wheel, no slip angle
    vx[c4:c4 + chunk] = math.inf                               # a chunk all outside
    _same(BrushParams(), vx, s, a, fz)


def test_held_inputs_and_signed_zeros() -> None:
    """Inputs held over runs of samples (libm called once a run), with 0.0 next to -0.0 and
    runs across chunk boundaries: still the scalar path's bits."""
    chunk = brush_exact.CHUNK
    rng = np.random.default_rng(5)
    runs = rng.integers(1, 9, 4000)
    n = int(runs.sum())
    assert n > chunk
    held = {k: np.repeat(v, runs) for k, v in
            {'vx': rng.uniform(-40, 40, runs.size), 's': rng.uniform(-1, 1, runs.size),
             'a': rng.choice([0.0, -0.0, 0.1, -0.1], runs.size),
             'fz': rng.uniform(-100, 9000, runs.size)}.items()}
    held['s'][rng.random(n) < 0.2] = -0.0
    held['s'][rng.random(n) < 0.2] = 0.0
    _same(BrushParams(), held['vx'], held['s'], held['a'], held['fz'])


def test_libm_per_element_with_runs() -> None:
    """``_libm`` is the function per element, with and without runs of repeats."""
    rng = np.random.default_rng(2)
    x = np.repeat(rng.choice([0.0, -0.0, 0.3, -1e-300, math.nan, 1.5], 300),
                  rng.integers(1, 5, 300))
    y = np.repeat(rng.uniform(-2, 2, 40), x.size // 40 + 1)[:x.size]
    y[::7] = -0.0
    for args, fn in (((x,), math.tan), ((x, y), math.atan2), ((y, x), math.atan2),
                     ((y[:10], x[:10]), math.atan2), ((rng.uniform(-1, 1, 500),), math.tan)):
        expect = np.array([fn(*v) for v in zip(*(a.tolist() for a in args), strict=True)])
        assert brush_exact._libm(fn, *args).tobytes() == expect.tobytes()


def test_last_guard_without_the_angles() -> None:
    """``_guard(angles=False)`` = ``isfinite(part + theta + beta + rest)`` computed with the
    angles, on sums that overflow (terms near the largest float) or meet inf and NaN; and
    ``_all_finite`` is false as soon as one output row has a non-finite or huge value."""
    big = [1.7e308, -1.7e308, 8.99e307, 1e300, 2.0 ** 1000, math.inf, -math.inf, math.nan,
           0.0, -0.0, 1.0, 3.0, -3.0, 1e-300]
    part, rest = (np.array(v) for v in zip(*[(x, y) for x in big for y in big], strict=True))
    n = part.size
    rng = np.random.default_rng(4)
    gx, gy, ta, s = (rng.uniform(-2.0, 2.0, n) for _ in range(4))
    gx[::3] = -0.0
    theta = np.array([math.atan2(y, x) for y, x in zip(gy.tolist(), gx.tolist(), strict=True)])
    beta = np.array([math.atan2(y, x) for y, x in zip(ta.tolist(), s.tolist(), strict=True)])
    expect = np.array([math.isfinite(p + t + b + r) for p, t, b, r in
                       zip(part.tolist(), theta.tolist(), beta.tolist(), rest.tolist(),
                           strict=True)])
    air = np.array([math.isfinite(p + t + b) for p, t, b in
                    zip(part.tolist(), theta.tolist(), beta.tolist(), strict=True)])
    assert not expect.all() and expect.any()
    for angles in (True, False):
        with np.errstate(all='ignore'):   # as evaluate_scalar_exact calls it
            got = brush_exact._guard(part, rest, gx, gy, ta, s, theta, beta, angles)
            got_air = brush_exact._guard(part, None, gx, gy, ta, s, theta, beta, angles)
        assert (got == expect).all(), angles
        assert (got_air == air).all(), angles
    table = rng.uniform(-1e3, 1e3, (13, 50))
    assert brush_exact._all_finite(table, True) and brush_exact._all_finite(table, False)
    for row in range(13):
        for value in (math.inf, math.nan, 1e200):
            bad = table.copy()
            bad[row, 7] = value
            assert not brush_exact._all_finite(bad, True), (row, value)
            angle = row in (brush_exact._THETA, brush_exact._BETA)
            assert brush_exact._all_finite(bad, False) == angle, (row, value)


def test_empty() -> None:
    for angles in (True, False):
        got = evaluate_scalar_exact(BrushParams(), [], [], [], [], angles=angles)
        assert got is not None and got.fx.size == 0 and got.status.size == 0
