"""``engine._evaluate_dynamics`` (runs of calls through ``WheelDynamics.evaluate_series``)
against the call-by-call replay it replaced (``_reference_evaluate_dynamics`` below, the old
function verbatim): random sequences of node computations for several wheels (timer-like
calls of every fresh wheel, single-wheel calls, both mixed, more than 8 wheels a call),
gaps longer than input_timeout, time going backwards, equal stamps, invalid samples (NaN,
negative and huge loads, slip and slip angle out of range), ``~/reset_dynamics`` marks,
segments switching between steady and relaxation, changing input_timeout and the model,
for the brush and Magic Formula files (the config file through ``magic_formula.tir_file``,
and a file whose scalar back end raises), and calls that raise. Every output array (the
WheelReplay's inputs, indices, every column of every result, the notes) bit for bit. And
``run_replay`` on bags (timer, all_inputs, resets) with either function."""

from __future__ import annotations

import math
import random
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from tyre_ros.core import transient
from tyre_ros.core.conventions import ALPHA_LIMIT
from tyre_ros.core.dynamics_state import WheelDynamics
from tyre_ros.core.sync import Sample
from tyre_ros.replay import engine
from tyre_ros.replay.engine import ColumnResult, Segment, WheelReplay

REPO = Path(__file__).resolve().parents[1]
CONFIG_TIR = REPO / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir'
T0 = 1_700_000_000 * 10**9
MARK = 4321.0625   #: a load the raising tests' dynamics raise for


# --- the reference: the call-by-call function this module replaced (verbatim) ---------------

def _reference_evaluate_dynamics(wheels, samples, calls, reset_marks, segments, out,
                                 notes=None) -> None:
    dynamics = WheelDynamics(wheels, 'steady', float(segments[0].values['input_timeout']))
    relaxed = {g.index for g in segments if g.values.get('dynamics') == 'relaxation'}
    counts: dict[tuple[str, int], int] = {}
    for s, g in samples:
        if g in relaxed:
            counts[(s.wheel, g)] = counts.get((s.wheel, g), 0) + 1
    position = dict.fromkeys(wheels, 0)   # next index of each wheel in its WheelReplay
    store: dict[tuple[str, int], tuple[dict[str, npt.NDArray[Any]], npt.NDArray[np.intp],
                                       tuple[str, ...]]] = {}
    filled: dict[tuple[str, int], int] = {}
    failed = 0
    current = -1
    r_i = 0
    bounds = [*calls, len(samples)]
    for k, start in enumerate(calls):
        batch = samples[start:bounds[k + 1]]
        seg = batch[0][1]
        while r_i < len(reset_marks) and reset_marks[r_i] <= start:
            dynamics.reset()
            r_i += 1
        for g in range(current + 1, seg + 1):   # every change in between, in order
            dynamics.set_mode(str(segments[g].values.get('dynamics', 'steady')))
            dynamics.input_timeout = float(segments[g].values['input_timeout'])
        current = max(current, seg)
        mine: list[Sample] = [s for s, _ in batch]
        if seg not in relaxed:
            for s in mine:
                position[s.wheel] += 1
            continue
        try:
            result = dynamics.evaluate(segments[seg].model, mine)
        except Exception:  # as the node: nothing published for this call, state unchanged
            failed += 1
            for s in mine:
                position[s.wheel] += 1
            continue
        cols = {**result.columns(), **result.patch_columns(),
                'mx': np.asarray(result.mx), 'my': np.asarray(result.my),
                'status': np.asarray(result.status)}
        for i, s in enumerate(mine):
            key = (s.wheel, seg)
            entry = store.get(key)
            if entry is None:
                n = counts[key]
                entry = ({name: np.empty(n, dtype=np.asarray(col).dtype)
                          for name, col in cols.items()},
                         np.empty(n, dtype=np.intp), tuple(result.patch_columns()))
                store[key] = entry
                filled[key] = 0
            arrays, idx, _ = entry
            j = filled[key]
            for name, col in cols.items():
                arrays[name][j] = col[i]
            idx[j] = position[s.wheel]
            filled[key] = j + 1
            position[s.wheel] += 1
    for (wheel, seg_i), (arrays, idx, patch_keys) in store.items():
        n = filled[(wheel, seg_i)]
        out[wheel].results.append((idx[:n], ColumnResult(
            {name: a[:n] for name, a in arrays.items()}, patch_keys)))
    if failed and notes is not None:
        notes.append(f'{failed} computation(s) raised in the model: nothing published for '
                     'them, as the node does')


# --- comparison -----------------------------------------------------------------------------

def _same_array(a: Any, b: Any, where: str) -> None:
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape, where
    if a.tobytes() != b.tobytes():   # raw bytes: NaN payloads and signed zeros included
        bad = np.flatnonzero(a.reshape(-1).view(np.uint8).reshape(a.size, -1)
                             != b.reshape(-1).view(np.uint8).reshape(b.size, -1))
        raise AssertionError(f'{where}: differs at bytes {bad[:5]}: {a!r} != {b!r}')


def _same_result(a: Any, b: Any, where: str) -> None:
    assert type(a) is type(b), where
    ca, cb = a.columns(), b.columns()
    assert list(ca) == list(cb), where
    for name in cb:
        _same_array(ca[name], cb[name], f'{where} {name}')
    pa, pb = a.patch_columns(), b.patch_columns()
    assert list(pa) == list(pb), where
    for name in pb:
        _same_array(pa[name], pb[name], f'{where} patch {name}')
    for name in ('fx', 'fy', 'mz', 'mx', 'my', 'status'):
        _same_array(getattr(a, name), getattr(b, name), f'{where} .{name}')


def _same_wheels(got: dict[str, WheelReplay], want: dict[str, WheelReplay],
                 where: str) -> None:
    assert list(got) == list(want), where
    for wheel, b in want.items():
        a = got[wheel]
        here = f'{where} wheel {wheel}'
        _same_array(a.t_ns, b.t_ns, f'{here} t_ns')
        _same_array(a.segment, b.segment, f'{here} segment')
        assert list(a.inputs) == list(b.inputs), here
        for name in b.inputs:
            _same_array(a.inputs[name], b.inputs[name], f'{here} input {name}')
        assert len(a.results) == len(b.results), here
        for r, ((ia, ra), (ib, rb)) in enumerate(zip(a.results, b.results, strict=True)):
            _same_array(ia, ib, f'{here} result {r} indices')
            _same_result(ra, rb, f'{here} result {r}')
        for name in ('fx', 'status', 'slip_transient', 'sigma_y'):
            _same_array(a.column(name), b.column(name), f'{here} column {name}')
        ta, va = a.wrenches()
        tb, vb = b.wrenches()
        _same_array(ta, tb, f'{here} wrench stamps')
        _same_array(va, vb, f'{here} wrenches')


# --- models and random computations ---------------------------------------------------------

_VALUES: dict[str, Any] = {}


def _values(**changes: Any) -> dict[str, Any]:
    if not _VALUES:
        _VALUES.update(engine.node_defaults())
    values = dict(_VALUES)
    values.update(changes)
    return values


def _raising_tir(tmp: Path) -> Path:
    """The config file with PKX3 = 3: exp(PKX3 dfz) overflows in Python at large loads (the
    scalar back end raises; evaluate_mf takes numpy's path for the whole call)."""
    path = tmp / 'raising.tir'
    text = CONFIG_TIR.read_text()
    path.write_text('\n'.join('PKX3 = 3' if line.split('=')[0].strip() == 'PKX3' else line
                              for line in text.splitlines()) + '\n')
    return path


def _model_values(name: str, tmp: Path) -> dict[str, Any]:
    if name == 'brush':
        return {'model': 'brush'}
    if name == 'brush_soft':
        return {'model': 'brush', 'brush.mu_speed_decay': 0.0}
    if name == 'mf':
        return {'model': 'magic_formula', 'magic_formula.tir_file': str(CONFIG_TIR)}
    if name == 'mf_raising':
        return {'model': 'magic_formula', 'magic_formula.tir_file': str(_raising_tir(tmp))}
    raise AssertionError(name)


def _segments(rng: random.Random, models: list[str], tmp: Path, count: int) -> list[Segment]:
    """Segments as run_replay makes them (ModelBuilder, the node's parameter values): the
    first always relaxation, then random dynamics, input_timeout and model."""
    from tyre_ros.node.ros_params import ModelBuilder
    builder = ModelBuilder()
    out = []
    for i in range(count):
        dynamics = 'relaxation' if i == 0 else rng.choice(('steady', 'relaxation',
                                                            'relaxation'))
        values = _values(dynamics=dynamics, input_timeout=rng.choice((0.02, 0.05, 0.5)),
                         **_model_values(rng.choice(models), tmp))
        model = builder.candidate(values, changed=['magic_formula.tir_file'])
        builder.commit()
        out.append(Segment(i, None if i == 0 else T0 + i, values, model))
    return out


_REGIMES = ('normal', 'normal', 'normal', 'normal', 'invalid', 'airborne', 'heavy',
            'standstill', 'out_of_range')


def _inputs(rng: random.Random, regime: str, marks: bool) -> tuple[float, ...]:
    v = rng.uniform(3.0, 40.0)
    s = rng.uniform(-0.15, 0.15) * rng.choice((0.01, 0.1, 1.0))
    a = rng.uniform(-0.2, 0.2) * rng.choice((0.01, 0.1, 1.0))
    f = rng.uniform(1500.0, 7000.0)
    c = rng.uniform(-0.08, 0.08)
    if regime == 'invalid':
        pick = rng.randrange(5)
        if pick == 0:
            s = rng.choice((math.nan, -1.5, math.inf))
        elif pick == 1:
            a = rng.choice((math.nan, ALPHA_LIMIT, -2.0))
        elif pick == 2:
            f = rng.choice((math.nan, -math.inf))
        elif pick == 3:
            v = rng.choice((math.nan, math.inf))
        else:
            c = rng.choice((math.nan, 2.0))
    elif regime == 'airborne':
        f = rng.choice((0.0, -50.0, -0.0, rng.uniform(0.0, 300.0)))
    elif regime == 'heavy':
        f = rng.choice((4e5, 1e6, 3e7, 1e12))
    elif regime == 'standstill':
        v = rng.choice((0.0, -0.0, 1e-3))
    elif regime == 'out_of_range':
        pick = rng.randrange(3)
        if pick == 0:
            c = rng.choice((0.2, -0.3))
        elif pick == 1:
            f = rng.uniform(10_500.0, 14_000.0)
        else:
            s = rng.choice((1.6, 3.0, -0.99))
    if marks and rng.random() < 0.004:
        f = MARK
    return v, s, a, f, c


def _computations(rng: random.Random, wheels: list[str], n_segments: int, kind: str,
                  n_calls: int, marks: bool = False
                  ) -> tuple[list[tuple[Sample, int]], list[int], list[int]]:
    """(samples, calls, reset_marks) as run_replay gathers them. ``kind``: 'timer' (each
    call: the fresh wheels of a tick, one stamp), 'single' (one wheel a call), 'mixed'."""
    samples: list[tuple[Sample, int]] = []
    calls: list[int] = []
    resets: list[int] = []
    regime = dict.fromkeys(wheels, 'normal')
    seg = 0
    t = T0
    for _ in range(n_calls):
        r = rng.random()
        if r < 0.04:
            t -= rng.randint(1, 30_000_000)               # the clock goes back
        elif r < 0.08:
            t += rng.randint(30_000_001, 700_000_000)     # a gap (for some timeouts)
        elif r < 0.12:
            pass                                          # an equal stamp
        else:
            t += rng.choice((1_000_000, 2_000_000, 10_000_000, 20_000_000, 50_000_000))
        if rng.random() < 0.02 and seg < n_segments - 1:
            seg = min(n_segments - 1, seg + rng.choice((1, 1, 2)))   # 2: one without calls
        while rng.random() < 0.015:
            resets.append(len(samples))
        for w in wheels:
            if rng.random() < 0.05:
                regime[w] = rng.choice(_REGIMES)
        timer = kind == 'timer' or (kind == 'mixed' and rng.random() < 0.5)
        if timer:
            fresh = [w for w in wheels if rng.random() < 0.8]
        else:
            fresh = [rng.choice(wheels)]
        if not fresh:
            continue
        stamp = t if timer else t + rng.randint(0, 3) * 1_000
        calls.append(len(samples))
        for w in fresh:
            samples.append((Sample(w, stamp, *_inputs(rng, regime[w], marks)), seg))
    if rng.random() < 0.3:
        resets.append(len(samples))   # a reset after the last computation
    return samples, calls, resets


class _Counts:
    """Samples the new function evaluated as series and as single calls."""

    def __init__(self) -> None:
        self.series = 0
        self.calls = 0


@pytest.fixture
def counts(monkeypatch: pytest.MonkeyPatch) -> Iterator[_Counts]:
    seen = _Counts()
    series, evaluate = WheelDynamics.evaluate_series, WheelDynamics.evaluate

    def counted_series(self: WheelDynamics, model: Any, wheel: str, t_ns: Any,
                       *args: Any) -> Any:
        seen.series += len(t_ns)
        return series(self, model, wheel, t_ns, *args)

    def counted_evaluate(self: WheelDynamics, model: Any, samples: Any,
                         path: str = 'auto') -> Any:
        seen.calls += len(samples)
        return evaluate(self, model, samples, path)

    monkeypatch.setattr(WheelDynamics, 'evaluate_series', counted_series)
    monkeypatch.setattr(WheelDynamics, 'evaluate', counted_evaluate)
    yield seen


def _compare(wheels: list[str], samples: list[tuple[Sample, int]], calls: list[int],
             resets: list[int], segments: list[Segment], where: str,
             series: bool = True) -> list[str]:
    """The new function's output = the reference's, bit for bit; the notes."""
    want = engine._evaluate(wheels, samples, segments, True)
    want_notes: list[str] = []
    _reference_evaluate_dynamics(wheels, samples, calls, resets, segments, want, want_notes)
    got = engine._evaluate(wheels, samples, segments, True)
    got_notes: list[str] = []
    engine._evaluate_dynamics(wheels, samples, calls, resets, segments, got, got_notes,
                              series=series)
    _same_wheels(got, want, where)
    assert got_notes == want_notes, where
    return want_notes


@pytest.mark.parametrize('kind', ['timer', 'single', 'mixed'])
@pytest.mark.parametrize('models', [['brush'], ['mf'], ['brush', 'brush_soft', 'mf']])
def test_runs_equal_call_by_call(tmp_path: Path, counts: _Counts, kind: str,
                                 models: list[str]) -> None:
    rng = random.Random(f'runs-{kind}-{"-".join(models)}')
    for case in range(8):
        wheels = [f'w{k}' for k in range(rng.choice((1, 2, 4, 4)))]
        segments = _segments(rng, models, tmp_path, rng.choice((1, 1, 2, 4)))
        samples, calls, resets = _computations(rng, wheels, len(segments), kind,
                                               rng.randint(50, 400))
        _compare(wheels, samples, calls, resets, segments, f'{kind} {models} case {case}')
    # most samples went as series: the reference made ``series + fallback`` single calls
    fallback = (counts.calls - counts.series) // 2
    assert counts.series > 2 * fallback


def test_more_than_eight_wheels_a_call(tmp_path: Path, counts: _Counts) -> None:
    """A call of 9 wheels takes the models' numpy path: call by call; the runs between such
    calls (single-wheel calls) still go as series."""
    rng = random.Random('nine')
    for case in range(3):
        wheels = [f'w{k}' for k in range(9)]
        segments = _segments(rng, ['brush', 'mf'], tmp_path, 2)
        samples, calls, resets = _computations(rng, wheels, 2, 'mixed', 200)
        _compare(wheels, samples, calls, resets, segments, f'nine case {case}')
    assert counts.series


def test_the_raising_magic_formula_file(tmp_path: Path, counts: _Counts) -> None:
    """A file whose scalar back end raises at large loads: single-wheel runs go as series,
    a run with a call of several wheels where it raised goes call by call (that call was
    numpy's: other last bits for the other wheels)."""
    rng = random.Random('raising')
    for kind in ('timer', 'single', 'mixed', 'timer'):
        for case in range(3):
            wheels = ['fl', 'fr', 'rl', 'rr']
            segments = _segments(rng, ['mf_raising'], tmp_path, rng.choice((1, 2)))
            samples, calls, resets = _computations(rng, wheels, len(segments), kind, 250)
            _compare(wheels, samples, calls, resets, segments, f'raising {kind} {case}')
    assert counts.series and counts.calls


def test_the_raising_file_needs_the_fallback(tmp_path: Path) -> None:
    """The case above is real: with every call of several wheels taken as series, the
    raising file would give other bits (so the fallback is what keeps it exact)."""
    from tyre_ros.node.ros_params import ModelBuilder
    model = ModelBuilder().candidate(_values(**_model_values('mf_raising', tmp_path)),
                                     changed=['magic_formula.tir_file'])
    fl = (26.1105462881262, 0.051590880588060495, -0.015885683833831002, 3035.6670011718534,
          0.0011274721368608534)
    batch = [Sample('fl', T0, *fl), Sample('fr', T0, 20.0, 0.05, 0.02, 1e6, 0.0)]
    call = WheelDynamics(['fl', 'fr'], 'relaxation').evaluate(model, batch)
    dyn = WheelDynamics(['fl', 'fr'], 'relaxation')
    cols, _ = dyn.evaluate_series(model, 'fl', [T0], *([x] for x in fl))
    assert dyn.series_fallbacks == 0
    dyn.evaluate_series(model, 'fr', [T0], [20.0], [0.05], [0.02], [1e6], [0.0])
    assert dyn.series_fallbacks == 1
    assert np.asarray(call.fx)[:1].tobytes() != cols['fx'].tobytes()


@pytest.fixture
def raising_dynamics(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every path of the dynamics raises for a sample of load MARK (both functions' calls:
    evaluate's and evaluate_series' steps are built from ``transient._pre_fn``)."""
    build = transient._pre_fn

    def raising_pre_fn(*args: Any) -> Any:
        pre = build(*args)

        def step(y: float, t: float, d: float, v: float, s: float, al: float, f: float,
                 cam: float, pr: float) -> Any:
            if f == MARK:
                raise RuntimeError('a model failure at the marked load')
            return pre(y, t, d, v, s, al, f, cam, pr)

        return step

    monkeypatch.setattr(transient, '_pre_fn', raising_pre_fn)
    monkeypatch.setattr(transient, '_LAST', [(None, None)])   # entries built from it


@pytest.mark.parametrize('models', [['brush'], ['mf']])
def test_calls_that_raise(tmp_path: Path, raising_dynamics: None, counts: _Counts,
                          models: list[str]) -> None:
    """A call that raises publishes nothing, the samples before it count (single calls):
    its run goes call by call; the notes count the failed calls."""
    rng = random.Random(f'raise-{models}')
    failed = 0
    for kind in ('timer', 'single', 'mixed'):
        for case in range(3):
            wheels = ['fl', 'fr', 'rl', 'rr']
            segments = _segments(rng, models, tmp_path, rng.choice((1, 2)))
            samples, calls, resets = _computations(rng, wheels, len(segments), kind, 300,
                                                   marks=True)
            notes = _compare(wheels, samples, calls, resets, segments, f'raise {kind} {case}')
            failed += sum('raised in the model' in n for n in notes)
    assert failed > 3 and counts.series and counts.calls


def test_every_call_raises(tmp_path: Path, raising_dynamics: None, counts: _Counts) -> None:
    """Calls of two wheels where one always raises: the other wheel's series succeeds, the
    run goes call by call, and neither wheel has a result (nothing was published)."""
    segments = _segments(random.Random(2), ['brush'], tmp_path, 1)
    wheels = ['fl', 'fr']
    samples, calls = [], []
    for i in range(20):
        calls.append(len(samples))
        samples.append((Sample('fl', T0 + i * 10**7, 20.0, 0.01, 0.01, 4000.0), 0))
        samples.append((Sample('fr', T0 + i * 10**7, 20.0, 0.01, 0.01, MARK), 0))
    got = engine._evaluate(wheels, samples, segments, True)
    notes: list[str] = []
    engine._evaluate_dynamics(wheels, samples, calls, [], segments, got, notes)
    # both wheels' series tried (fr's raised), then the 20 calls of 2 samples
    assert (counts.series, counts.calls) == (40, 40)
    assert not got['fl'].results and not got['fr'].results
    assert notes == ['20 computation(s) raised in the model: nothing published for them, '
                     'as the node does']
    _compare(wheels, samples, calls, [], segments, 'every call raises')


def test_the_fallback_flag(tmp_path: Path, counts: _Counts) -> None:
    """``series=False``: the call-by-call path alone, the same as the reference."""
    rng = random.Random('flag')
    wheels = ['fl', 'rr']
    segments = _segments(rng, ['brush', 'mf'], tmp_path, 3)
    samples, calls, resets = _computations(rng, wheels, 3, 'mixed', 300)
    _compare(wheels, samples, calls, resets, segments, 'flag', series=False)
    assert not counts.series


def test_only_resets_and_switches_split_runs(counts: _Counts) -> None:
    """One relaxed segment of single-wheel calls and a timer-like call: one series a wheel,
    no single call."""
    segments = _segments(random.Random(0), ['brush'], Path('.'), 1)
    wheels = ['fl', 'fr']
    rng = random.Random(1)
    samples, calls = [], []
    for i in range(50):
        calls.append(len(samples))
        if i == 20:
            for w in wheels:
                samples.append((Sample(w, T0 + i * 10**7, *_inputs(rng, 'normal', False)), 0))
        else:
            samples.append((Sample(wheels[i % 2], T0 + i * 10**7,
                                   *_inputs(rng, 'normal', False)), 0))
    got = engine._evaluate(wheels, samples, segments, True)
    engine._evaluate_dynamics(wheels, samples, calls, [], segments, got)
    assert (counts.series, counts.calls) == (51, 0)
    _compare(wheels, samples, calls, [], segments, 'one run')


# --- whole bags through run_replay ----------------------------------------------------------

def _bag(path: Path, seed: int, resets: bool) -> None:
    """Two wheels, five inputs a tick with drops, repeats, late messages, a gap, invalid
    slips (test_replay_columnar's bag) and ``~/reset_dynamics`` calls."""
    from test_replay_columnar import _messy_bag

    from tyre_ros.bag import BagWriter, open_bag
    _messy_bag(path / 'plain', seed, True)
    with open_bag(path / 'plain') as bag:
        messages = [(m.topic, bytes(m.data), m.log_time_ns) for m in bag.messages()]
        types = {t: 'std_msgs/msg/Float64' for t in bag.topics}
    reset_topic = '/veh/tyre_node/dynamics_reset'
    with BagWriter(path / 'rec', chunk_size=2048) as writer:
        for topic in types:
            writer.add_topic(topic, types[topic])
        if resets:
            writer.add_topic(reset_topic, 'std_msgs/msg/Header')
        for i, (topic, data, t) in enumerate(messages):
            writer.write(topic, data, t)
            if resets and i % 797 == 400:
                writer.write(reset_topic, b'\x00\x01\x00\x00' + bytes(12), t)


@pytest.mark.parametrize('policy', ['timer', 'all_inputs', 'any_input'])
@pytest.mark.parametrize('model', ['brush', 'mf'])
def test_run_replay_equals_call_by_call(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                        policy: str, model: str) -> None:
    from tyre_ros.bag import open_bag
    from tyre_ros.replay.inputs import resolve
    _bag(tmp_path, 7, resets=True)
    overrides = {'dynamics': 'relaxation', 'publish_on': policy, 'input_timeout': 0.05,
                 **_model_values(model, tmp_path)}
    with open_bag(tmp_path / 'rec') as bag:
        got = engine.run_replay(bag, resolve(bag), overrides=overrides)
    with monkeypatch.context() as m:
        m.setattr(engine, '_evaluate_dynamics', _reference_evaluate_dynamics)
        with open_bag(tmp_path / 'rec') as bag:
            want = engine.run_replay(bag, resolve(bag), overrides=overrides)
    assert any('reset_dynamics' in n for n in want.notes)
    assert got.notes == want.notes
    assert [g.values for g in got.segments] == [g.values for g in want.segments]
    _same_wheels(got.wheels, want.wheels, f'{policy} {model}')
    assert got.samples > 300


@pytest.mark.parametrize('policy', ['timer', 'all_inputs'])
@pytest.mark.parametrize('model', ['brush', 'mf'])
def test_vehicle_replay_equals_call_by_call(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                            policy: str, model: str) -> None:
    """A vehicle bag (every wheel in each computation) through run_vehicle_replay: the
    wheels' results and the vehicle wrenches the same with either function."""
    pytest.importorskip('nav_msgs.msg')
    from vehicle_bag import write_bag

    from tyre_ros.bag import open_bag
    from tyre_ros.core.vehicle import Vehicle
    from tyre_ros.replay.vehicle import run_vehicle_replay
    write_bag(tmp_path / 'rec', Vehicle())
    overrides = {'dynamics': 'relaxation', 'publish_on': policy, **_model_values(model,
                                                                                 tmp_path)}
    with open_bag(tmp_path / 'rec') as bag:
        got = run_vehicle_replay(bag, vehicle=Vehicle(), overrides=overrides)
    with monkeypatch.context() as m:
        m.setattr(engine, '_evaluate_dynamics', _reference_evaluate_dynamics)
        with open_bag(tmp_path / 'rec') as bag:
            want = run_vehicle_replay(bag, vehicle=Vehicle(), overrides=overrides)
    assert got.notes == want.notes
    _same_wheels(got.wheels, want.wheels, f'vehicle {policy} {model}')
    _same_array(got.wrench_t_ns, want.wrench_t_ns, 'vehicle wrench stamps')
    _same_array(got.wrench, want.wrench, 'vehicle wrenches')
    assert got.wrench_t_ns.size > 100
