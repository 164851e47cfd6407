"""``columnar_read.iter_event_windows`` against the per-message reader: the windows,
concatenated, are ``inputs.collect``'s ``Events`` read message by message (``bag.messages``
and ``FieldExtractor``), with the same skips and warnings, on clean, mixed, multi-file,
overlapping, index-less and damaged bags, for small and large ``min_events``."""

from __future__ import annotations

import random
import shutil
import struct
import sys
from pathlib import Path

import numpy as np
import pytest
from test_replay_columnar import damaged

from tyre_ros.bag import BagError, BagWriter, open_bag
from tyre_ros.replay import columnar_read
from tyre_ros.replay.columnar_read import NotColumnar, iter_event_windows
from tyre_ros.replay.inputs import collect, resolve

T0 = 1_700_000_000_000_000_000
LE, BE = b'\x00\x01\x00\x00', b'\x00\x00\x00\x00'
WHEELS = ('fl', 'rr')
INPUTS = ('speed', 'slip', 'alpha', 'fz')
OTHERS = ['/other', '/none', '/veh/fl/speed']


def f64(value: float, big: bool = False) -> bytes:
    return BE + struct.pack('>d', value) if big else LE + struct.pack('<d', value)


def string(text: bytes) -> bytes:
    return LE + struct.pack('<I', len(text) + 1) + text + b'\x00'


def vector3(x: float, y: float, z: float) -> bytes:
    return LE + struct.pack('<ddd', x, y, z)


def header(sec: int, nsec: int, frame: bytes, big: bool = False) -> bytes:
    if big:
        return BE + struct.pack('>iII', sec, nsec, len(frame) + 1) + frame + b'\x00'
    return LE + struct.pack('<iII', sec, nsec, len(frame) + 1) + frame + b'\x00'


TYPES = {'/other': 'std_msgs/msg/String', '/vec': 'geometry_msgs/msg/Vector3',
         '/f32': 'std_msgs/msg/Float32', '/i16': 'std_msgs/msg/Int16',
         '/hdr': 'std_msgs/msg/Header', '/joints': 'sensor_msgs/msg/JointState',
         '/vstamped': 'geometry_msgs/msg/Vector3Stamped'}


def topic_type(topic: str) -> str:
    return TYPES.get(topic, 'std_msgs/msg/Float64')


def write_bag(path: Path, messages: list[tuple[str, bytes, int]], *, compression: str = 'zstd',
              chunk_size: int = 1500, topics: list[str] | None = None) -> None:
    with BagWriter(path, chunk_size=chunk_size, compression=compression) as writer:
        for topic in topics or sorted({m[0] for m in messages}):
            writer.add_topic(topic, topic_type(topic))
        for topic, data, t in messages:
            writer.write(topic, data, t)


def ticks(n: int, rng: np.random.Generator, *, step: int = 1_000_000, jitter: bool = False,
          start: int = T0) -> list[tuple[str, bytes, int]]:
    """Four inputs a tick for both wheels (equal stamps, and with ``jitter`` stamps going
    back by up to 3 ticks: chunks overlapping in time)."""
    out = []
    for i in range(n):
        t = start + i * step
        for w in WHEELS:
            for name in INPUTS:
                stamp = t + int(rng.choice([0, 0, 7]))
                if jitter and rng.random() < 0.3:
                    stamp -= int(rng.integers(0, 3 * step))
                out.append((f'/veh/{w}/{name}', f64(float(rng.uniform(0.1, 9))), stamp))
    return out


# -- the two readers ------------------------------------------------------------------------
def per_message(path: Path, monkeypatch: pytest.MonkeyPatch, maps=(), others=OTHERS):
    """(Events or the error text, skips, warnings) of ``collect`` message by message."""
    with monkeypatch.context() as m:
        m.setattr(columnar_read, 'collect_columnar', lambda *a, **k: None)
        return _collected(path, maps, others)


def _collected(path, maps, others):
    try:
        with open_bag(path) as bag:
            try:
                events = collect(bag, resolve(bag, maps), others=others)
            except BagError as exc:
                events = str(exc)
            return events, [s.text() for s in bag.skips] + [bag.skip_summary()], \
                list(bag.warnings)
    except BagError as exc:
        return str(exc), [], []


def streamed(path: Path, maps=(), others=OTHERS, min_events: int = 7, prefetch=None):
    """Like ``per_message``, through the windows; a NotColumnar goes on to ``collect`` on
    the same bag (as the callers do). Also: the windows, and whether it fell back."""
    try:
        with open_bag(path) as bag:
            windows = []
            fell_back = False
            try:
                layout = resolve(bag, maps)
                for w in iter_event_windows(bag, layout, others, min_events=min_events,
                                            prefetch=prefetch):
                    windows.append(w)
                events = concat(windows, layout, others)
            except NotColumnar:
                fell_back = True
                try:
                    events = collect(bag, resolve(bag, maps), others=others)
                except BagError as exc:
                    events = str(exc)
            except BagError as exc:
                events = str(exc)
            return (events, [s.text() for s in bag.skips] + [bag.skip_summary()],
                    list(bag.warnings)), windows, fell_back
    except BagError as exc:
        return (str(exc), [], []), [], False


def concat(windows, layout, others):
    from tyre_ros.replay.inputs import Events, split_sources
    _, keys, constants, _ = split_sources(layout)
    extra = {t: [] for t in others}
    for w in windows:
        assert set(w.others) == set(others)
        for topic, messages in w.others.items():
            extra[topic].extend(messages)
    cols = [np.concatenate([getattr(w, n) for w in windows]) if windows else
            np.zeros(0, dtype=dt) for n, dt in (('order', np.int64), ('t_ns', np.int64),
                                                ('key', np.int32), ('value', np.float64))]
    return Events(*cols, tuple(keys), tuple(constants), extra)


def same(a, b) -> None:
    ea, eb = a[0], b[0]
    assert type(ea) is type(eb), (ea if isinstance(ea, str) else eb)
    if isinstance(ea, str):
        assert ea == eb
    else:
        for name, dtype in (('order', np.int64), ('t_ns', np.int64), ('key', np.int32),
                            ('value', np.float64)):
            x, y = getattr(ea, name), getattr(eb, name)
            assert x.dtype == y.dtype == dtype, name
            assert x.tobytes() == y.tobytes(), name
        assert ea.keys == eb.keys and ea.constants == eb.constants
        assert ea.others == eb.others
    assert a[1:] == b[1:]


def check_sizes(windows, min_events: int, most: int = 1) -> None:
    """Every window but the last: at least ``min_events`` events, fewer than ``min_events``
    + ``most`` (a message's events stay together); the last: fewer than that too."""
    for k, w in enumerate(windows):
        n = w.key.size
        assert w.order.size == w.t_ns.size == w.value.size == n
        assert n < min_events + most, (k, n)
        if k < len(windows) - 1:
            assert n >= min_events, (k, n)
        assert n or any(w.others.values())


def compare(path, monkeypatch, maps=(), others=OTHERS, min_events=7, most=1, expect_fast=True):
    ref = per_message(path, monkeypatch, maps, others)
    got, windows, fell_back = streamed(path, maps, others, min_events)
    same(got, ref)
    if not fell_back and not isinstance(got[0], str):
        check_sizes(windows, min_events, most)
    if expect_fast:
        assert not fell_back, 'the windows fell back on a bag they read'
    return ref, windows, fell_back


# -- clean bags -----------------------------------------------------------------------------
def test_bench_like_bag_in_windows(tmp_path, monkeypatch) -> None:
    """4 wheels x 4 Float64 inputs a tick (bench_replay's recording), many chunks."""
    rng = np.random.default_rng(0)
    messages = []
    for i in range(1500):
        for k, (w, n) in enumerate((w, n) for w in ('fl', 'fr', 'rl', 'rr') for n in INPUTS):
            messages.append((f'/veh/{w}/{n}', f64(float(rng.uniform(-5, 5))),
                             T0 + i * 2_000_000 + k))
    write_bag(tmp_path / 'rec', messages, chunk_size=8192)
    for min_events in (1, 7, 4096, 1 << 20):
        ref, windows, _ = compare(tmp_path / 'rec', monkeypatch, min_events=min_events)
        assert ref[0].order.size == 24000
        if min_events == 1:
            assert len(windows) == 24000
    # without the prefetch thread, and with one chunk read ahead: the same
    for prefetch in (0, 1):
        got, _, fell_back = streamed(tmp_path / 'rec', min_events=1000, prefetch=prefetch)
        same(got, ref)
        assert not fell_back


def test_windows_come_before_the_bag_is_read(tmp_path) -> None:
    rng = np.random.default_rng(1)
    write_bag(tmp_path / 'rec', ticks(400, rng), chunk_size=1024)
    seen: list[int] = []
    with open_bag(tmp_path / 'rec') as bag:
        total = bag.message_count
        stream = iter_event_windows(bag, resolve(bag), min_events=16, progress=seen.append)
        first = next(stream)
        assert first.key.size == 16 and first.order.tolist() == list(range(16))
        assert 0 < seen[-1] < total // 10     # a few chunks read, not the bag
        rest = list(stream)
    assert seen[-1] == total and sum(w.key.size for w in rest) + 16 == total


@pytest.mark.parametrize('compression', ['zstd', 'none'])
def test_mixed_channels_sizes_and_maps(tmp_path, monkeypatch, compression) -> None:
    """Float64 inputs (some big-endian) beside Strings, Vector3s and Headers of varying
    size in the same chunks; a scaled map, a topic mapped twice, a Time leaf, a field of
    another type, a constant; others topics (one absent, one an input)."""
    rng = np.random.default_rng(2)
    messages = ticks(300, rng)
    for k, (topic, data, t) in enumerate(messages):
        if k % 5 == 0:
            messages[k] = (topic, f64(struct.unpack('<d', data[4:])[0], big=True), t)
    extra = []
    for i in range(300):
        t = T0 + i * 1_000_000 + 3
        if i % 3 == 0:
            extra.append(('/other', string(b'x' * int(rng.integers(0, 9))), t))
        extra.append(('/vec', vector3(i, i * 0.5 - 3, -i), t + 1))
        extra.append(('/hdr', header(i, 1000 * i, b'f' * (i % 5), big=i % 4 == 0), t))
        big = i % 6 == 0
        extra.append(('/f32', (BE + struct.pack('>f', i / 7)) if big
                      else (LE + struct.pack('<f', -i / 7)), t + 2))
        extra.append(('/i16', (BE + struct.pack('>h', -i)) if big
                      else (LE + struct.pack('<h', i * 3)), t + 2))
    messages = sorted(messages + extra, key=lambda m: m[2])
    write_bag(tmp_path / 'rec', messages, compression=compression, chunk_size=1100)
    compare(tmp_path / 'rec', monkeypatch)
    maps = ['fl.fz=/veh/fl/fz*2.5', 'rr.speed=/veh/fl/speed', 'fl.alpha=/vec:y',
            'rr.camber=/hdr:stamp', 'fl.camber=0.01', 'rr.slip=/veh/rr/slip*-1',
            'rr.alpha=/f32', 'fl.slip=/i16*0.001']
    for min_events in (1, 7, 50, 1 << 20):
        ref, windows, _ = compare(tmp_path / 'rec', monkeypatch, maps, min_events=min_events,
                                  most=2)
    assert ref[0].others['/other'] and ref[0].others['/none'] == []
    assert ref[0].others['/veh/fl/speed'] == []          # an input: not among the others
    assert len(set(ref[0].key.tolist())) == 9           # 9 sources; fl.camber a constant


def test_topic_mapped_twice_keeps_its_events_together(tmp_path, monkeypatch) -> None:
    rng = np.random.default_rng(3)
    write_bag(tmp_path / 'rec', ticks(50, rng))
    maps = ['rr.speed=/veh/fl/speed', 'rr.slip=/veh/fl/speed*3']
    _, windows, _ = compare(tmp_path / 'rec', monkeypatch, maps, min_events=1, most=3)
    assert max(w.key.size for w in windows) == 3        # fl.speed, rr.speed, rr.slip
    for w in windows:
        assert len(set(w.order.tolist())) == 1


def test_overlapping_chunks_and_unsorted_chunks(tmp_path, monkeypatch) -> None:
    """Stamps going back by up to 3 ticks: chunks overlap in time and hold messages out of
    log-time order; equal stamps everywhere."""
    rng = np.random.default_rng(4)
    for chunk_size in (300, 2000):
        path = tmp_path / f'rec{chunk_size}'
        write_bag(path, ticks(200, rng, jitter=True), chunk_size=chunk_size)
        for min_events in (1, 7, 1 << 20):
            compare(path, monkeypatch, min_events=min_events)


def _multi_file(tmp_path: Path, name: str, parts: list[list[tuple[str, bytes, int]]],
                **kwargs) -> Path:
    out = tmp_path / name
    out.mkdir()
    for k, messages in enumerate(parts):
        src = tmp_path / f'{name}_part{k}'
        write_bag(src, messages, **kwargs)
        shutil.move(next(src.glob('*.mcap')), out / f'{chr(97 + k)}.mcap')
    return out


def test_multi_file_bags(tmp_path, monkeypatch) -> None:
    """Files merged by log time, file order on ties: interleaved and overlapping ranges,
    equal stamps across files, one topic in two files, a file of later times."""
    rng = np.random.default_rng(5)
    a = [(t, d, s) for t, d, s in ticks(200, rng) if '/fl/' in t]
    b = [(t, d, s) for t, d, s in ticks(200, rng, start=T0 + 50_000_000) if '/rr/' in t]
    b += [('/veh/fl/speed', f64(i), T0 + i * 1_000_000) for i in range(0, 200, 3)]  # ties
    b.sort(key=lambda m: m[2])
    c = [('/other', string(b'late'), T0 + 10 ** 9 + i) for i in range(5)]
    c += [('/veh/fl/fz', f64(-i), T0 + 120_000_000 + i * 999_999) for i in range(40)]
    path = _multi_file(tmp_path, 'multi', [a, b, c], chunk_size=700)
    for min_events in (1, 7, 333, 1 << 20):
        compare(path, monkeypatch, min_events=min_events)
    compare(path, monkeypatch, ['rr.speed=/veh/fl/speed'], min_events=5, most=2)
    # files whose chunks overlap in time and hold unsorted messages
    d = ticks(120, rng, jitter=True)
    path = _multi_file(tmp_path, 'jitter', [d[0::2], d[1::2], d[::5]], chunk_size=400)
    for min_events in (1, 7, 1 << 20):
        compare(path, monkeypatch, min_events=min_events)


def test_multi_file_messages_merge_by_time_then_file(tmp_path) -> None:
    """The per-message reader itself (the reference above): files with different channel
    ids, merged by log time, file order on ties (each file's own topics: the merge once
    gave every file the last file's channel table and number)."""
    a = [('/veh/fl/speed', f64(1), T0 + 2 * i) for i in range(30)]
    b = [(('/other', '/veh/rr/fz', '/veh/fl/speed')[i % 3], string(b'b') if i % 3 == 0
          else f64(2), T0 + i) for i in range(60)]
    path = _multi_file(tmp_path, 'multi', [a, b], chunk_size=300)
    want = sorted([(t, 0, k, topic) for k, (topic, _, t) in enumerate(a)]
                  + [(t, 1, k, topic) for k, (topic, _, t) in enumerate(b)])
    with open_bag(path) as bag:
        got = [(m.log_time_ns, m.topic) for m in bag.messages()]
    assert got == [(t, topic) for t, _, _, topic in want]


@pytest.mark.parametrize('seed', range(12))
def test_random_bags(tmp_path, monkeypatch, seed) -> None:
    """Random stamps (steps, equal stamps, going back), sizes, files, chunk sizes,
    compression, maps and window sizes."""
    rng = np.random.default_rng(100 + seed)
    r = random.Random(seed)
    n_files = r.choice([1, 1, 2, 3])
    topics = [f'/veh/{w}/{n}' for w in WHEELS for n in INPUTS] + ['/other', '/hdr', '/vec']
    parts: list[list[tuple[str, bytes, int]]] = [[] for _ in range(n_files)]
    t = T0
    for _ in range(r.randint(0, 600)):
        t += r.choice([0, 0, 1, 1000, 10 ** 6])
        stamp = t - (r.randint(0, 5 * 10 ** 6) if r.random() < 0.1 else 0)
        topic = r.choice(topics)
        if topic == '/other':
            data = string(b'o' * r.randint(0, 12))
        elif topic == '/hdr':
            data = header(r.randint(-5, 5), r.randint(0, 10 ** 9 - 1), b'h' * r.randint(0, 6),
                          big=r.random() < 0.3)
        elif topic == '/vec':
            data = vector3(*rng.uniform(-1, 1, 3))
        else:
            data = f64(float(rng.normal()), big=r.random() < 0.1)
        parts[r.randrange(n_files)].append((topic, data, stamp))
    for part in parts:     # every file declares every topic (resolve finds the inputs)
        part.sort(key=lambda m: m[2] if r.random() < 0.8 else 0)
    kwargs = dict(compression=r.choice(['zstd', 'none']),
                  chunk_size=r.choice([200, 900, 1 << 20]), topics=topics)
    if n_files == 1:
        write_bag(tmp_path / 'rec', parts[0], **kwargs)
        path = tmp_path / 'rec'
    else:
        path = _multi_file(tmp_path, 'rec', parts, **kwargs)
    maps = r.choice([[], ['fl.fz=/veh/fl/fz*2.5'], ['rr.speed=/veh/fl/speed'],
                     ['fl.alpha=/vec:z', 'rr.camber=/hdr:stamp'], ['rr.camber=0.01']])
    compare(path, monkeypatch, maps, min_events=r.choice([1, 7, 64, 1 << 20]), most=2)


# -- per-chunk fallbacks --------------------------------------------------------------------
def _mcap_writer_bag(path: Path, messages, *, message_index: bool, chunked: bool = True,
                     chunk_size: int = 600) -> None:
    """A bare .mcap by the mcap library: without Message Index records, or without chunks."""
    from mcap.writer import CompressionType, IndexType, Writer

    from tyre_ros.bag.msgdefs import message_definition
    from tyre_ros.bag.qos import qos_yaml_text
    from tyre_ros.bag.writer import RECORDED_DEFAULT_QOS
    index = IndexType.ALL if message_index else IndexType.CHUNK
    with open(path, 'wb') as fh:
        w = Writer(fh, chunk_size=chunk_size, compression=CompressionType.ZSTD,
                   index_types=index, use_chunking=chunked)
        w.start('ros2', 'test')
        channels = {}
        for topic in sorted({m[0] for m in messages}):
            d = message_definition(topic_type(topic))
            sid = w.register_schema(d.msg_type, d.encoding, d.text.encode())
            channels[topic] = w.register_channel(
                topic, 'cdr', sid, {'offered_qos_profiles': qos_yaml_text([RECORDED_DEFAULT_QOS])})
        for seq, (topic, data, t) in enumerate(messages):
            w.add_message(channels[topic], t, data, t, seq)
        w.finish()


def test_chunks_without_message_indexes(tmp_path, monkeypatch) -> None:
    """Fixed-size chunks need no index; chunks of mixed sizes without one are read by the
    per-message chunk reader, chunk by chunk (no fallback of the whole bag)."""
    rng = np.random.default_rng(6)
    inputs = ticks(150, rng)
    mixed = sorted(inputs + [('/other', string(b'z' * (i % 7)), T0 + i * 3_000_001)
                             for i in range(50)], key=lambda m: m[2])
    for name, messages in (('fixed', inputs), ('mixed', mixed)):
        for message_index in (False, True):
            path = tmp_path / f'{name}_{message_index}.mcap'
            _mcap_writer_bag(path, messages, message_index=message_index)
            with open_bag(path) as bag:
                assert any(c.index_offsets for c in bag._mcaps[0][0].chunks) == message_index
            calls: list[int] = []
            real = columnar_read._slow

            def counted(*a, calls=calls, real=real):
                calls.append(1)
                return real(*a)

            monkeypatch.setattr(columnar_read, '_slow', counted)
            for min_events in (1, 7, 1 << 20):
                compare(path, monkeypatch, min_events=min_events)
            monkeypatch.setattr(columnar_read, '_slow', real)
            assert bool(calls) == (name == 'mixed' and not message_index)


def test_log_times_beyond_int64_and_orphans(tmp_path, monkeypatch) -> None:
    """A message whose log time is beyond int64 makes its chunk unreadable (skipped and
    reported); messages of a channel without a Channel record are orphans (reported):
    in fixed-size chunks (all wanted, or with others) and in chunks of mixed sizes."""
    rng = np.random.default_rng(11)
    inputs = ticks(60, rng)
    cases = {'fixed': inputs,
             'unwanted': sorted(inputs + [('/vec', vector3(1, 2, 3)[:12], T0 + i * 999_999)
                                          for i in range(60)], key=lambda m: m[2]),
             'mixed': sorted(inputs + [('/other', string(b'q' * (i % 4)), T0 + i * 999_999)
                                       for i in range(60)], key=lambda m: m[2])}
    for name, messages in cases.items():
        messages = list(messages)
        messages[200] = (messages[200][0], messages[200][1], 2 ** 63 + 5)
        path = tmp_path / f'{name}.mcap'
        _mcap_writer_bag(path, messages, message_index=True)
        ref, _, _ = compare(path, monkeypatch, min_events=5)
        assert any('beyond the int64 range' in s for s in ref[1])
    # orphans: a channel's record lost (the same in memory for both readers)
    real_open = open_bag

    def without_a_channel(path):
        bag = real_open(path)
        channels = bag._mcaps[0][0].channels
        del channels[next(c for c, ch in channels.items() if ch[0] == '/veh/rr/slip')]
        return bag

    monkeypatch.setattr(sys.modules[__name__], 'open_bag', without_a_channel)
    for name, messages in cases.items():
        path = tmp_path / f'orphans_{name}'
        write_bag(path, messages, chunk_size=900)
        ref, _, _ = compare(path, monkeypatch, min_events=5)
        assert any('no Channel record' in s for s in ref[1])


def test_known_up_front_raises_before_the_first_window(tmp_path, monkeypatch) -> None:
    """.db3, messages outside chunks, a field not at a fixed offset, a joint by name: the
    call itself raises; ``collect`` reads them message by message."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    db3 = tmp_path / 'db3'
    with Writer(db3, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conns = {t: writer.add_connection(t, 'std_msgs/msg/Float64', typestore=store)
                 for t in (f'/veh/fl/{n}' for n in INPUTS)}
        for i in range(20):
            for conn in conns.values():
                writer.write(conn, T0 + i, f64(i))
    rng = np.random.default_rng(7)
    loose = tmp_path / 'loose.mcap'
    _mcap_writer_bag(loose, ticks(20, rng), message_index=True, chunked=False)
    stamped = tmp_path / 'stamped'
    write_bag(stamped, ticks(20, rng) + [('/vstamped', header(1, 2, b'ab') + b'\x00' * 26,
                                          T0 + 5)])
    cases = [(db3, []), (loose, []), (stamped, ['fl.alpha=/vstamped:vector.x'])]
    for path, maps in cases:
        with open_bag(path) as bag:
            layout = resolve(bag, maps)
            with pytest.raises(NotColumnar):
                iter_event_windows(bag, layout, OTHERS)
        got = _collected(path, maps, OTHERS)
        same(got, per_message(path, monkeypatch, maps))
    with open_bag(stamped) as bag:
        with pytest.raises(ValueError, match='min_events 0'):
            iter_event_windows(bag, resolve(bag), min_events=0)


def test_a_chunk_starting_before_its_start_time_raises_mid_stream(tmp_path,
                                                                 monkeypatch) -> None:
    """Found only when that chunk is read: windows came, then NotColumnar; ``collect`` on
    the same bag then gives what the per-message reader's lazy merge gives."""
    rng = np.random.default_rng(8)
    write_bag(tmp_path / 'rec', ticks(300, rng), chunk_size=1000)

    def opened():
        bag = open_bag(tmp_path / 'rec')
        chunks = sorted(bag._mcaps[0][0].chunks, key=lambda c: c.start)
        chunks[len(chunks) // 2].start += 1      # as a summary saying so would
        return bag

    with opened() as bag:
        got = []
        with pytest.raises(NotColumnar):
            for w in iter_event_windows(bag, resolve(bag), OTHERS, min_events=8):
                got.append(w)
        assert got
        events = collect(bag, resolve(bag), others=OTHERS)
    with monkeypatch.context() as m:
        m.setattr(columnar_read, 'collect_columnar', lambda *a, **k: None)
        with opened() as bag:
            ref = collect(bag, resolve(bag), others=OTHERS)
    same((events, [], []), (ref, [], []))


def test_bad_values_raise_the_per_message_error(tmp_path, monkeypatch) -> None:
    """An unknown encapsulation or a message too short for its field: the windows stop
    (NotColumnar) and ``collect`` raises the per-message error, with its numbering."""
    rng = np.random.default_rng(9)
    for k, bad in enumerate((b'\x00\x07\x00\x00' + bytes(8), LE + bytes(3))):
        messages = ticks(100, rng)
        messages[250] = (messages[250][0], bad, messages[250][2])
        write_bag(tmp_path / f'rec{k}', messages, chunk_size=800)
        ref = per_message(tmp_path / f'rec{k}', monkeypatch)
        assert isinstance(ref[0], str) and 'message' in ref[0]
        got, windows, fell_back = streamed(tmp_path / f'rec{k}', min_events=4)
        assert fell_back and windows
        same(got, ref)


# -- damaged files --------------------------------------------------------------------------
@pytest.mark.parametrize('compression', ['zstd', 'none'])
def test_damaged_files(tmp_path, monkeypatch, compression) -> None:
    """Truncations, bit flips and header flips, in one- and two-file bags: the same events,
    errors, skip reports and warnings as the per-message reader."""
    rng = np.random.default_rng(10)
    messages = sorted(ticks(150, rng, jitter=True)
                      + [('/other', string(b'y' * (i % 5)), T0 + i * 2_000_003)
                         for i in range(60)], key=lambda m: m[2])
    src = tmp_path / 'src'
    write_bag(src, messages, compression=compression, chunk_size=900)
    data = next(src.glob('*.mcap')).read_bytes()
    second = tmp_path / 'second'
    write_bag(second, ticks(80, rng, start=T0 + 40_000_000), compression=compression,
              chunk_size=700)
    second_data = next(second.glob('*.mcap')).read_bytes()
    r = random.Random(12)
    for i in range(30):
        b = damaged(data, r, i % 3)
        if i % 2:
            path = tmp_path / f'bad{i}.mcap'
            path.write_bytes(bytes(b))
        else:
            path = tmp_path / f'bad{i}'
            path.mkdir()
            (path / 'a.mcap').write_bytes(bytes(b))
            (path / 'b.mcap').write_bytes(second_data)
        for min_events in (1, 7, 1 << 20):
            compare(path, monkeypatch, min_events=min_events, expect_fast=False)
