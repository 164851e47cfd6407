"""tyre_ros.bag.mcap_write: conformance with the ``mcap`` library as an independent reader,
comparison with ``mcap.writer.Writer`` on the same input, truncation, misuse."""

from __future__ import annotations

import io
import struct
import subprocess
import sys
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import zstandard
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.exceptions import McapError as LibMcapError
from mcap.reader import make_reader
from mcap.records import Chunk, DataEnd, Footer, Header, Message, MessageIndex, SummaryOffset
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from tyre_ros.bag import open_bag
from tyre_ros.bag.mcap_write import (
    COMPRESSION_NONE,
    COMPRESSION_ZSTD,
    MAGIC,
    OP_CHANNEL,
    OP_CHUNK_INDEX,
    OP_FOOTER,
    OP_METADATA_INDEX,
    OP_SCHEMA,
    OP_STATISTICS,
    McapError,
    McapWriter,
)

COMPRESSIONS = [COMPRESSION_ZSTD, COMPRESSION_NONE]
LIB_COMPRESSION = {COMPRESSION_ZSTD: CompressionType.ZSTD, COMPRESSION_NONE: CompressionType.NONE}
T0 = 1_700_000_000_000_000_000


@dataclass
class Script:
    """Calls to replay on both writers: ('schema'|'channel'|'message'|'flush'|'metadata', ...)."""

    steps: list[tuple[Any, ...]] = field(default_factory=list)


def _script(n: int = 300, shuffle_times: bool = False) -> Script:
    steps: list[tuple[Any, ...]] = [
        ('schema', 'std_msgs/msg/Float64', 'ros2msg', b'float64 data\n'),
        ('channel', '/a', 'cdr', 1, {'offered_qos_profiles': '- history: keep_last',
                                     'topic_type_hash': 'RIHS01_abc'}),
        ('channel', '/b', 'cdr', 1, {}),
        ('schema', 'geometry_msgs/msg/WrenchStamped', 'ros2msg', b'x' * 700),
        ('channel', '/w', 'cdr', 2, {'k': 'v\u00e9'}),  # non-ASCII metadata value
        ('channel', '/never', 'cdr', 2, {}),             # registered, no messages
    ]
    seq = {1: 0, 2: 0, 3: 0}
    for i in range(n):
        cid = (1, 2, 3)[i % 7 % 3]
        t = T0 + (i * 7919 % n if shuffle_times else i) * 1000
        steps.append(('message', cid, t, bytes([i % 256]) * (4 + i % 50), t + 5, seq[cid]))
        seq[cid] += 1
        if i == n // 2:
            steps.append(('flush',))
            steps.append(('channel', '/late', 'cdr', 1, {}))  # after the first chunks
        if i > n // 2 and i % 11 == 0:
            steps.append(('message', 5, t, b'late', t, 0))
    steps.append(('flush',))
    steps.append(('metadata', 'rosbag2', {'serialized_metadata': 'version: 9', 'ROS_DISTRO': 'j'}))
    steps.append(('metadata', 'other', {}))
    return Script(steps)


def _play(writer: Any, script: Script, library: str = 'test-lib') -> None:
    writer.start(profile='ros2', library=library)
    for step in script.steps:
        kind, args = step[0], step[1:]
        if kind == 'schema':
            writer.register_schema(*args)
        elif kind == 'channel':
            writer.register_channel(*args)
        elif kind == 'message':
            cid, t, data, pub, seq = args
            writer.add_message(cid, t, data, pub, sequence=seq)
        elif kind == 'flush':
            writer.flush()
        elif kind == 'metadata':
            writer.add_metadata(*args)
    writer.finish()


def _ours(script: Script, compression: str, chunk_size: int) -> bytes:
    buf = io.BytesIO()
    _play(McapWriter(buf, chunk_size=chunk_size, compression=compression), script)
    return buf.getvalue()


def _theirs(script: Script, compression: str, chunk_size: int) -> bytes:
    buf = io.BytesIO()
    _play(Writer(buf, chunk_size=chunk_size, compression=LIB_COMPRESSION[compression],
                 enable_crcs=True), script)
    return buf.getvalue()


def _expected_messages(script: Script) -> list[tuple[int, int, bytes, int, int]]:
    return [(s[1], s[2], s[3], s[4], s[5]) for s in script.steps if s[0] == 'message']


def _records(data: bytes) -> list[Any]:
    return list(StreamReader(io.BytesIO(data), validate_crcs=True, emit_chunks=True).records)


def _chunk_records(data: bytes) -> list[bytes]:
    """The uncompressed records of every chunk, in file order."""
    out = []
    for rec in _records(data):
        if isinstance(rec, Chunk):
            out.append(zstandard.ZstdDecompressor().decompress(
                rec.data, max_output_size=rec.uncompressed_size)
                if rec.compression == 'zstd' else rec.data)
    return out


# -- conformance ----------------------------------------------------------------------------
@pytest.mark.parametrize('compression', COMPRESSIONS)
def test_mcap_reader_reads_everything(compression: str) -> None:
    script = _script()
    data = _ours(script, compression, chunk_size=2048)
    assert data.startswith(MAGIC) and data.endswith(MAGIC)
    reader = make_reader(io.BytesIO(data), validate_crcs=True)
    header = reader.get_header()
    assert (header.profile, header.library) == ('ros2', 'test-lib')

    got = [(ch.id, m.log_time, m.data, m.publish_time, m.sequence)
           for _, ch, m in reader.iter_messages(log_time_order=False)]
    assert got == _expected_messages(script)  # all, in write order, byte-equal
    in_time = [m.log_time for _, _, m in reader.iter_messages()]
    assert in_time == sorted(in_time)

    summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    stats = summary.statistics
    expected = _expected_messages(script)
    counts: dict[int, int] = {}
    for cid, *_ in expected:
        counts[cid] = counts.get(cid, 0) + 1
    assert stats.message_count == len(expected)
    assert stats.channel_message_counts == counts
    assert (stats.schema_count, stats.channel_count, stats.metadata_count,
            stats.attachment_count) == (2, 5, 2, 0)
    assert stats.message_start_time == min(m[1] for m in expected)
    assert stats.message_end_time == max(m[1] for m in expected)
    assert stats.chunk_count == len(summary.chunk_indexes) > 3

    assert {i: (s.name, s.encoding, s.data) for i, s in summary.schemas.items()} == {
        1: ('std_msgs/msg/Float64', 'ros2msg', b'float64 data\n'),
        2: ('geometry_msgs/msg/WrenchStamped', 'ros2msg', b'x' * 700)}
    assert {i: (c.topic, c.message_encoding, c.schema_id, c.metadata)
            for i, c in summary.channels.items()} == {
        1: ('/a', 'cdr', 1, {'offered_qos_profiles': '- history: keep_last',
                             'topic_type_hash': 'RIHS01_abc'}),
        2: ('/b', 'cdr', 1, {}), 3: ('/w', 'cdr', 2, {'k': 'v\u00e9'}),
        4: ('/never', 'cdr', 2, {}), 5: ('/late', 'cdr', 1, {})}

    for index in summary.chunk_indexes:
        assert index.compression == compression
        chunk_rec = data[index.chunk_start_offset:index.chunk_start_offset + index.chunk_length]
        assert chunk_rec[0] == 0x06
        assert struct.unpack_from('<Q', chunk_rec, 1)[0] == index.chunk_length - 9
        assert index.message_start_time <= index.message_end_time
        assert index.message_index_length > 0
        end = index.chunk_start_offset + index.chunk_length + index.message_index_length
        assert min(index.message_index_offsets.values()) == (index.chunk_start_offset
                                                             + index.chunk_length)
        assert max(index.message_index_offsets.values()) < end

    assert [(m.name, m.length) for m in summary.metadata_indexes] == [
        ('rosbag2', summary.metadata_indexes[0].length), ('other', 9 + 4 + 5 + 4)]
    metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert metadata == {'rosbag2': {'serialized_metadata': 'version: 9', 'ROS_DISTRO': 'j'},
                        'other': {}}


@pytest.mark.parametrize('compression', COMPRESSIONS)
def test_stream_reader_validates_every_record(compression: str) -> None:
    data = _ours(_script(), compression, chunk_size=2048)
    records = list(StreamReader(io.BytesIO(data), validate_crcs=True).records)
    assert isinstance(records[0], Header) and isinstance(records[-1], Footer)
    assert sum(isinstance(r, Message) for r in records) == len(_expected_messages(_script()))
    data_end = [r for r in records if isinstance(r, DataEnd)]
    assert len(data_end) == 1 and data_end[0].data_section_crc != 0  # and validated
    chunks = [r for r in _records(data) if isinstance(r, Chunk)]
    assert all(c.uncompressed_crc != 0 for c in chunks)


@pytest.mark.parametrize('compression', COMPRESSIONS)
def test_message_indexes_point_at_their_messages(compression: str) -> None:
    script = _script(shuffle_times=True)
    data = _ours(script, compression, chunk_size=1500)
    records = _records(data)
    chunk_data = iter(_chunk_records(data))
    current = b''
    checked = 0
    for rec in records:
        if isinstance(rec, Chunk):
            current = next(chunk_data)
        elif isinstance(rec, MessageIndex):
            for log_time, offset in rec.records:
                assert current[offset] == 0x05
                cid, _, t = struct.unpack_from('<HIQ', current, offset + 9)
                assert (cid, t) == (rec.channel_id, log_time)
                checked += 1
    assert checked == len(_expected_messages(script))


def test_summary_crc_offsets_and_data_crc() -> None:
    data = _ours(_script(), COMPRESSION_ZSTD, chunk_size=4096)
    footer_at = len(data) - len(MAGIC) - 29
    assert data[footer_at] == OP_FOOTER
    summary_start, offset_start, crc = struct.unpack_from('<QQI', data, footer_at + 9)
    assert crc == zlib.crc32(data[summary_start:footer_at + 25])
    records = _records(data)
    offsets = [r for r in records if isinstance(r, SummaryOffset)]
    assert [o.group_opcode for o in offsets] == [
        OP_SCHEMA, OP_CHANNEL, OP_STATISTICS, OP_CHUNK_INDEX, OP_METADATA_INDEX]
    assert offsets[0].group_start == summary_start
    for off in offsets:
        pos = off.group_start
        while pos < off.group_start + off.group_length:
            assert data[pos] == off.group_opcode
            pos += 9 + struct.unpack_from('<Q', data, pos + 1)[0]
        assert pos == off.group_start + off.group_length
    assert data[offset_start] == 0x0E
    data_end_at = summary_start - 13
    assert data[data_end_at] == 0x0F
    assert struct.unpack_from('<I', data, data_end_at + 9)[0] == zlib.crc32(data[:data_end_at])


def test_empty_file_and_definitions_only() -> None:
    buf = io.BytesIO()
    w = McapWriter(buf)
    w.start('ros2', 'x')
    w.finish()
    summary = make_reader(io.BytesIO(buf.getvalue()), validate_crcs=True).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == 0 and not summary.chunk_indexes
    list(StreamReader(io.BytesIO(buf.getvalue()), validate_crcs=True).records)

    buf = io.BytesIO()
    w = McapWriter(buf)
    w.start('ros2', 'x')
    w.register_channel('/c', 'cdr', w.register_schema('a/msg/B', 'ros2msg', b'int8 a'))
    w.flush()  # nothing to write: no messages
    w.finish()
    reader = make_reader(io.BytesIO(buf.getvalue()), validate_crcs=True)
    summary = reader.get_summary()
    assert summary is not None and summary.channels[1].topic == '/c'
    assert list(reader.iter_messages()) == []


# -- same input as mcap.writer.Writer -------------------------------------------------------
@pytest.mark.parametrize('compression', COMPRESSIONS)
@pytest.mark.parametrize('chunk_size', [1, 200, 1000, 4096, 1 << 20])
def test_same_chunks_and_statistics_as_mcap_writer(compression: str, chunk_size: int) -> None:
    script = _script(shuffle_times=True)
    ours, theirs = _ours(script, compression, chunk_size), _theirs(script, compression, chunk_size)
    ours_sum = make_reader(io.BytesIO(ours), validate_crcs=True).get_summary()
    theirs_sum = make_reader(io.BytesIO(theirs), validate_crcs=True).get_summary()
    assert ours_sum is not None and theirs_sum is not None
    assert ours_sum.statistics == theirs_sum.statistics
    assert len(ours_sum.chunk_indexes) == len(theirs_sum.chunk_indexes)
    key = [(c.message_start_time, c.message_end_time, c.uncompressed_size,
            sorted(c.message_index_offsets)) for c in ours_sum.chunk_indexes]
    assert key == [(c.message_start_time, c.message_end_time, c.uncompressed_size,
                    sorted(c.message_index_offsets)) for c in theirs_sum.chunk_indexes]
    assert ours_sum.schemas == theirs_sum.schemas
    assert ours_sum.channels == theirs_sum.channels
    assert [m.name for m in ours_sum.metadata_indexes] == [
        m.name for m in theirs_sum.metadata_indexes]
    assert _chunk_records(ours) == _chunk_records(theirs)  # identical uncompressed chunks
    assert [r for r in _records(ours) if isinstance(r, MessageIndex)] == [
        r for r in _records(theirs) if isinstance(r, MessageIndex)]


_message = st.tuples(st.integers(1, 3), st.integers(0, 2**40), st.binary(max_size=300),
                     st.integers(0, 2**40), st.integers(0, 2**32 - 1))


@settings(max_examples=60, deadline=None)
@given(messages=st.lists(_message, max_size=80), chunk_size=st.integers(1, 3000),
       flushes=st.sets(st.integers(0, 80), max_size=5),
       compression=st.sampled_from(COMPRESSIONS))
def test_property_matches_mcap_writer(messages: list[tuple[int, int, bytes, int, int]],
                                      chunk_size: int, flushes: set[int],
                                      compression: str) -> None:
    steps: list[tuple[Any, ...]] = [('schema', 's', 'ros2msg', b'd'),
                                    ('channel', '/1', 'cdr', 1, {}),
                                    ('channel', '/2', 'cdr', 0, {'a': 'b'}),
                                    ('channel', '/3', 'cdr', 1, {})]
    for i, msg in enumerate(messages):
        if i in flushes:
            steps.append(('flush',))
        steps.append(('message', *msg))
    script = Script(steps)
    ours, theirs = _ours(script, compression, chunk_size), _theirs(script, compression, chunk_size)
    ours_r = make_reader(io.BytesIO(ours), validate_crcs=True)
    theirs_r = make_reader(io.BytesIO(theirs), validate_crcs=True)
    ours_sum, theirs_sum = ours_r.get_summary(), theirs_r.get_summary()
    assert ours_sum is not None and theirs_sum is not None
    assert ours_sum.statistics == theirs_sum.statistics
    assert len(ours_sum.chunk_indexes) == len(theirs_sum.chunk_indexes)
    assert _chunk_records(ours) == _chunk_records(theirs)
    got = [(c.id, m.log_time, m.data, m.publish_time, m.sequence)
           for _, c, m in ours_r.iter_messages(log_time_order=False)]
    assert got == _expected_messages(script)


# -- truncation and flush -------------------------------------------------------------------
@pytest.mark.parametrize('compression', COMPRESSIONS)
def test_truncated_after_first_chunk(tmp_path: Path, compression: str) -> None:
    script = _script()
    data = _ours(script, compression, chunk_size=2048)
    summary = make_reader(io.BytesIO(data)).get_summary()
    assert summary is not None
    first, second = summary.chunk_indexes[0], summary.chunk_indexes[1]
    first_end = first.chunk_start_offset + first.chunk_length + first.message_index_length
    n_first = len(_message_offsets(_chunk_records(data)[0]))
    assert 0 < n_first < len(_expected_messages(script))
    expected_payloads = _expected_messages(script)[:n_first]  # written in order

    for cut in (first_end, first_end + 5, second.chunk_start_offset + second.chunk_length // 2):
        path = tmp_path / f'cut_{cut}.mcap'
        path.write_bytes(data[:cut])
        with open_bag(path) as bag:
            got = [(m.log_time_ns, m.data, m.publish_time_ns) for m in bag.messages()]
            assert bag.truncated
        assert got == [(t, d, p) for _, t, d, p, _ in expected_payloads]

        seen = []
        with pytest.raises((LibMcapError, EOFError, struct.error)):
            for rec in StreamReader(io.BytesIO(data[:cut]), validate_crcs=True).records:
                if isinstance(rec, Message):
                    seen.append((rec.log_time, rec.data, rec.publish_time))
        assert seen == got


def _message_offsets(raw: bytes) -> list[int]:
    out, pos = [], 0
    while pos < len(raw):
        if raw[pos] == 0x05:
            out.append(pos)
        pos += 9 + struct.unpack_from('<Q', raw, pos + 1)[0]
    return out


def test_flush_puts_everything_in_the_file(tmp_path: Path) -> None:
    path = tmp_path / 'live.mcap'
    with path.open('wb') as fh:  # buffered: flush() must reach the OS
        w = McapWriter(fh, chunk_size=1 << 20)
        w.start('ros2', 'x')
        cid = w.register_channel('/c', 'cdr', w.register_schema('a/msg/B', 'ros2msg', b'int8 a'))
        for i in range(10):
            w.add_message(cid, T0 + i, bytes([i]), T0 + i, i)
        w.flush()
        assert w.chunk_count == 1 and w.message_count == 10
        with open_bag(path) as bag:  # the writer is still open: no summary yet
            assert [m.data for m in bag.messages()] == [bytes([i]) for i in range(10)]
            assert bag.topics['/c'].msg_type == 'a/msg/B'
        w.add_message(cid, T0 + 10, b'\x0a', T0 + 10, 10)
        w.finish()
        assert w.position == fh.tell()
    with open_bag(path) as bag:
        assert not bag.truncated and len(list(bag.messages())) == 11


# -- misuse ---------------------------------------------------------------------------------
def test_misuse_is_reported() -> None:
    with pytest.raises(McapError, match='compression'):
        McapWriter(io.BytesIO(), compression='lz4')
    with pytest.raises(McapError, match='chunk_size'):
        McapWriter(io.BytesIO(), chunk_size=0)
    w = McapWriter(io.BytesIO())
    with pytest.raises(McapError, match='start'):
        w.register_schema('a', 'b', b'')
    w.start()
    with pytest.raises(McapError, match='start'):
        w.start()
    with pytest.raises(McapError, match='schema id'):
        w.register_channel('/c', 'cdr', 3)
    cid = w.register_channel('/c', 'cdr', 0)
    with pytest.raises(McapError, match='channel id'):
        w.add_message(cid + 1, 0, b'', 0)
    w.add_message(cid, 0, b'', 0)
    w.finish()
    with pytest.raises(McapError, match='finished'):
        w.add_message(cid, 0, b'', 0)
    with pytest.raises(McapError, match='finished'):
        w.finish()


# -- BagWriter on top of it -----------------------------------------------------------------
_NO_MCAP = '''
import sys
class _Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('mcap', 'mcap_ros2'):
            raise ImportError('blocked: ' + name)
sys.meta_path.insert(0, _Block())
from tyre_ros.bag import BagWriter, open_bag
with BagWriter(sys.argv[1], chunk_size=256) as writer:
    writer.add_topic('/f', 'std_msgs/msg/Float64')
    for i in range(100):
        writer.write('/f', bytes(4) + i.to_bytes(8, 'little'), 1000 + i, 2000 + i)
with open_bag(sys.argv[1]) as bag:
    assert len(list(bag.messages())) == 100
assert not [m for m in sys.modules if m.split('.')[0] in ('mcap', 'mcap_ros2')]
'''


@pytest.mark.parametrize('compression', ['zstd', 'none'])
def test_bag_writer_needs_no_mcap_package(tmp_path: Path, compression: str) -> None:
    script = _NO_MCAP.replace('chunk_size=256', f'chunk_size=256, compression={compression!r}')
    bag = tmp_path / 'bag'
    subprocess.run([sys.executable, '-c', script, str(bag)], check=True, timeout=60)
    data = (bag / 'bag_0.mcap').read_bytes()
    reader = make_reader(io.BytesIO(data), validate_crcs=True)
    assert reader.get_header().library.startswith('tyre_ros')
    got = [(m.log_time, m.publish_time, m.sequence) for _, _, m in reader.iter_messages()]
    assert got == [(1000 + i, 2000 + i, i) for i in range(100)]
    summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.channel_message_counts == {1: 100}
    assert summary.statistics.chunk_count == len(summary.chunk_indexes) > 1
    assert {c.compression for c in summary.chunk_indexes} == {
        'zstd' if compression == 'zstd' else ''}
    assert [m.name for m in summary.metadata_indexes] == ['rosbag2']
    records = list(StreamReader(io.BytesIO(data), validate_crcs=True).records)
    assert [r.data_section_crc != 0 for r in records if isinstance(r, DataEnd)] == [True]


def test_failed_sink_write_keeps_the_chunk_for_the_next_try() -> None:
    class FlakySink(io.BytesIO):
        fail_next = False

        def write(self, data: Any, /) -> int:
            if self.fail_next:
                self.fail_next = False
                raise OSError(28, 'No space left on device')
            return super().write(data)

    sink = FlakySink()
    w = McapWriter(sink, chunk_size=1 << 20)
    w.start('ros2', 'x')
    cid = w.register_channel('/c', 'cdr', 0)
    for i in range(5):
        w.add_message(cid, i, bytes([i]), i, i)
    sink.fail_next = True
    with pytest.raises(OSError):
        w.flush()
    assert w.chunk_count == 0 and w.message_count == 5
    w.add_message(cid, 5, b'\x05', 5, 5)
    w.finish()
    reader = make_reader(io.BytesIO(sink.getvalue()), validate_crcs=True)
    assert [m.data for _, _, m in reader.iter_messages()] == [bytes([i]) for i in range(6)]
    list(StreamReader(io.BytesIO(sink.getvalue()), validate_crcs=True).records)
