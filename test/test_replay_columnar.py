"""The replay's columnar path against the per-message one: ``core.sync_columns.align`` =
``InputSync`` on random streams (every policy; duplicates, gaps, stale inputs, equal stamps,
optional camber, per-input timeouts, constants), and the fast replay = the sequential one."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tyre_ros.core.sync import ALL_INPUTS, POLICIES, InputSync
from tyre_ros.core.sync_columns import align, stream_columns, timeouts_ns

WHEELS = ('fl', 'fr', 'rl')


@st.composite
def streams(draw: st.DrawFn) -> dict:
    n_wheels = draw(st.integers(1, len(WHEELS)))
    n = draw(st.integers(0, 60))
    events = []
    t = 0
    for _ in range(n):
        t += draw(st.sampled_from([0, 0, 1, 10, 100, 400, 1000, 5000]))  # equal stamps, gaps
        w = draw(st.integers(0, n_wheels - 1))
        k = draw(st.integers(0, len(ALL_INPUTS) - 1))
        v = draw(st.sampled_from([0.0, 1.5, -2.0, 7.25]))
        events.append((w, k, v, t))
    default = draw(st.sampled_from([0.0005, 0.002, 1.0]))   # s; stale inputs at 0.5 / 2 us
    own = {}
    for name in ALL_INPUTS:
        choice = draw(st.sampled_from([None, None, 0.0, 0.001]))
        if choice is not None:
            own[name] = choice
    constants = {}
    if draw(st.booleans()):
        w = draw(st.integers(0, n_wheels - 1))
        k = draw(st.integers(0, len(ALL_INPUTS) - 1))
        constants[(w, k)] = 4000.0
        events = [e for e in events if (e[0], e[1]) != (w, k)]
    n_ticks = draw(st.integers(0, 20))
    ticks = sorted(draw(st.lists(st.integers(0, len(events)), min_size=n_ticks,
                                 max_size=n_ticks)))
    tick_t = [(events[a - 1][3] if a else 0) + draw(st.sampled_from([0, 1, 300, 2000]))
              for a in ticks]
    return dict(n_wheels=n_wheels, events=events, default=default, own=own,
                constants=constants, ticks=ticks, tick_t=tick_t)


def reference(policy: str, s: dict) -> list[tuple]:
    """InputSync fed the stream one event at a time (ticks after their ``after`` events)."""
    wheels = WHEELS[:s['n_wheels']]
    sync = InputSync(wheels, policy=policy, input_timeout=s['default'])
    for name, seconds in s['own'].items():
        sync.set_timeout(name, seconds)
    for (w, k), v in s['constants'].items():
        sync.set_constant(wheels[w], ALL_INPUTS[k], v)
    out = []
    ticks = list(zip(s['ticks'], s['tick_t'], strict=True)) if policy == 'timer' else []
    ti = 0
    for i, (w, k, v, t) in enumerate(s['events']):
        while ti < len(ticks) and ticks[ti][0] <= i:
            out += [(ti, wheels.index(x.wheel), x) for x in sync.tick(ticks[ti][1])]
            ti += 1
        sample = sync.feed(wheels[w], ALL_INPUTS[k], v, t)
        if sample is not None:
            out.append((i, w, sample))
    while ti < len(ticks):
        out += [(ti, wheels.index(x.wheel), x) for x in sync.tick(ticks[ti][1])]
        ti += 1
    return [(p, w, x.t_ns, (x.speed, x.slip, x.alpha, x.fz, x.camber)) for p, w, x in out]


@settings(max_examples=400, deadline=None)
@given(streams(), st.sampled_from(POLICIES))
def test_align_equals_input_sync(s: dict, policy: str) -> None:
    w, k, v, t = stream_columns(s['events'])
    got = align(policy, s['n_wheels'], w, k, v, t, timeouts_ns(s['default'], s['own']),
                constants=s['constants'],
                tick_after=s['ticks'] if policy == 'timer' else [],
                tick_t_ns=s['tick_t'] if policy == 'timer' else [])
    mine = [(int(p), int(wh), int(tt), tuple(float(x) for x in row))
            for p, wh, tt, row in zip(got.position, got.wheel, got.t_ns, got.values,
                                      strict=True)]
    assert mine == reference(policy, s)


def test_align_when_no_input_is_waited_for() -> None:
    """Every input never stale (timeout 0) or a constant: ``all_inputs`` then samples at each
    fresh event, as ``InputSync`` does (this looped forever before: hypothesis found it)."""
    events = [(0, 0, 0.0, 0), (0, 1, 0.0, 0), (0, 3, 3000.0, 0), (0, 0, 1.0, 5),
              (0, 3, 3500.0, 9), (0, 1, -0.5, 9), (0, 0, 2.0, 20000)]
    s = dict(n_wheels=1, events=events, default=0.0005,
             own={'speed': 0.0, 'slip': 0.0, 'fz': 0.0}, constants={(0, 2): 0.01},
             ticks=[], tick_t=[])
    w, k, v, t = stream_columns(events)
    got = align('all_inputs', 1, w, k, v, t, timeouts_ns(s['default'], s['own']),
                constants=s['constants'])
    mine = [(int(p), int(wh), int(tt), tuple(float(x) for x in row))
            for p, wh, tt, row in zip(got.position, got.wheel, got.t_ns, got.values,
                                      strict=True)]
    assert mine == reference('all_inputs', s)
    assert [p for p, *_ in mine] == [2, 3, 4, 5, 6]


def test_align_four_inputs_a_tick() -> None:
    """The producer's usual pattern: one sample per tick, from that tick's values."""
    events = [(0, k, float(i * 10 + k), i * 1000 + k) for i in range(5) for k in range(4)]
    w, k, v, t = stream_columns(events)
    got = align('all_inputs', 1, w, k, v, t, timeouts_ns(0.5))
    assert got.position.tolist() == [3, 7, 11, 15, 19]
    assert got.values[:, 0].tolist() == [0.0, 10.0, 20.0, 30.0, 40.0]
    assert np.all(got.values[:, 4] == 0.0)


# --- the engine: columnar path = sequential path -------------------------------------------

def _messy_bag(path, seed: int, camber: bool) -> None:
    """Four inputs a tick with dropped, repeated and late messages, equal stamps, a gap
    (stale inputs), invalid samples (slip beyond range), camber from half-way."""
    from tyre_ros.bag import BagWriter
    rng = np.random.default_rng(seed)
    names = ('speed', 'slip', 'alpha', 'fz', 'camber')
    with BagWriter(path, chunk_size=2048) as writer:
        for w in ('fl', 'rr'):
            for n in names:
                writer.add_topic(f'/veh/{w}/{n}', 'std_msgs/msg/Float64')
        t = 1_700_000_000_000_000_000
        for i in range(300):
            t += 10_000_000 if i != 150 else 2_000_000_000    # a 2 s gap: stale inputs
            for w in ('fl', 'rr'):
                for n in names:
                    if n == 'camber' and (not camber or i < 120):
                        continue
                    for _ in range(rng.choice([0, 1, 1, 1, 1, 2])):    # drops, repeats
                        value = {'speed': rng.uniform(5, 30), 'slip': rng.uniform(-0.3, 0.6),
                                 'alpha': rng.uniform(-0.1, 0.1),
                                 'fz': rng.uniform(2000, 6000),
                                 'camber': rng.uniform(-0.05, 0.05)}[n]
                        stamp = t + int(rng.choice([0, 0, 1, 3_000_000]))
                        writer.write(f'/veh/{w}/{n}', b'\x00\x01\x00\x00'
                                     + np.float64(value).tobytes(), stamp)


def _replay_both(path, monkeypatch, **kwargs):
    from tyre_ros.bag import open_bag
    from tyre_ros.replay import columnar
    from tyre_ros.replay.engine import run_replay
    from tyre_ros.replay.inputs import resolve
    with open_bag(path) as bag:
        fast = run_replay(bag, resolve(bag), **kwargs)
    with monkeypatch.context() as m:
        m.setattr(columnar, 'applies', lambda *a: False)
        with open_bag(path) as bag:
            slow = run_replay(bag, resolve(bag), **kwargs)
    return fast, slow


def _same(fast, slow) -> None:
    assert fast.wheels.keys() == slow.wheels.keys()
    for wheel, a in fast.wheels.items():
        b = slow.wheels[wheel]
        assert a.t_ns.tobytes() == b.t_ns.tobytes()
        for name in a.inputs:
            assert a.inputs[name].tobytes() == b.inputs[name].tobytes(), name
        ta, va = a.wrenches()
        tb, vb = b.wrenches()
        assert ta.tobytes() == tb.tobytes() and va.tobytes() == vb.tobytes()
        for name in ('status', 'fx', 'mz', 'regime'):
            assert a.column(name).tobytes() == b.column(name).tobytes(), name


@pytest.mark.parametrize('policy', POLICIES)
@pytest.mark.parametrize('seed,camber,timeout,exact', [(1, True, 0.5, True),
                                                        (2, False, 0.012, True),
                                                        (3, True, 0.012, False)])
def test_engine_columnar_equals_sequential(tmp_path, monkeypatch, seed, camber, policy,
                                           timeout, exact) -> None:
    path = tmp_path / 'rec'
    _messy_bag(path, seed, camber)
    fast, slow = _replay_both(path, monkeypatch, exact=exact,
                              overrides={'publish_on': policy, 'input_timeout': timeout})
    assert fast.samples > 0
    _same(fast, slow)


def test_engine_columnar_with_a_constant_and_own_timeout(tmp_path, monkeypatch) -> None:
    from tyre_ros.bag import open_bag
    from tyre_ros.replay import columnar
    from tyre_ros.replay.engine import run_replay
    from tyre_ros.replay.inputs import resolve
    path = tmp_path / 'rec'
    _messy_bag(path, 7, True)
    runs = []
    for applies in (columnar.applies, lambda *a: False):
        with monkeypatch.context() as m:
            m.setattr(columnar, 'applies', applies)
            with open_bag(path) as bag:
                layout = resolve(bag, ['rr.fz=4100'])
                runs.append(run_replay(bag, layout, overrides={'timeout.camber': 0.0,
                                                               'timeout.slip': 0.02}))
    _same(*runs)


# --- the reader: whole chunks with numpy = message by message ------------------------------

def damaged(data: bytes, rng: Any, kind: int) -> bytearray:
    """``data`` damaged by ``rng`` (a ``random.Random``): kind 0 truncated (to between a
    quarter and all but one byte), 1 one to three bit flips, 2 one byte inverted away from
    the ends."""
    b = bytearray(data)
    if kind == 0:
        return b[:rng.randrange(len(b) // 4, len(b))]
    if kind == 1:
        for _ in range(rng.randint(1, 3)):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
    else:
        b[rng.randrange(8, len(b) - 8)] ^= 0xFF
    return b


def _collect_both(path, monkeypatch, maps=()):
    """(fast, slow) as (Events or the error text, skips, warnings)."""
    from tyre_ros.bag import BagError, open_bag
    from tyre_ros.replay import columnar_read
    from tyre_ros.replay.inputs import collect, resolve
    used = []
    real = columnar_read.collect_columnar

    def spy(*a, **k):
        out = real(*a, **k)
        used.append(out is not None)
        return out

    results = []
    for fn in (spy, lambda *a, **k: None):
        with monkeypatch.context() as m:
            m.setattr(columnar_read, 'collect_columnar', fn)
            try:
                with open_bag(path) as bag:
                    try:
                        events = collect(bag, resolve(bag, maps), others=['/other', '/none'])
                    except BagError as exc:
                        events = str(exc)
                    skips = [s.text() for s in bag.skips] + [bag.skip_summary()]
                    results.append((events, skips, list(bag.warnings)))
            except BagError as exc:
                results.append((str(exc), [], []))
    return results[0], results[1], bool(used and used[0])


def _same_events(a, b) -> None:
    ea, eb = a[0], b[0]
    assert type(ea) is type(eb)
    if isinstance(ea, str):
        assert ea == eb
    else:
        for name in ('order', 't_ns', 'key', 'value'):
            assert getattr(ea, name).tobytes() == getattr(eb, name).tobytes(), name
        assert ea.keys == eb.keys and ea.constants == eb.constants
        assert ea.others == eb.others
    assert a[1:] == b[1:]


def _bag_with_others(path, compression: str, files: int = 1) -> None:
    from tyre_ros.bag import BagWriter
    rng = np.random.default_rng(5)
    with BagWriter(path, chunk_size=1500, compression=compression) as writer:
        writer.add_topic('/other', 'std_msgs/msg/String')
        for w in ('fl', 'rr'):
            for n in ('speed', 'slip', 'alpha', 'fz'):
                writer.add_topic(f'/veh/{w}/{n}', 'std_msgs/msg/Float64')
        for i in range(200):
            t = 1_000_000_000 + i * 1_000_000
            for w in ('fl', 'rr'):
                for n in ('speed', 'slip', 'alpha', 'fz'):
                    writer.write(f'/veh/{w}/{n}', b'\x00\x01\x00\x00'
                                 + np.float64(rng.uniform(0.1, 9)).tobytes(),
                                 t + int(rng.choice([0, 0, 7])))
            if i % 3 == 0:
                text = b'x' * int(rng.integers(0, 9))
                writer.write('/other', b'\x00\x01\x00\x00'
                             + (len(text) + 1).to_bytes(4, 'little') + text + b'\x00', t + 3)


@pytest.mark.parametrize('compression', ['zstd', 'none'])
def test_columnar_collect_equals_per_message(tmp_path, monkeypatch, compression) -> None:
    _bag_with_others(tmp_path / 'rec', compression)
    fast, slow, used = _collect_both(tmp_path / 'rec', monkeypatch)
    assert used, 'the columnar reader fell back on a clean bag'
    assert fast[0].others['/other'] and fast[0].others['/none'] == []
    _same_events(fast, slow)
    # scaled map, one topic twice, a constant
    fast, slow, used = _collect_both(tmp_path / 'rec', monkeypatch,
                                     maps=['fl.fz=/veh/fl/fz*2.5', 'rr.speed=/veh/fl/speed',
                                           'rr.camber=0.01'])
    assert used
    _same_events(fast, slow)


def test_chunks_without_message_index_fall_back(tmp_path, monkeypatch) -> None:
    from tyre_ros.replay import columnar_read
    _bag_with_others(tmp_path / 'rec', 'zstd')
    monkeypatch.setattr(columnar_read, '_index_offsets',
                        lambda *a: (_ for _ in ()).throw(columnar_read.NotColumnar('none')))
    fast, slow, used = _collect_both(tmp_path / 'rec', monkeypatch)
    assert used
    _same_events(fast, slow)


def test_damaged_files_read_alike(tmp_path, monkeypatch) -> None:
    """Truncations, bit flips and header flips: the same events, the same errors, the same
    skip reports and warnings as the per-message reader."""
    import random
    for compression in ('zstd', 'none'):
        src = tmp_path / f'src_{compression}'
        _bag_with_others(src, compression)
        data = next(src.glob('*.mcap')).read_bytes()
        rng = random.Random(11)
        for i in range(24):
            b = damaged(data, rng, i % 3)
            path = tmp_path / f'bad_{compression}_{i}.mcap'
            path.write_bytes(bytes(b))
            fast, slow, _ = _collect_both(path, monkeypatch)
            _same_events(fast, slow)


# --- outputs: bulk bytes = the node's encoders ---------------------------------------------

_NAMES = st.text(st.characters(codec='ascii', exclude_characters='\x00'), max_size=9)
_FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=200, deadline=None)
@given(name=_NAMES, hw=_NAMES, frame=_NAMES, model=_NAMES,
       keys=st.lists(st.sampled_from(['fx', 'a', 'contact_half_length', 'xt', 'regime',
                                      'count', 'mu']), min_size=0, max_size=6, unique=True),
       rows=st.lists(st.tuples(_FLOATS, st.integers(0, 4), st.integers(-9, 10 ** 6),
                               st.integers(-2 ** 40, 2 ** 40)), min_size=0, max_size=12),
       data=st.data())
def test_patch_batch_encoder_equals_the_node_encoder(name, hw, frame, model, keys, rows,
                                                     data) -> None:
    from tyre_ros.node.messages import PatchEncoder
    from tyre_ros.replay.fast_output import PatchBatchEncoder
    n = len(rows)
    columns = {}
    for key in keys:
        if key == 'regime':
            columns[key] = np.asarray([r[1] for r in rows], dtype=np.int8)
        elif key == 'count':
            columns[key] = np.asarray([r[2] for r in rows], dtype=np.int64)
        else:
            columns[key] = np.asarray([r[0] * (1 + len(key)) for r in rows])
    stamps = np.asarray([1_700_000_000_000_000_000 + r[3] for r in rows], dtype=np.int64)
    index = np.asarray(data.draw(st.lists(st.integers(0, max(n - 1, 0)), max_size=n))
                       if n else [], dtype=np.intp)
    batch = PatchBatchEncoder(name, hw, frame).encode(stamps[index] if n else stamps[:0],
                                                      columns, index, model)
    node = PatchEncoder(name, hw, frame)
    assert batch == [node.encode(int(stamps[i]), columns, int(i), model) for i in index]


def test_patch_batch_encoder_non_ascii_falls_back_to_the_same_bytes() -> None:
    from tyre_ros.node.messages import PatchEncoder
    from tyre_ros.replay.fast_output import PatchBatchEncoder
    cols = {'fx': np.asarray([1.5, -0.0, np.nan]), 'regime': np.asarray([0, 1, 2])}
    t = np.asarray([5, 1_000_000_007, 3], dtype=np.int64)
    got = PatchBatchEncoder('nœud: fl', 'fl', 'räd').encode(t, cols, [0, 1, 2], 'brush')
    node = PatchEncoder('nœud: fl', 'fl', 'räd')
    assert got == [node.encode(int(t[i]), cols, i, 'brush') for i in range(3)]


def _bag_messages(path):
    from tyre_ros.bag import open_bag
    with open_bag(path) as bag:
        return [(m.topic, m.log_time_ns, bytes(m.data)) for m in bag.messages()]


@pytest.mark.parametrize('decimation', [1, 3])
def test_bulk_write_bag_equals_write_bag(tmp_path, decimation) -> None:
    """The same messages in the same order; read back by rosbags and mcap-ros2-support."""
    from tyre_ros.bag import open_bag
    from tyre_ros.replay import fast_output, output
    from tyre_ros.replay.engine import run_replay
    from tyre_ros.replay.inputs import resolve
    _messy_bag(tmp_path / 'rec', 4, True)
    with open_bag(tmp_path / 'rec') as bag:
        replay = run_replay(bag, resolve(bag), overrides={'patch_decimation': decimation})
    output.write_bag(replay, tmp_path / 'a')
    counts = fast_output.write_bag(replay, tmp_path / 'b')
    a, b = _bag_messages(tmp_path / 'a'), _bag_messages(tmp_path / 'b')
    assert a == b and len(a) == sum(counts.values())
    assert sum(1 for m in a if m[0].endswith('/patch')) > 0
    from mcap_ros2.reader import read_ros2_messages
    mcap = next((tmp_path / 'b').glob('*.mcap'))
    decoded = list(read_ros2_messages(str(mcap)))
    assert len(decoded) == len(b)
    by_topic = {}
    for m in decoded:
        by_topic.setdefault(m.channel.topic, []).append(m)
    first = [m for m in b if m[0].endswith('fl/wrench')][0]
    w = by_topic[first[0]][0].ros_msg
    assert w.header.stamp.sec * 10 ** 9 + w.header.stamp.nanosec == first[1]
    from rosbags.rosbag2 import Reader
    with Reader(tmp_path / 'b') as reader:
        assert sum(1 for _ in reader.messages()) == len(b)
    # every N-th / none
    fast_output.write_bag(replay, tmp_path / 'c', patches=0)
    c = _bag_messages(tmp_path / 'c')
    assert c == [m for m in a if not m[0].endswith('/patch')]
    fast_output.write_bag(replay, tmp_path / 'd', patches=2)
    d = _bag_messages(tmp_path / 'd')
    assert [m for m in d if not m[0].endswith('/patch')] == c
    for wheel in replay.wheels:
        n_ok = sum(1 for m in c if m[0] == f'/veh/{wheel}/wrench')
        assert sum(1 for m in d if m[0] == f'/veh/{wheel}/patch') == n_ok // 2


# --- the tool: --patches, several bags, --jobs ---------------------------------------------

def test_tool_patches_and_several_bags(tmp_path, capsys) -> None:
    from tyre_ros.cli import main
    for name in ('a', 'b'):
        _messy_bag(tmp_path / 'in' / name, ord(name), False)
    assert main(['replay', str(tmp_path / 'in' / 'a'), '--out', str(tmp_path / 'one'),
                 '--patches', 'none']) == 0
    one = _bag_messages(tmp_path / 'one')
    assert one and not any(m[0].endswith('/patch') for m in one)
    assert main(['replay', str(tmp_path / 'in' / 'a'), '--out', str(tmp_path / 'x'),
                 '--patches', 'every', '0']) == 2
    assert 'every N' in capsys.readouterr().err
    for jobs in ('1', '2'):
        out = tmp_path / f'many{jobs}'
        assert main(['replay', str(tmp_path / 'in'), '--out', str(out), '--jobs', jobs,
                     '--patches', 'none']) == 0
        err = capsys.readouterr().err
        assert '2 bag(s)' in err and err.count('wheel samples from') == 2
        assert _bag_messages(out / 'a') == one
        assert _bag_messages(out / 'b')
    (tmp_path / 'in' / 'c.mcap').write_bytes(b'\x89MCAP0\r\n' + b'garbage' * 20)
    assert main(['replay', str(tmp_path / 'in'), '--out', str(tmp_path / 'm3'),
                 '--jobs', '2']) == 2
    err = capsys.readouterr().err
    assert 'failed:' in err and 'c.mcap' in err and 'Traceback' not in err


@settings(max_examples=60, deadline=None)
@given(sizes=st.lists(st.tuples(st.integers(0, 2), st.integers(0, 300),
                                st.integers(0, 10 ** 6)), max_size=80),
       split=st.integers(0, 80), chunk_size=st.sampled_from([64, 700, 1 << 20]),
       compression=st.sampled_from(['zstd', '']))
def test_mcap_add_messages_writes_the_bytes_of_add_message(sizes, split, chunk_size,
                                                           compression) -> None:
    import io

    from tyre_ros.bag.mcap_write import McapWriter
    files = []
    for bulk in (False, True):
        buf = io.BytesIO()
        w = McapWriter(buf, chunk_size=chunk_size, compression=compression)
        w.start()
        sid = w.register_schema('std_msgs/msg/String', 'ros2msg', b'string data')
        cids = [w.register_channel(f'/t{k}', 'cdr', sid) for k in range(3)]
        rows = [(cids[c], t, bytes([k % 251]) * n, t + 1, k) for k, (c, n, t) in
                enumerate(sizes)]
        if bulk:
            for part in (rows[:split], rows[split:]):
                if part:
                    c, t, d, p, q = zip(*part, strict=True)
                    w.add_messages(c, t, list(d), p, q)
        else:
            for c, t, d, p, q in rows:
                w.add_message(c, t, d, p, sequence=q)
        w.finish()
        files.append(buf.getvalue())
    assert files[0] == files[1]
