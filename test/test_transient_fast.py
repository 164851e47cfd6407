"""The fast paths of ``step_transient`` (the brush's wheel-by-wheel steady rows, the Magic
Formula's direct back-end call) against the step as it was written before them, kept here
verbatim as ``reference_step``: bit for bit equal results and states on random 1-4-wheel
calls, valid and invalid inputs, both models, every ``path`` and input form."""

from __future__ import annotations

import math
import random
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from tyre_ros.core.conventions import ALPHA_LIMIT
from tyre_ros.core.models import TyreModel
from tyre_ros.core.params import BrushParams
from tyre_ros.core.tir import load_tir
from tyre_ros.core.transient import (
    TransientResult,
    TransientState,
    TransientStatus,
    _check_path,
    _columns,
    _model_sigma,
    step_transient,
)

ArrayLike = npt.ArrayLike
FloatArray = npt.NDArray[np.float64]
_NAN = math.nan
_new_state = tuple.__new__
CONFIG_TIR = Path(__file__).resolve().parents[1] / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir'


# --- the reference: step_transient before the fast paths (verbatim) -------------------------

def reference_step(model: TyreModel, state: TransientState, *, dt: ArrayLike, vx: ArrayLike,
                   slip: ArrayLike, alpha: ArrayLike, fz: ArrayLike,
                   camber: ArrayLike = 0.0, pressure: ArrayLike | None = None,
                   path: str = 'auto') -> tuple[TransientResult, TransientState]:
    """The step as written before the brush fast path (kept verbatim as the reference)."""
    _check_path(path)
    e = _model_sigma(model)
    sigma_fn, inflpres, mf, check_p, stiffness, cx, cy = e[:7]
    press_in: Any = inflpres if pressure is None else pressure
    cols, shape = _columns(state, (dt, vx, slip, alpha, fz, camber, press_in))
    s0_l, t0_l, dt_l, vx_l, s_l, a_l, fz_l, cam_l, pr_l = cols
    n = len(s0_l)
    isfinite, tan, atan, exp = math.isfinite, math.tan, math.atan, math.exp
    lim = ALPHA_LIMIT
    out: list[float] = []        # per wheel: kappa', tan alpha', alpha', sigma_x, sigma_y
    flags: dict[int, int] = {}   # wheel -> TransientStatus, where not UPDATED
    eval_s: list[float] = []     # where the steady model is evaluated
    eval_a: list[float] = []
    i = -1
    for y, t, d, v, s, al, f in zip(s0_l, t0_l, dt_l, vx_l, s_l, a_l, fz_l, strict=True):
        i += 1
        # x - x is 0 for a finite x and NaN for NaN or +-inf: one test for four inputs
        ok = v - v + s - s + al - al + f - f == 0.0 and s >= -1.0 and -lim < al < lim
        if not ok:
            sx, sy, code = _NAN, _NAN, 2
        elif stiffness is not None:  # the brush, inlined
            kx, ky, a = stiffness(v, y, t, f)
            sx, sy, code = kx / cx, ky / cy, 0
            if not (isfinite(sx) and isfinite(sy)):  # NaN: cannot evaluate, or beyond domain
                sx, sy, code = _NAN, _NAN, 2
            else:
                if sx < a:
                    sx = a
                if sy < a:
                    sy = a
        else:
            cam, pr = cam_l[i], pr_l[i]
            ok = isfinite(cam) and isfinite(pr) and (pr > 0.0 or not check_p)
            if ok:
                sx, sy, code = sigma_fn(v, y, t, f, cam, pr)
            else:
                sx, sy, code = _NAN, _NAN, 2
        if code == 2:  # the model cannot evaluate these inputs: it says why
            flags[i] = TransientStatus.HELD_INVALID_INPUT
            ap = atan(t)
            out += (y, t, ap, sx, sy)
            if ok:  # a load the brush cannot take: evaluated at the kept state
                eval_s.append(y)
                eval_a.append(ap)
            else:
                eval_s.append(s)
                eval_a.append(al)
            continue
        if d > 0.0 and v != 0.0 and d < math.inf:
            x = abs(v) * d
            y = s + (y - s) * exp(-x / sx) if sx > 0.0 else s
            if y < -1.0:  # rounding guard: y is a convex combination of two valid slips
                y = -1.0
            ta = tan(al)
            t = ta + (t - ta) * exp(-x / sy) if sy > 0.0 else ta
            if code:
                flags[i] = TransientStatus.STEADY_NO_RELAXATION
        elif not isfinite(d):
            flags[i] = TransientStatus.HELD_DT_NOT_FINITE
        elif d < 0.0:
            flags[i] = TransientStatus.HELD_NEGATIVE_DT
        elif d == 0.0:
            flags[i] = TransientStatus.HELD_DT_ZERO
        else:
            flags[i] = TransientStatus.HELD_STANDSTILL
        ap = atan(t)
        out += (y, t, ap, sx, sy)
        eval_s.append(y)
        eval_a.append(ap)
    pressure_arg: Any = None if pressure is None else pr_l
    if shape == (n,):
        steady = model.evaluate(vx=vx_l, slip=eval_s, alpha=eval_a, fz=fz_l, camber=cam_l,
                                pressure=pressure_arg, path=path)
    else:
        def shaped(values: list[float]) -> FloatArray:
            return np.array(values, dtype=np.float64).reshape(shape)

        steady = model.evaluate(vx=shaped(vx_l), slip=shaped(eval_s), alpha=shaped(eval_a),
                                fz=shaped(fz_l), camber=shaped(cam_l),
                                pressure=None if pressure is None else shaped(pr_l),
                                path=path)
    model_status = steady.status
    if model_status.tobytes().strip(b'\x00'):  # any non-zero status (cheapest test)
        # the model is the judge of its inputs: where it gives NaN forces for a wheel that
        # passed the checks above (a domain limit of its own), that wheel keeps its state
        fx_flat = steady.fx.ravel().tolist()
        for i in np.flatnonzero(model_status.ravel()).tolist():
            if flags.get(i) != TransientStatus.HELD_INVALID_INPUT and not isfinite(fx_flat[i]):
                flags[i] = TransientStatus.HELD_INVALID_INPUT
                out[5 * i:5 * i + 5] = (s0_l[i], t0_l[i], atan(t0_l[i]), _NAN, _NAN)
    table = np.array(out, dtype=np.float64).reshape(n, 5).T
    status = np.zeros(n, dtype=np.uint8)
    for i, code in flags.items():
        status[i] = code
    if shape != (n,):
        table = table.reshape((5, *shape))
        status = status.reshape(shape)
    new = table[:2].copy()
    result = TransientResult(steady, table[0], table[2], table[3], table[4], status)
    return result, _new_state(TransientState, (new[0], new[1]))


# --- random calls ---------------------------------------------------------------------------

_SPECIAL = (_NAN, math.inf, -math.inf)


def _value(rng: random.Random, key: str) -> Any:
    """One input value: mostly typical, sometimes at or beyond a limit, rarely an int."""
    r = rng.random()
    if r < 0.04:
        return rng.choice(_SPECIAL)
    typical = {
        'dt': lambda: rng.choice((0.002, 0.01, 0.05, 1.0)),
        'vx': lambda: rng.uniform(-40.0, 40.0),
        'slip': lambda: rng.uniform(-0.3, 0.3) * rng.choice((0.01, 0.1, 1.0)),
        'alpha': lambda: rng.uniform(-0.3, 0.3) * rng.choice((0.01, 0.1, 1.0)),
        'fz': lambda: rng.uniform(500.0, 8000.0),
        'camber': lambda: rng.uniform(-0.1, 0.1),
        'pressure': lambda: rng.uniform(1.5e5, 3.0e5),
    }[key]
    if r < 0.12:  # limits and the values a step must handle
        return rng.choice({
            'dt': (0.0, -0.01, 0, 5e-324),
            'vx': (0.0, 0, 1e-300, 1e9),
            'slip': (-1.0, -1.5, 0.0, 0, 5e-324, 2.0, 1e12),
            'alpha': (0.0, ALPHA_LIMIT, -ALPHA_LIMIT, 1.5, 2),
            'fz': (0.0, -100.0, 0, 1e6, 1e12, 1e-300),
            'camber': (0.0, 1.0, 2),
            'pressure': (0.0, -1.0, 1e9),
        }[key])
    return typical()


def _column(rng: random.Random, key: str, n: int) -> Any:
    """An input in one of the forms a caller may pass: list, array, scalar."""
    form = rng.random()
    if form < 0.15:
        return _value(rng, key)
    values = [_value(rng, key) for _ in range(n)]
    if form < 0.3 and all(not isinstance(v, int) for v in values):
        return np.array(values, dtype=np.float64)
    return values


def _same(a: Any, b: Any) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _assert_identical(new: tuple[TransientResult, TransientState],
                      ref: tuple[TransientResult, TransientState], where: str) -> None:
    (r1, s1), (r2, s2) = new, ref
    c1, c2 = r1.columns(), r2.columns()
    assert list(c1) == list(c2), where
    for key in c1:
        assert _same(c1[key], c2[key]), f'{where}: {key} {c1[key]!r} != {c2[key]!r}'
    assert _same(r1.status, r2.status), where
    assert _same(r1.transient_status, r2.transient_status), where
    assert type(r1.steady) is type(r2.steady), where
    for field in ('fx', 'fy', 'mz', 'mx', 'my'):
        assert _same(getattr(r1, field), getattr(r2, field)), f'{where}: {field}'
    assert _same(s1.slip, s2.slip) and _same(s1.tan_alpha, s2.tan_alpha), where
    # no shared memory between the result and the state
    assert not np.shares_memory(s1.slip, r1.slip_transient), where


@pytest.fixture(scope='module')
def models() -> dict[str, TyreModel]:
    return {'brush': TyreModel('brush', BrushParams()),
            'magic_formula': TyreModel('magic_formula', BrushParams(), load_tir(CONFIG_TIR))}


@pytest.mark.parametrize('kind', ['brush', 'magic_formula'])
@pytest.mark.parametrize('path', ['auto', 'scalar', 'vector'])
def test_fast_paths_equal_the_reference_bit_for_bit(kind: str, path: str,
                                                    models: dict[str, TyreModel]) -> None:
    model = models[kind]
    rng = random.Random(f'{kind}-{path}')
    for case in range(400):
        n = rng.randint(1, 4)
        state = TransientState.rest(n)
        with_pressure = kind == 'magic_formula' and rng.random() < 0.5
        for step in range(4):  # a few chained steps: the states the node carries
            inputs = {key: _column(rng, key, n)
                      for key in ('dt', 'vx', 'slip', 'alpha', 'fz', 'camber')}
            if with_pressure:
                inputs['pressure'] = _column(rng, 'pressure', n)
            new = step_transient(model, state, path=path, **inputs)
            ref = reference_step(model, state, path=path, **inputs)
            _assert_identical(new, ref, f'case {case} step {step}: {inputs!r} {state!r}')
            state = new[1]


@pytest.mark.parametrize('kind', ['brush', 'magic_formula'])
def test_fast_paths_with_list_states_and_other_shapes(kind: str,
                                                      models: dict[str, TyreModel]) -> None:
    model = models[kind]
    rng = random.Random(kind)
    for case in range(200):
        n = rng.randint(1, 4)
        state: Any = TransientState([rng.uniform(-0.2, 0.2) for _ in range(n)],
                                    [rng.choice((0, 0.0, rng.uniform(-0.2, 0.2)))
                                     for _ in range(n)])
        inputs = {key: _column(rng, key, n)
                  for key in ('dt', 'vx', 'slip', 'alpha', 'fz', 'camber')}
        _assert_identical(step_transient(model, state, **inputs),
                          reference_step(model, state, **inputs), f'case {case}')
        # a 2-D call (broadcast): the general path
        state2 = TransientState.rest((2, n))  # type: ignore[arg-type]
        _assert_identical(step_transient(model, state2, **inputs),
                          reference_step(model, state2, **inputs), f'2-D case {case}')
    # nine wheels: beyond the scalar path of 'auto'
    state9 = TransientState.rest(9)
    inputs9 = {'dt': 0.01, 'vx': 20.0, 'slip': [0.01 * k for k in range(9)], 'alpha': 0.02,
               'fz': 4000.0}
    for path in ('auto', 'scalar'):
        _assert_identical(step_transient(model, state9, path=path, **inputs9),
                          reference_step(model, state9, path=path, **inputs9), path)


def test_held_codes_are_the_reference_s(models: dict[str, TyreModel]) -> None:
    """Every TransientStatus the brush fast path can give, in one call."""
    model = models['brush']
    state = TransientState(np.array([0.05, 0.05, 0.05, 0.05]), np.array([0.1] * 4))
    cases = [dict(dt=[0.0, -1.0, _NAN, 0.01], vx=[20.0, 20.0, 20.0, 0.0]),
             dict(dt=0.01, vx=20.0, fz=[4000.0, 1e9, _NAN, 0.0])]
    for extra in cases:
        inputs: dict[str, Any] = {'slip': 0.02, 'alpha': 0.01, 'fz': 4000.0, **extra}
        new = step_transient(model, state, **inputs)
        _assert_identical(new, reference_step(model, state, **inputs), repr(inputs))
    codes = set(step_transient(model, state, **{'slip': 0.02, 'alpha': 0.01, 'fz': 4000.0,
                                                **cases[0]})[0].transient_status.tolist())
    assert codes == {TransientStatus.HELD_DT_ZERO, TransientStatus.HELD_NEGATIVE_DT,
                     TransientStatus.HELD_DT_NOT_FINITE, TransientStatus.HELD_STANDSTILL}


def test_bound_scalar_row_is_the_scalar_path() -> None:
    """``brush._scalar`` and ``brush.scalar_row`` are ``scalar_row_fn`` of their parameters,
    row for row, bit for bit (the equations are written once, in ``scalar_row_fn``; the
    scalar path is held to an independent numerical integration in ``test_brush``)."""
    from tyre_ros.core import brush

    rng = random.Random(7)
    for params in (BrushParams(), BrushParams(mu_speed_decay=0.0, cpy_load_gradient=0.0)):
        row = brush.scalar_row_fn(params)
        for _ in range(3000):
            args = tuple(float(_value(rng, key)) for key in ('vx', 'slip', 'alpha', 'fz'))
            assert _same(row(*args), brush._scalar(params, *args)), args
            assert _same(row(*args), brush.scalar_row(params, *args)), args
