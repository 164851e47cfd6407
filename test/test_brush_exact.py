"""``core.brush_exact.evaluate_scalar_exact`` = ``evaluate_brush(path='scalar')`` bit for bit
(every float output, regime and status), on hostile inputs and random valid parameters."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tyre_ros.core import BrushParams, evaluate_brush
from tyre_ros.core.brush_exact import evaluate_scalar_exact
from tyre_ros.core.params import BRUSH_SCHEMA

_HOSTILE = [0.0, -0.0, 1e-300, -1e-300, 5e-324, 1e300, -1e300, math.inf, -math.inf,
            math.nan, 1.0, -1.0, 0.5 * math.pi, -0.5 * math.pi, 1e3, 1e6, 1e7, 2e7,
            -1.0000000000000002, 1.5707963267948963]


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
    ref = evaluate_brush(p, vx=np.asarray(vx, float), slip=np.asarray(s, float),
                         alpha=np.asarray(a, float), fz=np.asarray(fz, float), path='scalar')
    got = evaluate_scalar_exact(p, vx, s, a, fz)
    assert got is not None
    for name in ref._fields:
        assert np.asarray(getattr(got, name)).tobytes() == \
            np.asarray(getattr(ref, name)).tobytes(), name
        assert np.asarray(getattr(got, name)).dtype == np.asarray(getattr(ref, name)).dtype


@settings(max_examples=500, deadline=None)
@given(p=params(), rows=st.lists(st.tuples(_floats(-60, 60), _floats(-1.2, 1.5),
                                           _floats(-1.6, 1.6), _floats(-500, 12000)),
                                 min_size=1, max_size=40))
def test_exact_vector_equals_scalar_path(p, rows) -> None:
    vx, s, a, fz = (list(c) for c in zip(*rows, strict=True))
    _same(p, vx, s, a, fz)


def test_exact_vector_on_a_dense_grid() -> None:
    rng = np.random.default_rng(3)
    n = 20000
    vx = rng.uniform(-40, 40, n)
    s = rng.uniform(-1.0, 1.0, n)
    a = rng.uniform(-0.6, 0.6, n)
    fz = rng.uniform(-200, 9000, n)
    s[::97] = 0.0
    a[::89] = 0.0
    fz[::83] = 0.0
    _same(BrushParams(), vx, s, a, fz)
    _same(dataclasses.replace(BrushParams(), mu_speed_decay=0.0), vx, s, a, fz)


def test_empty() -> None:
    got = evaluate_scalar_exact(BrushParams(), [], [], [], [])
    assert got is not None and got.fx.size == 0
