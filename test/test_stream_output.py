"""``replay.stream_output.WindowWriter`` against ``fast_output.write_bag`` (the same messages
per topic: bytes, log and publish times, sequence numbers, order; the same counts and
metadata), on replays of real recordings split into random windows, read back with the
``mcap`` library, rosbags, mcap-ros2-support and our reader; the bulk record path of
``McapWriter.add_records`` (the bytes of ``add_message``) and ``BagWriter.write_records``
(sequence numbers, back-pressure, failing disks)."""

from __future__ import annotations

import errno
import io
import os
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from test_recorder_faults import FailingSink

from tyre_ros.bag import BagError, BagWriter, open_bag
from tyre_ros.bag.mcap_write import McapError, McapWriter, message_heads
from tyre_ros.core.errors import TyreRosError
from tyre_ros.replay import fast_output
from tyre_ros.replay.stream_output import WindowWriter

T0 = 1_700_000_000_000_000_000
KINDS = ('wrench', 'patch', 'patch_values')


# -- recordings and replays ------------------------------------------------------------------
def _recording(path: Path, wheels: tuple[str, ...], seed: int, ticks: int = 300,
               messy: bool = True) -> None:
    """Four Float64 inputs a tick per wheel. ``messy``: dropped, repeated and late messages,
    equal stamps, a 2 s gap (stale inputs), invalid samples (slip beyond range), camber from
    a third of the way; else one message per input a tick at fixed offsets."""
    rng = np.random.default_rng(seed)
    names = ('speed', 'slip', 'alpha', 'fz', 'camber')
    with BagWriter(path, chunk_size=4096) as writer:
        for w in wheels:
            for n in names:
                writer.add_topic(f'/veh/{w}/{n}', 'std_msgs/msg/Float64')
        t = T0
        for i in range(ticks):
            t += 10_000_000 if i != ticks // 2 else 2_000_000_000
            for j, w in enumerate(wheels):
                for k, n in enumerate(names):
                    if n == 'camber' and (not messy or i < ticks // 3):
                        continue
                    repeats = rng.choice([0, 1, 1, 1, 1, 2]) if messy else 1
                    for _ in range(repeats):
                        value = {'speed': rng.uniform(5, 30),
                                 'slip': rng.uniform(-0.3, 0.6 if messy else 0.2),
                                 'alpha': rng.uniform(-0.1, 0.1),
                                 'fz': rng.uniform(2000, 6000),
                                 'camber': rng.uniform(-0.05, 0.05)}[n]
                        stamp = (t + int(rng.choice([0, 0, 1, 3_000_000])) if messy
                                 else t + 10 * j + k)
                        writer.write(f'/veh/{w}/{n}', b'\x00\x01\x00\x00'
                                     + np.float64(value).tobytes(), stamp)


def _replay(path: Path, **overrides: Any) -> Any:
    from tyre_ros.replay.engine import run_replay
    from tyre_ros.replay.inputs import resolve
    with open_bag(path) as bag:
        return run_replay(bag, resolve(bag), overrides=overrides)


class _Rows:
    """A model result's rows ``sel`` (what a windowed engine's model call returns)."""

    def __init__(self, columns: dict[str, np.ndarray], patch: dict[str, np.ndarray],
                 sel: slice) -> None:
        self._columns = {k: v[sel] for k, v in columns.items()}
        self._patch = {k: v[sel] for k, v in patch.items()}

    def __getattr__(self, name: str) -> np.ndarray:
        try:
            return self.__dict__['_columns'][name]
        except KeyError:
            raise AttributeError(name) from None

    def patch_columns(self) -> dict[str, np.ndarray]:
        return dict(self._patch)


def _whole(replay: Any, wheel: str) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The wheel's results as columns over all its samples (results in sample order)."""
    data = replay.wheels[wheel]
    results = sorted(data.results, key=lambda r: int(r[0][0]))
    assert np.array_equal(np.concatenate([i for i, _ in results]), np.arange(data.t_ns.size))
    columns = {k: np.concatenate([np.asarray(getattr(r, k)) for _, r in results])
               for k in ('status', 'fx', 'fy', 'mz', 'mx', 'my')}
    patch = {k: np.concatenate([np.asarray(r.patch_columns()[k]) for _, r in results])
             for k in results[0][1].patch_columns()}
    return columns, patch


def _windows(replay: Any, rng: np.random.Generator, aligned: bool
             ) -> list[dict[str, tuple[Any, ...]]]:
    """The replay cut into random windows: at common times (``aligned``) or at each wheel's
    own random sample indexes (wheels missing from windows, empty windows)."""
    wheels = list(replay.wheels)
    whole = {w: _whole(replay, w) for w in wheels}
    states = getattr(replay, 'states', {})
    n_windows = int(rng.integers(1, 12))
    cuts: dict[str, np.ndarray] = {}
    if aligned:
        t_all = np.concatenate([replay.wheels[w].t_ns for w in wheels])
        times = np.sort(rng.choice(t_all, size=n_windows - 1)) if t_all.size else []
        for w in wheels:
            cuts[w] = np.searchsorted(replay.wheels[w].t_ns, times)
    else:
        for w in wheels:
            n = replay.wheels[w].t_ns.size
            cuts[w] = np.sort(rng.integers(0, n + 1, size=n_windows - 1))
    out = []
    for k in range(n_windows):
        window = {}
        for w in wheels:
            data = replay.wheels[w]
            bounds = np.concatenate(([0], cuts[w], [data.t_ns.size]))
            sel = slice(int(bounds[k]), int(bounds[k + 1]))
            if not aligned and rng.random() < 0.2 and sel.start == sel.stop:
                continue   # a wheel with nothing in this window may be left out
            columns, patch = whole[w]
            st_w = {name: np.asarray(v)[sel] for name, v in states.get(w, {}).items()}
            window[w] = (data.t_ns[sel], _Rows(columns, patch, sel), data.inputs['fz'][sel],
                         st_w or None)
        out.append(window)
    return out


def _write_windows(replay: Any, out: Path, windows: list[dict[str, tuple[Any, ...]]],
                   **kwargs: Any) -> dict[str, int]:
    segment = replay.segments[0]
    with WindowWriter(out, replay.layout.namespace, list(replay.wheels), segment.values,
                      segment.model.kind, **kwargs) as writer:
        for window in windows:
            writer.write(window)
    return writer.close()


def _file_messages(path: Path) -> list[tuple[str, int, int, int, bytes]]:
    """(topic, log time, publish time, sequence, data) in file order (``mcap``, CRCs)."""
    mcap = next(path.glob('*.mcap'))
    with open(mcap, 'rb') as f:
        reader = make_reader(f, validate_crcs=True)
        return [(c.topic, m.log_time, m.publish_time, m.sequence, m.data)
                for _, c, m in reader.iter_messages(log_time_order=False)]


def _per_topic(messages: list[tuple[str, int, int, int, bytes]]) -> dict[str, list[Any]]:
    out: dict[str, list[Any]] = {}
    for topic, *rest in messages:
        out.setdefault(topic, []).append(tuple(rest))
    return out


def _metadata(path: Path) -> dict[str, Any]:
    return yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


def _check_same(replay: Any, ref: Path, got: Path, ref_counts: dict[str, int],
                counts: dict[str, int], time_ordered: bool) -> None:
    a, b = _file_messages(ref), _file_messages(got)
    assert _per_topic(a) == _per_topic(b)
    assert counts == ref_counts and sum(counts.values()) == len(b)
    meta_a, meta_b = _metadata(ref), _metadata(got)
    for key in ('message_count', 'duration', 'starting_time', 'topics_with_message_count'):
        assert meta_a[key] == meta_b[key], key
    with open(next(got.glob('*.mcap')), 'rb') as f:   # registered as write_bag registers
        channels = make_reader(f).get_summary().channels
    with open(next(ref.glob('*.mcap')), 'rb') as f:
        ref_channels = make_reader(f).get_summary().channels
    assert {i: (c.topic, c.schema_id, c.metadata) for i, c in channels.items()} == {
        i: (c.topic, c.schema_id, c.metadata) for i, c in ref_channels.items()}
    if time_ordered:   # windows at common times: the whole file by (stamp, wheel, kind)
        wheels = list(replay.wheels)
        keys = [(t, wheels.index(topic.split('/')[-2]), KINDS.index(topic.split('/')[-1]))
                for topic, t, *_ in b]
        assert keys == sorted(keys)


CASES = {   # overrides, WindowWriter/write_bag patches, wheels
    'every patch': ({'patch_decimation': 1}, None, ('fl', 'rr')),
    'decimated, strings and numbers': ({'patch_decimation': 3, 'patch.numeric': True}, None,
                                       ('fl', 'rr')),
    'no patches': ({}, 0, ('fl', 'rr')),
    'every 2nd, numbers only': ({'patch.strings': False, 'patch.numeric': True}, 2,
                                ('fl', 'rr')),
    'timer: the same stamps': ({'publish_on': 'timer', 'rate_hz': 50.0}, 0,
                               ('fl', 'fr', 'rl', 'rr')),
    'timer with patches': ({'publish_on': 'timer', 'rate_hz': 50.0, 'patch_decimation': 2},
                           None, ('fl', 'rr')),
    'frame ids of two lengths': ({'frame_id_template': '{wheel}'}, 0, ('fl', 'rear')),
    'decimation 0': ({'patch_decimation': 0}, None, ('fl', 'rr')),
}


@pytest.mark.parametrize('case', list(CASES))
def test_window_writer_writes_the_messages_of_write_bag(tmp_path: Path, case: str) -> None:
    overrides, patches, wheels = CASES[case]
    _recording(tmp_path / 'rec', wheels, seed=len(case))
    replay = _replay(tmp_path / 'rec', **overrides)
    assert replay.samples > 200 and len(replay.segments) == 1
    ref_counts = fast_output.write_bag(replay, tmp_path / 'ref', patches=patches)
    rng = np.random.default_rng(len(case))
    for k in range(6):
        aligned = k % 2 == 0
        out = tmp_path / f'w{k}'
        options = [{}, {'compression_threads': 2}, {'compression': 'none'},
                   {'compression_level': -3}][k % 4]
        counts = _write_windows(replay, out, _windows(replay, rng, aligned), patches=patches,
                                chunk_size=int(rng.choice([700, 4096, 1 << 20])), **options)
        _check_same(replay, tmp_path / 'ref', out, ref_counts, counts, aligned)


def test_clean_four_wheel_recording_and_wheel_states(tmp_path: Path) -> None:
    """Every wheel valid at its own stamps (the wrench-only take path), a single window and
    one sample a window; wheel states in the patches (as a vehicle replay's)."""
    wheels = ('fl', 'fr', 'rl', 'rr')
    _recording(tmp_path / 'rec', wheels, seed=7, ticks=60, messy=False)
    replay = _replay(tmp_path / 'rec', patch_decimation=2, **{'patch.numeric': True})
    rng = np.random.default_rng(3)
    replay.states = {w: {'omega': rng.normal(size=replay.wheels[w].t_ns.size)}
                     for w in wheels}
    for patches in (0, None):
        ref = tmp_path / f'ref{patches}'
        ref_counts = fast_output.write_bag(replay, ref, patches=patches)
        assert any(b'omega' in m[-1] for m in _file_messages(ref)) == (patches is None)
        whole = {w: _whole(replay, w) for w in wheels}
        one = {w: (d.t_ns, _Rows(*whole[w], slice(None)), d.inputs['fz'],
                   replay.states[w]) for w, d in replay.wheels.items()}
        singles = [{w: (d.t_ns[i:i + 1], _Rows(*whole[w], slice(i, i + 1)),
                        d.inputs['fz'][i:i + 1], {'omega': replay.states[w]['omega'][i:i + 1]})
                    for w, d in replay.wheels.items()} for i in range(60)]
        for name, windows in (('one', [one]), ('singles', singles)):
            out = tmp_path / f'{name}{patches}'
            counts = _write_windows(replay, out, windows, patches=patches)
            _check_same(replay, ref, out, ref_counts, counts, True)


def _decoded(value: Any) -> Any:
    """A decoded message (rosbags or mcap-ros2-support) as nested tuples; floats by bits."""
    if isinstance(value, float):
        return struct.pack('<d', value)
    if isinstance(value, (list, tuple)) or (hasattr(value, 'tolist') and
                                            not isinstance(value, (str, bytes))):
        items = value.tolist() if hasattr(value, 'tolist') else value
        return tuple(_decoded(v) for v in items)
    slots = getattr(value, '__slots__', None) or getattr(value, '__dataclass_fields__', None)
    if slots:
        return tuple((k, _decoded(getattr(value, k))) for k in slots
                     if not k.startswith('_') and not k.isupper())   # no constants
    return value


def test_read_back_by_rosbags_mcap_ros2_and_our_reader(tmp_path: Path) -> None:
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader
    _recording(tmp_path / 'rec', ('fl', 'rr'), seed=11)
    replay = _replay(tmp_path / 'rec', patch_decimation=2, **{'patch.numeric': True})
    fast_output.write_bag(replay, tmp_path / 'ref')
    _write_windows(replay, tmp_path / 'got', _windows(replay, np.random.default_rng(5), True))
    seen = {}
    for name in ('ref', 'got'):
        path = tmp_path / name
        with AnyReader([path]) as reader:
            ros = [(c.topic, t, _decoded(reader.deserialize(raw, c.msgtype)))
                   for c, t, raw in reader.messages()]
        mcap = [(m.channel.topic, m.log_time_ns, _decoded(m.ros_msg))
                for m in read_ros2_messages(str(next(path.glob('*.mcap'))))]
        with open_bag(path) as bag:
            ours = [(m.topic, m.log_time_ns, bytes(m.data)) for m in bag.messages()]
            assert not bag.truncated and not bag.warnings
        seen[name] = (_per_topic_sorted(ros), _per_topic_sorted(mcap), _per_topic_sorted(ours))
        assert len(ros) == len(mcap) == len(ours) > 0
        assert {t for t, *_ in mcap} == {f'/veh/{w}/{k}' for w in ('fl', 'rr') for k in KINDS}
    assert seen['ref'] == seen['got']
    ros, mcap, _ = seen['got']
    assert ros == mcap   # both libraries decode the same values


def _per_topic_sorted(items: list[tuple[Any, ...]]) -> dict[str, list[Any]]:
    out: dict[str, list[Any]] = {}
    for topic, *rest in items:
        out.setdefault(topic, []).append(tuple(rest))
    return out


def test_window_order_and_wheel_errors(tmp_path: Path) -> None:
    _recording(tmp_path / 'rec', ('fl', 'rr'), seed=2, ticks=40, messy=False)
    replay = _replay(tmp_path / 'rec')
    segment = replay.segments[0]
    whole = _whole(replay, 'fl')
    data = replay.wheels['fl']

    def part(sel: slice) -> dict[str, tuple[Any, ...]]:
        return {'fl': (data.t_ns[sel], _Rows(*whole, sel), data.inputs['fz'][sel], None)}

    with WindowWriter(tmp_path / 'a', '/veh', ['fl', 'rr'], segment.values, 'brush') as w:
        w.write(part(slice(10, 20)))
        with pytest.raises(TyreRosError, match='fl.*before the last sample'):
            w.write(part(slice(5, 12)))
        with pytest.raises(TyreRosError, match="wheel 'rl'"):
            w.write({'rl': part(slice(0, 1))['fl']})
        back = part(slice(20, 23))
        back = {'fl': (back['fl'][0][::-1].copy(), *back['fl'][1:])}
        with pytest.raises(TyreRosError, match='stamp order'):
            w.write(back)
    with pytest.raises(TyreRosError, match='patches'):
        WindowWriter(tmp_path / 'b', '/veh', ['fl'], segment.values, 'brush', patches=-1)
    with pytest.raises(BagError, match='compression_level'):
        WindowWriter(tmp_path / 'c', '/veh', ['fl'], segment.values, 'brush',
                     compression_level=99)
    with pytest.raises(RuntimeError):   # the caller's error: the bag is finished all the same
        with WindowWriter(tmp_path / 'd', '/veh', ['fl'], segment.values, 'brush') as w:
            w.write(part(slice(0, 10)))
            raise RuntimeError
    with open_bag(tmp_path / 'd') as bag:
        assert sum(1 for _ in bag.messages(['/veh/fl/wrench'])) == 10 and not bag.truncated


# -- McapWriter.add_records: the bytes of add_message ----------------------------------------
def _record(cid: int, seq: int, log: int, pub: int, data: bytes) -> bytes:
    """A Message record, packed field by field (the reference)."""
    return (struct.pack('<BQHIQQ', 0x05, 22 + len(data), cid, seq & 0xFFFFFFFF, log, pub)
            + data)


_message = st.tuples(st.integers(0, 2), st.integers(0, 300), st.integers(0, 2**40),
                     st.integers(0, 2**40), st.integers(0, 2**33))


@settings(max_examples=80, deadline=None)
@given(messages=st.lists(_message, max_size=80),
       plan=st.lists(st.tuples(st.sampled_from(['records', 'one', 'flush']),
                               st.integers(1, 30)), max_size=12),
       chunk_size=st.sampled_from([1, 64, 700, 4096, 1 << 20]),
       compression=st.sampled_from(['zstd', '']), as_array=st.booleans())
def test_add_records_writes_the_bytes_of_add_message(messages: list[tuple[int, ...]],
                                                     plan: list[tuple[str, int]],
                                                     chunk_size: int, compression: str,
                                                     as_array: bool) -> None:
    files = []
    for bulk in (False, True):
        buf = io.BytesIO()
        w = McapWriter(buf, chunk_size=chunk_size, compression=compression)
        w.start('ros2', 'x')
        sid = w.register_schema('std_msgs/msg/String', 'ros2msg', b'string data')
        cids = [w.register_channel(f'/t{k}', 'cdr', sid) for k in range(3)]
        rows = [(cids[c], seq, log, pub, bytes([k % 251]) * n)
                for k, (c, n, log, pub, seq) in enumerate(messages)]
        pos = 0
        steps = [*plan, ('records', len(rows) + 1)]
        for what, count in steps:
            part = rows[pos:pos + count]
            if what == 'flush':
                w.flush()
                continue
            pos += len(part)
            if what == 'one' or not bulk:
                for cid, seq, log, pub, data in part:
                    w.add_message(cid, log, data, pub, sequence=seq & 0xFFFFFFFF)
            elif part:
                raw = b''.join(_record(*r) for r in part)
                sizes = [31 + len(r[4]) for r in part]
                records: Any = np.frombuffer(raw, dtype=np.uint8) if as_array else raw
                if count % 2:
                    w.add_records(records, sizes)
                else:
                    w.add_records(records, sizes, [r[0] for r in part], [r[2] for r in part])
        w.finish()
        files.append(buf.getvalue())
    assert files[0] == files[1]
    reader = make_reader(io.BytesIO(files[1]), validate_crcs=True)
    assert len(list(reader.iter_messages(log_time_order=False))) == len(messages)


def test_message_heads_checks_the_records() -> None:
    good = _record(1, 0, 5, 6, b'abc') + _record(2, 1, 7, 8, b'')
    cids, logs = message_heads(good, [34, 31])
    assert cids.tolist() == [1, 2] and logs.tolist() == [5, 7]
    uniform = _record(1, 0, 5, 6, b'ab') * 3
    assert message_heads(uniform, [33, 33, 33])[1].tolist() == [5, 5, 5]
    with pytest.raises(McapError, match='add up'):
        message_heads(good, [34, 30])
    with pytest.raises(McapError, match='record 0 .*length 25'):
        message_heads(good, [33, 32])
    with pytest.raises(McapError, match='opcode 6'):
        message_heads(b'\x06' + good[1:], [34, 31])
    with pytest.raises(McapError, match='at least 31'):
        message_heads(good[:34] + b'x' * 31, [34, 20, 11])
    w = McapWriter(io.BytesIO())
    w.start()
    w.register_channel('/a', 'cdr', 0)
    with pytest.raises(McapError, match='unknown channel id 2'):
        w.add_records(good, [34, 31])
    with pytest.raises(McapError, match='C-contiguous'):
        w.add_records(np.frombuffer(good * 2, dtype=np.uint8)[::2], [34, 31])


# -- BagWriter.write_records -----------------------------------------------------------------
def _records(writer: BagWriter, topic: str, logs: list[int], size: int = 12) -> bytes:
    cid, first = writer.claim_sequences(topic, len(logs))
    return b''.join(_record(cid, first + i, t, t, struct.pack('<4sd', b'\0\1\0\0', t * 0.5)
                            [:size]) for i, t in enumerate(logs))


def test_write_records_with_write_sequences_and_metadata(tmp_path: Path) -> None:
    bag = tmp_path / 'mixed'
    with BagWriter(bag, chunk_size=300) as writer:
        for topic in ('/a', '/b'):
            writer.add_topic(topic, 'std_msgs/msg/Float64')
        expected = []
        t = T0
        for round_ in range(20):
            for _ in range(3):
                writer.write('/a', struct.pack('<4sd', b'\0\1\0\0', t * 0.5), t)
                expected.append(('/a', t))
                t += 1
            logs = list(range(t, t + round_))
            raw = _records(writer, '/b' if round_ % 3 else '/a', logs)
            assert writer.write_records(raw, [43] * len(logs))
            expected += [('/b' if round_ % 3 else '/a', x) for x in logs]
            t += round_
        assert writer.write_records(b'', [])
        with pytest.raises(BagError, match='not a Message record'):
            writer.write_records(b'\x06' + raw[1:], [43] * len(logs))
        with pytest.raises(BagError, match='channel id 9'):
            writer.write_records(_record(9, 0, T0, T0, b'x' * 12), [43])
        with pytest.raises(BagError, match="unknown topic '/c'"):
            writer.claim_sequences('/c', 1)
    got = _file_messages(bag)
    assert [(g[0], g[1]) for g in got] == expected   # the order handed over
    for topic, items in _per_topic(got).items():
        assert [i[2] for i in items] == list(range(len(items))), topic   # sequences
        assert all(i[3] == struct.pack('<4sd', b'\0\1\0\0', i[0] * 0.5) for i in items)
    meta = _metadata(bag)
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    assert counts == {k: len(v) for k, v in _per_topic(got).items()}
    assert meta['message_count'] == len(expected)
    assert meta['starting_time']['nanoseconds_since_epoch'] == T0
    assert meta['duration']['nanoseconds'] == max(t for _, t in expected) - T0


def test_write_records_waits_for_room_and_never_drops(tmp_path: Path) -> None:
    bag = tmp_path / 'slow'
    n = 0
    with BagWriter(bag, chunk_size=1000, max_queue_bytes=500) as writer:
        writer.add_topic('/f', 'std_msgs/msg/Float64')
        for k in range(200):
            logs = list(range(T0 + n, T0 + n + k % 30))
            assert writer.write_records(_records(writer, '/f', logs), [43] * len(logs))
            n += len(logs)
        assert writer.dropped == 0
    assert [g[1] for g in _file_messages(bag)] == list(range(T0, T0 + n))


def _feed_records(writer: BagWriter, total: int, block: int) -> int:
    sent = 0
    while sent < total:
        logs = list(range(T0 + sent, T0 + min(total, sent + block)))
        writer.write_records(_records(writer, '/f', logs), [43] * len(logs))
        sent += len(logs)
    return sent


@pytest.mark.parametrize(('err', 'recover'), [
    (errno.ENOSPC, True), (errno.EIO, True), (errno.ENOSPC, False), (errno.EIO, False)])
def test_write_records_on_a_failing_disk(tmp_path: Path, err: int, recover: bool) -> None:
    bag = tmp_path / 'rec'
    writer = BagWriter(bag, chunk_size=2048,
                       open_sink=lambda p: FailingSink(p, 20_000, err, recover))
    writer.add_topic('/f', 'std_msgs/msg/Float64')
    sent = _feed_records(writer, 3000, 97)
    with pytest.raises(BagError) as info:
        writer.close()
    text = str(info.value)
    assert 'recording failed' in text and os.strerror(err) in text and '\n' not in text
    assert writer.error is not None
    got = [g[1] for g in _file_messages(bag)] if recover else []
    with open_bag(bag) as b:
        ours = [m.log_time_ns for m in b.messages()]
    assert 0 < len(ours) < sent and ours == list(range(T0, T0 + len(ours)))   # a prefix
    assert len(ours) + writer.lost == sent
    assert writer.complete is recover
    if recover:
        assert got == ours and len(ours) == writer.written
    assert not list(bag.glob('.*.reserve'))


def test_window_writer_on_a_real_full_disk(tmp_path: Path, small_tmpfs: Path) -> None:
    _recording(tmp_path / 'rec', ('fl', 'rr'), seed=4, ticks=3000, messy=False)
    replay = _replay(tmp_path / 'rec', patch_decimation=1)
    windows = _windows(replay, np.random.default_rng(1), True)
    out = small_tmpfs / 'out'
    segment = replay.segments[0]
    writer = WindowWriter(out, '/veh', list(replay.wheels), segment.values, 'brush',
                          compression='none', chunk_size=8192)
    for window in windows:
        writer.write(window)
    with pytest.raises(BagError, match='No space left'):
        writer.close()
    fast_output.write_bag(replay, tmp_path / 'ref')
    ref = _per_topic(_file_messages(tmp_path / 'ref'))
    got = _per_topic(_file_messages(out))
    assert 0 < sum(map(len, got.values())) < sum(map(len, ref.values()))
    for topic, items in got.items():
        assert items == ref[topic][:len(items)], topic   # a prefix of every topic
    assert (out / 'metadata.yaml').exists() and not list(out.glob('.*.reserve'))
    with open_bag(out) as bag:
        assert not bag.truncated
        assert bag.message_count == sum(map(len, got.values()))
