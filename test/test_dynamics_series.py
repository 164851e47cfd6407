"""``WheelDynamics.evaluate_series`` against the node's own call, ``evaluate`` with one
``Sample`` per computation: random sequences of one wheel (gaps longer than input_timeout,
equal stamps, time going backwards, NaN and infinite inputs, airborne, vx = 0, camber,
stretches out of the property file's range), split into random windows with resets,
input_timeout and mode changes between them; every column, dtype and key order, the
``transient_status``, the wheel's state and counters and the node's diagnostics bit for bit,
for the brush and for Magic Formula files (with relaxation data, MF 5.2 PTX/PTY, without
relaxation data, a file whose scalar back end raises). And: wheels are independent (the
timer policy's calls with several wheels give each wheel its series' values)."""

from __future__ import annotations

import copy
import dataclasses
import math
import random
import struct
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from tyre_ros.core import transient
from tyre_ros.core.conventions import ALPHA_LIMIT, Status
from tyre_ros.core.dynamics_state import WheelDynamics
from tyre_ros.core.models import TyreModel
from tyre_ros.core.params import BrushParams
from tyre_ros.core.sync import Sample
from tyre_ros.core.tir import load_tir, parse_tir

REPO = Path(__file__).resolve().parents[1]
CONFIG_TIR = REPO / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir'
PAC2002_TIR = REPO.parent / 'shared' / 'refdata' / 'tir' / 'Sedan_Pac02Tire.tir'
T0 = 1_700_000_000 * 10**9   # a system-clock time [ns]
Columns = dict[str, npt.NDArray[Any]]


def _tir_without(*keys: str) -> Any:
    text = CONFIG_TIR.read_text()
    return parse_tir('\n'.join(line for line in text.splitlines()
                               if not line.startswith(keys)))


def _tir_with(key: str, value: str) -> Any:
    text = CONFIG_TIR.read_text()
    return parse_tir('\n'.join(f'{key} = {value}' if line.split('=')[0].strip() == key
                               else line for line in text.splitlines()))


def _model(name: str) -> TyreModel:
    if name == 'brush':
        return TyreModel('brush', BrushParams())
    if name == 'brush_no_decay':
        return TyreModel('brush', BrushParams(mu_speed_decay=0.0, cpy_load_gradient=0.0))
    if name == 'mf':
        return TyreModel('magic_formula', BrushParams(), load_tir(CONFIG_TIR))
    if name == 'mf_no_relaxation':
        return TyreModel('magic_formula', BrushParams(),
                         _tir_without('LONGITUDINAL_STIFFNESS', 'LATERAL_STIFFNESS'))
    if name == 'mf52':
        if not PAC2002_TIR.exists():
            pytest.skip(f'reference data not available: {PAC2002_TIR}')
        return TyreModel('magic_formula', BrushParams(), load_tir(PAC2002_TIR))
    if name == 'mf_raising':  # exp(PKX3 dfz) overflows in Python at large loads
        return TyreModel('magic_formula', BrushParams(), _tir_with('PKX3', '3'))
    raise AssertionError(name)


# --- the reference: one evaluate call per sample --------------------------------------------

def _result_columns(result: Any) -> Columns:
    """What the replay takes of a result (engine._evaluate_dynamics), and transient_status."""
    return {**result.columns(), **result.patch_columns(), 'mx': np.asarray(result.mx),
            'my': np.asarray(result.my), 'status': np.asarray(result.status),
            'transient_status': np.asarray(result.transient_status)}


def _one_by_one(dyn: WheelDynamics, model: TyreModel, wheel: str,
                seq: dict[str, list[Any]]) -> list[Columns]:
    return [_result_columns(dyn.evaluate(model, [Sample(wheel, *values)]))
            for values in zip(seq['t'], seq['v'], seq['s'], seq['a'], seq['f'], seq['c'],
                              strict=True)]


def _concat(rows: list[Columns]) -> Columns:
    return {key: np.concatenate([r[key] for r in rows]) for key in rows[0]}


def _series(dyn: WheelDynamics, model: TyreModel, wheel: str,
            seq: dict[str, list[Any]]) -> Columns:
    """``evaluate_series_result``'s columns, checked against ``evaluate_series``'s (a copy
    of the state runs it: both must agree, and the state goes on from the first)."""
    twin = copy.deepcopy(dyn)
    args = (model, wheel, seq['t'], seq['v'], seq['s'], seq['a'], seq['f'], seq['c'])
    result = dyn.evaluate_series_result(*args)
    cols = _result_columns(result)
    data, patch_keys = twin.evaluate_series(*args)
    assert patch_keys == tuple(result.patch_columns())
    _assert_same_columns(data, {k: v for k, v in cols.items() if k != 'transient_status'},
                         'evaluate_series')
    _assert_same_dynamics(twin, dyn, 'evaluate_series')
    return cols


def _assert_same_columns(got: Columns, want: Columns, where: str) -> None:
    assert list(got) == list(want), where
    for key, col in want.items():
        g = got[key]
        assert g.dtype == col.dtype and g.shape == col.shape, f'{where}: {key}'
        if g.tobytes() != col.tobytes():
            bad = [i for i in range(col.size) if g[i:i + 1].tobytes() != col[i:i + 1].tobytes()]
            raise AssertionError(f'{where}: {key} differs at {bad[:5]}: {g[bad[:5]]!r} != '
                                 f'{col[bad[:5]]!r}')


def _bits(value: Any) -> Any:
    return (type(value), struct.pack('<d', value)) if isinstance(value, float) else (
        type(value), value)


def _assert_same_dynamics(a: WheelDynamics, b: WheelDynamics, where: str) -> None:
    assert a.resets == b.resets and a.mode == b.mode, where
    for name, wa in a.wheels.items():
        wb = b.wheels[name]
        for f in dataclasses.fields(wa):
            va, vb = getattr(wa, f.name), getattr(wb, f.name)
            assert _bits(va) == _bits(vb), f'{where}: wheel {name} {f.name}: {va!r} != {vb!r}'
        assert a.summary(name) == b.summary(name), where


# --- random sequences -----------------------------------------------------------------------

_REGIMES = ('normal', 'normal', 'normal', 'out_of_range', 'airborne', 'standstill', 'slow',
            'heavy', 'invalid', 'reverse')


def _sequence(rng: random.Random, n: int, timeout_ns: int, t_start: int) -> dict[str, list[Any]]:
    """n samples of one wheel: stretches of regimes and single odd samples."""
    seq: dict[str, list[Any]] = {k: [] for k in 'tvsafc'}
    t = t_start
    regime = 'normal'
    for _ in range(n):
        if rng.random() < 0.06:
            regime = rng.choice(_REGIMES)
        r = rng.random()
        if r < 0.05:
            step = 0                                       # an equal stamp
        elif r < 0.08:
            step = -rng.randint(1, 20_000_000)             # time goes backwards
        elif r < 0.11:
            step = timeout_ns + rng.randint(1, timeout_ns)  # a gap
        elif r < 0.12:
            step = timeout_ns                              # not yet a gap
        else:
            step = rng.choice((1_000_000, 2_000_000, 2_000_001, 10_000_000, 40_000_000))
        t += step
        v = rng.uniform(3.0, 40.0)
        s = rng.uniform(-0.15, 0.15) * rng.choice((0.01, 0.1, 1.0))
        a = rng.uniform(-0.2, 0.2) * rng.choice((0.01, 0.1, 1.0))
        f = rng.uniform(1500.0, 7000.0)
        c = rng.uniform(-0.08, 0.08)
        if regime == 'out_of_range':  # the Magic Formula flags these (finite forces)
            pick = rng.randrange(4)
            if pick == 0:
                c = rng.choice((0.2, -0.3))
            elif pick == 1:
                f = rng.uniform(10_500.0, 14_000.0)
            elif pick == 2:
                s = rng.choice((1.6, 3.0, -0.99))
            else:
                f = rng.uniform(10.0, 90.0)
        elif regime == 'airborne':
            f = rng.choice((0.0, -50.0, -0.0, rng.uniform(0.0, 300.0)))
        elif regime == 'standstill':
            v = rng.choice((0.0, -0.0, 0.0, 1e-3))
        elif regime == 'slow':
            v = rng.uniform(-1.2, 1.2)
        elif regime == 'heavy':
            f = rng.choice((4e5, 1e6, 3e7, 1e12))
        elif regime == 'reverse':
            v = -v
        elif regime == 'invalid':
            pick = rng.randrange(5)
            if pick == 0:
                s = rng.choice((math.nan, -1.5, math.inf))
            elif pick == 1:
                a = rng.choice((math.nan, ALPHA_LIMIT, -2.0))
            elif pick == 2:
                f = rng.choice((math.nan, -math.inf))
            elif pick == 3:
                v = rng.choice((math.nan, math.inf, 2e3))
            else:
                c = rng.choice((math.nan, math.inf, 2.0))
        if rng.random() < 0.03:  # a single odd sample inside any stretch
            key = rng.choice('vsafc')
            value = rng.choice((math.nan, 0.0, -1.0, 1e-300, 5e-324))
            v, s, a, f, c = [value if k == key else x for k, x in zip('vsafc', (v, s, a, f, c),
                                                                         strict=True)]
        for key, x in zip('tvsafc', (t, v, s, a, f, c), strict=True):
            seq[key].append(x)
    return seq


def _windows(rng: random.Random, n: int) -> list[tuple[int, int]]:
    cuts = sorted(rng.sample(range(1, n), k=min(n - 1, rng.randint(0, 8))))
    bounds = [0, *cuts, n]
    return list(zip(bounds[:-1], bounds[1:], strict=True))


def _between_windows(rng: random.Random, dyns: tuple[WheelDynamics, ...]) -> None:
    """What may happen between two windows of a stream: the same to both dynamics."""
    r = rng.random()
    for dyn in dyns:
        if r < 0.15:
            dyn.reset()
        elif r < 0.25:
            dyn.input_timeout = 0.02 if dyn.input_timeout > 0.03 else 0.3
        elif r < 0.3:
            dyn.set_mode('steady')
            dyn.set_mode('relaxation')


MODELS = ['brush', 'brush_no_decay', 'mf', 'mf_no_relaxation', 'mf52', 'mf_raising']


@pytest.mark.parametrize('name', MODELS)
def test_series_equals_one_evaluate_per_sample(name: str) -> None:
    model = _model(name)
    rng = random.Random(f'series-{name}')
    cases = 14 if name.startswith('mf_') else 24
    for case in range(cases):
        timeout = rng.choice((0.05, 0.5))
        ref = WheelDynamics(['fl', 'rr'], 'relaxation', timeout)
        dyn = WheelDynamics(['fl', 'rr'], 'relaxation', timeout)
        seq = _sequence(rng, rng.randint(1, 400), int(timeout * 1e9), T0)
        for w, (lo, hi) in enumerate(_windows(rng, len(seq['t']))):
            part = {k: v[lo:hi] for k, v in seq.items()}
            where = f'{name} case {case} window {w} [{lo}:{hi}]'
            want = _concat(_one_by_one(ref, model, 'fl', part))
            got = _series(dyn, model, 'fl', part)
            _assert_same_columns(got, want, where)
            _assert_same_dynamics(dyn, ref, where)
            _between_windows(rng, (ref, dyn))


def test_the_sequences_reach_every_rule() -> None:
    """The random sequences above hold every case the brief names (so the comparisons are
    about them): starts, gaps, time backwards, equal stamps, invalid samples, the held
    codes, statuses out of range and of invalid inputs, airborne and standstill."""
    model = _model('mf')
    rng = random.Random('series-mf')
    dyn = WheelDynamics(['fl'], 'relaxation', 0.05)
    codes: set[int] = set()
    statuses: set[int] = set()
    airborne = standstill = 0
    for _ in range(6):
        seq = _sequence(rng, 400, 50_000_000, T0)
        cols = _series(dyn, model, 'fl', seq)
        codes |= set(cols['transient_status'].tolist())
        statuses |= set(cols['status'].tolist())
        ok = cols['status'] == 0
        airborne += int(np.count_nonzero(ok & (np.asarray(seq['f']) <= 0.0)))
        standstill += int(np.count_nonzero(ok & (np.asarray(seq['v']) == 0.0)))
        dyn.reset()
    w = dyn.wheels['fl']
    assert w.gaps and w.time_backwards and w.steady_starts > 6
    assert {transient.TransientStatus.UPDATED, transient.TransientStatus.HELD_DT_ZERO,
            transient.TransientStatus.HELD_STANDSTILL,
            transient.TransientStatus.HELD_INVALID_INPUT} <= codes
    assert {Status.OK, Status.OUT_OF_RANGE, Status.NAN_INPUT} <= statuses
    assert airborne and standstill


def test_the_raising_file_raises_in_the_scalar_back_end() -> None:
    """``mf_raising`` reaches the fallback of ``evaluate_series`` (its scalar back end raises
    where single calls fall back to numpy), and the single call then differs from the
    scalar rows of its neighbours only where it raised."""
    model = _model('mf_raising')
    entry = transient._model_sigma(model)
    lists = [[20.0, 20.0], [0.01, 0.01], [0.01, 0.01], [4000.0, 1e6], [0.0, 0.0],
             [entry.inflpres] * 2]
    with pytest.raises(ArithmeticError):
        entry.mf_rows(lists)
    lone = entry.mf_eval([[x[1]] for x in lists])
    assert lone.status[0] == Status.NON_FINITE_RESULT
    assert entry.mf_rows([[x[0]] for x in lists]).status[0] == Status.OK


def test_an_empty_series_and_the_errors() -> None:
    """An empty window gives empty columns (those of a single call) and changes nothing;
    bad calls raise ValueError naming the input and leave the state as it was."""
    model = _model('brush')
    dyn = WheelDynamics(['fl'], 'relaxation')
    dyn.evaluate_series(model, 'fl', [T0], [20.0], [0.01], [0.0], [4000.0])
    before = [_bits(x) for x in dataclasses.astuple(dyn.wheels['fl'])]
    for m in (model, _model('mf')):
        ref = _result_columns(WheelDynamics(['fl'], 'relaxation').evaluate(
            m, [Sample('fl', T0, 20.0, 0.0, 0.0, 4000.0)]))
        empty = _series(dyn, m, 'fl', {k: [] for k in 'tvsafc'})
        assert list(empty) == list(ref)
        assert all(v.shape == (0,) and v.dtype == ref[k].dtype for k, v in empty.items())
    with pytest.raises(ValueError, match='wheel'):
        dyn.evaluate_series(model, 'xx', [T0], [20.0], [0.0], [0.0], [4000.0])
    with pytest.raises(ValueError, match='speed'):
        dyn.evaluate_series(model, 'fl', [T0, T0], [20.0], [0.0], [0.0], [4000.0])
    with pytest.raises(ValueError, match='t_ns'):
        dyn.evaluate_series(model, 'fl', [1.5], [20.0], [0.0], [0.0], [4000.0])
    steady = WheelDynamics(['fl'], 'steady')
    with pytest.raises(ValueError, match='relaxation'):
        steady.evaluate_series(model, 'fl', [T0], [20.0], [0.0], [0.0], [4000.0])
    assert [_bits(x) for x in dataclasses.astuple(dyn.wheels['fl'])] == before


def test_arrays_and_scalar_camber_are_accepted() -> None:
    """The stream hands numpy columns: int64 stamps, float64 values, camber as a number."""
    model = _model('mf')
    rng = random.Random(3)
    seq = _sequence(rng, 200, 500_000_000, T0)
    seq['c'] = [0.01] * len(seq['t'])
    ref = WheelDynamics(['fl'], 'relaxation')
    want = _concat(_one_by_one(ref, model, 'fl', seq))
    dyn = WheelDynamics(['fl'], 'relaxation')
    got = _result_columns(dyn.evaluate_series_result(
        model, 'fl', np.asarray(seq['t'], dtype=np.int64),
        *(np.asarray(seq[k], dtype=np.float64) for k in 'vsaf'), camber=0.01))
    _assert_same_columns(got, want, 'arrays')
    _assert_same_dynamics(dyn, ref, 'arrays')


@pytest.mark.parametrize('name', ['brush', 'mf'])
@pytest.mark.parametrize('n_wheels', [4, 8])
def test_wheels_are_independent(name: str, n_wheels: int) -> None:
    """Calls with several wheels (the timer policy: the fresh wheels of a tick, one stamp)
    give each wheel the values of its single-sample calls, so of its series (up to 8 wheels,
    the scalar path of the steady models)."""
    model = _model(name)
    rng = random.Random(f'timer-{name}-{n_wheels}')
    wheels = [f'w{k}' for k in range(n_wheels)]
    batch = WheelDynamics(wheels, 'relaxation', 0.05)
    per_wheel = WheelDynamics(wheels, 'relaxation', 0.05)
    # one random sequence per wheel gives the values; the ticks give the stamps
    seqs = {w: _sequence(rng, 300, 50_000_000, T0) for w in wheels}
    mine: dict[str, list[int]] = {w: [] for w in wheels}   # each wheel's sample indices
    rows: dict[str, list[Columns]] = {w: [] for w in wheels}
    stamps: dict[str, list[int]] = {w: [] for w in wheels}
    t = T0
    for _ in range(300):
        t += rng.choice((10_000_000, 10_000_000, 20_000_000, 0, -5_000_000, 80_000_000))
        fresh = [w for w in wheels if rng.random() < 0.7 and len(mine[w]) < 300]
        rng.shuffle(fresh)
        if not fresh:
            continue
        samples = []
        for w in fresh:
            i = len(mine[w])
            mine[w].append(i)
            stamps[w].append(t)
            s = seqs[w]
            samples.append(Sample(w, t, s['v'][i], s['s'][i], s['a'][i], s['f'][i],
                                  s['c'][i]))
        cols = _result_columns(batch.evaluate(model, samples))
        for k, w in enumerate(fresh):
            rows[w].append({key: col[k:k + 1] for key, col in cols.items()})
        if rng.random() < 0.02:
            batch.reset()
            for w in wheels:   # a reset splits every wheel's series at this point
                _flush(per_wheel, model, w, seqs[w], mine[w], stamps[w], rows[w])
            per_wheel.reset()
    for w in wheels:
        _flush(per_wheel, model, w, seqs[w], mine[w], stamps[w], rows[w])
    _assert_same_dynamics(per_wheel, batch, f'{name} {n_wheels} wheels')


def _flush(dyn: WheelDynamics, model: TyreModel, wheel: str, seq: dict[str, list[Any]],
           mine: list[int], stamps: list[int], rows: list[Columns]) -> None:
    """The series of a wheel's samples gathered since the last flush, against its rows of
    the batched calls."""
    if not rows:
        return
    n = len(rows)
    idx = mine[-n:]
    part = {'t': stamps[-n:], **{k: [seq[k][i] for i in idx] for k in 'vsafc'}}
    _assert_same_columns(_series(dyn, model, wheel, part), _concat(rows), f'{wheel} {idx[0]}')
    rows.clear()
