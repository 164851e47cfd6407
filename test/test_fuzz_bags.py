"""Fuzzed bags through the reader: never a crash, a hang or data dropped without a word.

A small recording written by the project's ``BagWriter`` (zstd and uncompressed chunks) is
corrupted in seeded, generated ways (bit flips, truncations, record length fields set to
huge or slightly wrong values, chunk index entries changed with the summary CRC made to
match, flips in record headers). For every case: opening either fails with a one-line
``BagError`` or the bag opens; ``verify()`` and iteration then never raise, never invent
a message, and when anything of the recording is missing the loss is in ``skips`` (counted
where the file still tells). Each case runs under a faulthandler timeout. Then the
reproducers of issue 13 (items 7-9): 2^40 lengths, a 1.6 GB uncompressed size, a
metadata.yaml nested 5000 deep, a .db3 with a text timestamp and NULL data, a FIFO named
like a bag file, metadata paths pointing out of the bag directory.
"""

from __future__ import annotations

import faulthandler
import os
import random
import shutil
import sqlite3
import struct
import sys
import tracemalloc
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from tyre_ros.bag import BagError, BagWriter, open_bag

BAGS = Path(__file__).resolve().parents[1].parent / 'shared' / 'refdata' / 'bags'
N = 300                      #: messages per topic
TOPICS = ('/a', '/b')
CASE_TIMEOUT_S = 30.0        #: a case taking longer is a hang: the test process dumps and dies
CASES = 150                  #: fuzzed files per compression


def f64(value: float) -> bytes:
    """std_msgs/msg/Float64 as CDR (little endian)."""
    return b'\x00\x01\x00\x00' + struct.pack('<d', value)


def write_bag(path: Path, compression: str = 'zstd') -> Path:
    with BagWriter(path, chunk_size=2048, compression=compression) as writer:
        for topic in TOPICS:
            writer.add_topic(topic, 'std_msgs/msg/Float64')
        for i in range(N):
            writer.write('/a', f64(i), 1_000 + 10 * i)
            writer.write('/b', f64(-i), 1_005 + 10 * i)
    return next(path.glob('*.mcap'))


@contextmanager
def deadline(seconds: float = CASE_TIMEOUT_S) -> Iterator[None]:
    faulthandler.dump_traceback_later(seconds, exit=True, file=sys.__stderr__)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()


def records(data: bytes, start: int = 8, end: int | None = None) -> list[tuple[int, int, int]]:
    """(offset, opcode, length) of the records from ``start``."""
    out, pos, end = [], start, len(data) if end is None else end
    while pos + 9 <= end:
        op, length = data[pos], struct.unpack_from('<Q', data, pos + 1)[0]
        out.append((pos, op, length))
        if op == 0x02 or pos + 9 + length > end:
            break
        pos += 9 + length
    return out


def summary_start(data: bytes) -> int:
    return int(struct.unpack_from('<Q', data, len(data) - 8 - 29 + 9)[0])


def fix_summary_crc(data: bytearray) -> None:
    footer = len(data) - 8 - 29
    start = summary_start(bytes(data))
    crc = zlib.crc32(bytes(data[footer:footer + 25]), zlib.crc32(bytes(data[start:footer])))
    struct.pack_into('<I', data, footer + 25, crc)


def mutations(data: bytes, rng: random.Random, count: int) -> Iterator[tuple[str, bytes]]:
    recs = records(data)
    chunk_indexes = [pos for pos, op, _ in records(data, summary_start(data),
                                                    len(data) - 8 - 29) if op == 0x08]
    for i in range(count):
        b = bytearray(data)
        kind = i % 5
        if kind == 0:
            for _ in range(rng.randint(1, 3)):
                b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
            yield 'bit flips', bytes(b)
        elif kind == 1:
            yield 'truncation', bytes(b[:rng.randrange(len(b))])
        elif kind == 2:
            pos, op, length = rng.choice(recs)
            new = rng.choice([1 << 40, 2 ** 64 - 1, 1_600_000_000,
                              length ^ (1 << rng.randrange(40)),
                              max(0, length + rng.randint(-64, 64)), 0])
            struct.pack_into('<Q', b, pos + 1, new)
            yield f'length of record 0x{op:02x} at {pos} -> {new}', bytes(b)
        elif kind == 3:
            pos = rng.choice(chunk_indexes)
            field = rng.randrange(4)   # start, end, chunk offset, chunk length
            old = struct.unpack_from('<Q', b, pos + 9 + 8 * field)[0]
            new = rng.choice([1 << 40, 0, rng.randrange(len(b)),
                              max(0, old + rng.randint(-99, 99))])
            struct.pack_into('<Q', b, pos + 9 + 8 * field, new)
            fix_summary_crc(b)         # past the CRC: the index itself must be checked
            yield f'chunk index at {pos} field {field} -> {new}', bytes(b)
        else:
            pos, op, length = rng.choice(recs)
            at = pos + 9 + rng.randrange(max(1, min(48, length)))
            if at < len(b):
                b[at] ^= 1 << rng.randrange(8)
            yield f'header flip in record 0x{op:02x} at {pos}', bytes(b)


@pytest.fixture(scope='module', params=['zstd', 'none'])
def original(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
             ) -> tuple[bytes, list[tuple[str, int, bytes]]]:
    mcap = write_bag(tmp_path_factory.mktemp('fuzz') / 'rec', request.param)
    with open_bag(mcap) as bag:
        messages = [(m.topic, m.log_time_ns, m.data) for m in bag.messages()]
        assert bag.verify() == [] and not bag.warnings
    assert len(messages) == 2 * N
    return mcap.read_bytes(), messages


def test_fuzzed_bags_never_crash_hang_or_lose_data_silently(
        original: tuple[bytes, list[tuple[str, int, bytes]]], tmp_path: Path) -> None:
    data, reference = original
    ref_set = set(reference)
    rng = random.Random(20261215)
    path = tmp_path / 'fuzzed.mcap'
    tally = {'refused': 0, 'intact': 0, 'reported': 0}
    for name, mutated in mutations(data, rng, CASES):
        path.write_bytes(mutated)
        with deadline():
            try:
                bag = open_bag(path)
            except BagError as exc:
                assert '\n' not in str(exc) and str(path) in str(exc), (name, str(exc))
                tally['refused'] += 1
                continue
            with bag:
                skips = bag.verify()
                got = [(m.topic, m.log_time_ns, m.data) for m in bag.messages()]
                assert bag.skips == skips, name           # iterating found nothing new
        assert set(got) <= ref_set, name                   # nothing invented
        assert bag.message_count == len(got), name         # verified counts are true
        if got == reference:
            tally['intact'] += 1
            continue
        assert skips, f'{name}: {len(got)} of {len(reference)} messages, nothing reported'
        tally['reported'] += 1
        if all(s.messages is not None for s in skips):     # the lost counts add up
            assert len(got) + sum(s.messages or 0 for s in skips) == len(reference), name
        for item in skips:
            assert str(path) in item.text() and '\n' not in item.text()
    print(f'{CASES} fuzzed bags: {tally}')
    assert tally['reported'] > CASES // 4                  # the corruptions did hit data


def test_a_bit_flip_in_a_chunk_is_reported_with_counts_and_topics(tmp_path: Path) -> None:
    mcap = write_bag(tmp_path / 'rec')
    data = bytearray(mcap.read_bytes())
    chunks = [pos for pos, op, _ in records(bytes(data)) if op == 0x06]
    data[chunks[2] + 80] ^= 0x10
    mcap.write_bytes(bytes(data))
    with open_bag(tmp_path / 'rec') as bag:
        # before verify(): the summary's counts; iterating finds and reports the damage
        assert bag.message_count == 2 * N and not bag.skips
        got = list(bag.messages())
        (skip,) = bag.skips
        assert skip.offset == chunks[2] and skip.file == mcap
        assert skip.messages == 2 * N - len(got) > 0
        assert set(skip.topics) == set(TOPICS) and sum(skip.topics.values()) == skip.messages
        assert f'offset {chunks[2]}' in bag.skip_summary() or str(skip.messages) in \
            bag.skip_summary()
    with open_bag(tmp_path / 'rec') as bag:
        bag.verify()  # up front: the counts become those of the readable data
        assert bag.message_count == len(got) and bag.truncated
        assert any('message_count' in d for d in bag.disagreements)


@pytest.mark.parametrize('where', ['data record', 'chunk index', 'header record'])
def test_huge_lengths_allocate_nothing(where: str, tmp_path: Path) -> None:
    mcap = write_bag(tmp_path / 'rec')
    data = bytearray(mcap.read_bytes())
    recs = records(bytes(data))
    if where == 'data record':
        pos = [p for p, op, _ in recs if op == 0x06][3]
        struct.pack_into('<Q', data, pos + 1, 1 << 40)
    elif where == 'chunk index':
        pos = [p for p, op, _ in records(bytes(data), summary_start(bytes(data)),
                                         len(data) - 37) if op == 0x08][0]
        struct.pack_into('<Q', data, pos + 9 + 24, 1 << 40)   # chunk length
        fix_summary_crc(data)
    else:
        struct.pack_into('<Q', data, 9, 1_600_000_000)        # the Header record
    mcap.write_bytes(bytes(data))
    tracemalloc.start()
    try:
        with deadline(), open_bag(mcap) as bag:
            bag.verify()
            got = list(bag.messages())
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 64 << 20, peak
    if where == 'chunk index':   # the data section is intact: a scan reads all of it
        assert len(got) == 2 * N and any('summary' in w for w in bag.warnings)
    elif where == 'data record':
        assert 0 < len(got) < 2 * N and bag.skips


def test_a_claimed_uncompressed_size_of_1_6_gb_is_not_allocated(tmp_path: Path) -> None:
    mcap = write_bag(tmp_path / 'rec')
    data = bytearray(mcap.read_bytes())
    pos = [p for p, op, _ in records(bytes(data)) if op == 0x06][1]
    struct.pack_into('<Q', data, pos + 9 + 16, 1_600_000_000)  # chunk: uncompressed size
    mcap.write_bytes(bytes(data))
    tracemalloc.start()
    try:
        with deadline(), open_bag(mcap) as bag:
            skips = bag.verify()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 64 << 20, peak
    assert len(skips) == 1 and skips[0].offset == pos and skips[0].messages


def test_damaged_summary_falls_back_to_the_data_section(tmp_path: Path) -> None:
    mcap = write_bag(tmp_path / 'rec')
    data = bytearray(mcap.read_bytes())
    start = summary_start(bytes(data))
    data[start + 20] ^= 0xFF          # the CRC no longer holds
    mcap.write_bytes(bytes(data))
    with open_bag(mcap) as bag:
        assert bag.message_count == 2 * N and len(list(bag.messages())) == 2 * N
        assert any('summary CRC mismatch' in w for w in bag.warnings) and not bag.skips


def test_metadata_nested_5000_deep_is_reported_and_the_mcap_still_read(tmp_path: Path
                                                                       ) -> None:
    write_bag(tmp_path / 'rec')
    (tmp_path / 'rec' / 'metadata.yaml').write_text(
        'rosbag2_bagfile_information: ' + '[' * 5000 + ']' * 5000)
    with deadline(), open_bag(tmp_path / 'rec') as bag:
        assert bag.metadata is None and bag.message_count == 2 * N
        (warning,) = [w for w in bag.warnings if 'metadata.yaml' in w]
        assert 'nested deeper than' in warning and 'line 1' in warning


def _db3(path: Path, bad_rows: bool) -> None:
    conn = sqlite3.connect(path)
    conn.executescript(
        'CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT);'
        'CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT, type TEXT, '
        'serialization_format TEXT, offered_qos_profiles TEXT, type_description_hash TEXT);'
        'CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT, '
        'encoding TEXT, encoded_message_definition TEXT, type_description_hash TEXT);'
        'CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp INTEGER, '
        'data BLOB);')
    conn.execute("INSERT INTO schema VALUES (4, 'jazzy')")
    conn.execute("INSERT INTO topics VALUES (1, '/a', 'std_msgs/msg/Float64', 'cdr', '', '')")
    conn.execute("INSERT INTO message_definitions VALUES (1, 'std_msgs/msg/Float64', "
                 "'ros2msg', 'float64 data', '')")
    for i in range(10):
        conn.execute('INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?, ?)',
                     (1_000 + i, f64(i)))
    if bad_rows:
        conn.execute("INSERT INTO messages (topic_id, timestamp, data) VALUES (1, 'x', NULL)")
        conn.execute('INSERT INTO messages (topic_id, timestamp, data) VALUES (9, 5, ?)',
                     (f64(0),))
    conn.commit()
    conn.close()


def test_db3_with_a_text_timestamp_and_null_data(tmp_path: Path) -> None:
    _db3(tmp_path / 'good.db3', False)
    _db3(tmp_path / 'bad.db3', True)
    with open_bag(tmp_path / 'good.db3') as bag:
        assert bag.message_count == 10 and bag.verify() == []
    with open_bag(tmp_path / 'bad.db3') as bag:
        assert bag.message_count == 10
        assert [m.log_time_ns for m in bag.messages()] == [1_000 + i for i in range(10)]
        skips = bag.skips
        assert sorted((s.offset, s.messages, s.unit) for s in skips) == [(11, 1, 'row'),
                                                                          (12, 1, 'row')]
        assert '/a' in skips[0].topics and 'channel id 9' in skips[1].topics


def test_fuzzed_db3_files(tmp_path: Path) -> None:
    """Bit flips and truncations of a .db3: a one-line BagError, or fewer messages only
    with a skip or a warning (found this way: a topics row whose id became NULL hid its
    messages, SQL's NULL logic keeping them out of both the valid and the skipped rows)."""
    _db3(tmp_path / 'good.db3', False)
    data = (tmp_path / 'good.db3').read_bytes()
    rng = random.Random(1)
    path = tmp_path / 'fuzzed.db3'
    for i in range(200):
        b = bytearray(data)
        for _ in range(rng.randint(1, 8)):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        path.write_bytes(bytes(b[:rng.randrange(len(b))] if i % 4 == 0 else b))
        with deadline():
            try:
                bag = open_bag(path)
            except BagError as exc:
                assert '\n' not in str(exc)
                continue
            with bag:
                got = len(list(bag.messages()))
                if got < 10:
                    assert bag.skips or bag.warnings, i


def test_a_fifo_named_like_a_bag_file_is_not_opened(tmp_path: Path) -> None:
    write_bag(tmp_path / 'rec')
    os.mkfifo(tmp_path / 'rec' / 'x_0.mcap')
    os.mkfifo(tmp_path / 'alone.mcap')
    with deadline():
        with open_bag(tmp_path / 'rec') as bag:
            assert bag.message_count == 2 * N
            assert any('x_0.mcap' in w and 'not a regular file' in w for w in bag.warnings)
        with pytest.raises(BagError, match='neither a regular file nor a directory'):
            open_bag(tmp_path / 'alone.mcap')


SECRET = 'root:x:0:0 secret line that must never be echoed'


@pytest.mark.parametrize('entry', ['/etc/passwd', '../outside.mcap', 'link.mcap',
                                   'sub/../../outside.mcap'])
def test_metadata_paths_out_of_the_bag_directory_are_never_opened(entry: str,
                                                                  tmp_path: Path) -> None:
    bag_dir = tmp_path / 'rec'
    mcap = write_bag(bag_dir)
    outside = tmp_path / 'outside.mcap'
    shutil.copy(mcap, outside)
    (tmp_path / 'secret.mcap').write_text(SECRET)
    os.symlink(tmp_path / 'secret.mcap', bag_dir / 'link.mcap')
    meta = bag_dir / 'metadata.yaml'
    text = meta.read_text()
    assert f'- {mcap.name}' in text
    meta.write_text(text.replace(f'- {mcap.name}', f'- {entry}'))
    mcap.rename(bag_dir / 'hidden.bin')   # the only bag file left is the one named
    with pytest.raises(BagError) as info:
        open_bag(bag_dir)
    message = str(info.value)
    assert 'outside the bag directory' in message and 'not opened' in message
    assert entry in message or 'link.mcap' in message
    assert 'secret' not in message and 'root:' not in message.replace("'/etc/passwd'", '')


def test_a_link_to_outside_next_to_the_bag_files_is_ignored_with_a_warning(
        tmp_path: Path) -> None:
    bag_dir = tmp_path / 'rec'
    write_bag(bag_dir)
    (tmp_path / 'secret.mcap').write_text(SECRET)
    os.symlink(tmp_path / 'secret.mcap', bag_dir / 'zz_0.mcap')
    os.symlink('/etc/passwd', bag_dir / 'metadata2.db3')
    with open_bag(bag_dir) as bag:
        assert bag.message_count == 2 * N and len(bag.files) == 1
        outside = [w for w in bag.warnings if 'outside the bag directory' in w]
        assert len(outside) == 2 and not any('secret' in w or 'root:' in w for w in outside)


@pytest.mark.skipif(not BAGS.is_dir(), reason='shared/refdata/bags not present')
@pytest.mark.parametrize('name', ['rosbag2_py_talker', 'rosbag2parquet_array_msgs',
                                  'rosbag2parquet_base_msgs'])
def test_the_reference_bags_verify_clean(name: str) -> None:
    with open_bag(BAGS / name) as bag:
        count = bag.message_count
        assert bag.verify() == [] and bag.message_count == count
        assert len(list(bag.messages())) == count and not bag.skips


DELIM = '=' * 80
HOSTILE_SCHEMAS = {
    'contains itself': f'B b\nfloat64 x\n{DELIM}\nMSG: p/B\nB again\n',
    'contains itself via another': f'B[3] b\nfloat64 x\n{DELIM}\nMSG: p/B\nC c\n{DELIM}\n'
                                   'MSG: p/C\nB back\n',
    '4e9 messages in a fixed array': f'B[4000000000] b\nfloat64 x\n{DELIM}\nMSG: p/B\nuint8 y\n',
    'an undefined type': 'q/Missing m\nfloat64 x\n',
    'a sequence of messages': f'B[] b\nfloat64 x\n{DELIM}\nMSG: p/B\nstring t\nuint8[] u\n',
}


@pytest.mark.parametrize('name', sorted(HOSTILE_SCHEMAS))
def test_field_extraction_from_hostile_schemas_and_random_bytes(name: str) -> None:
    """A schema from a bag may nest a type in itself or claim 4e9 elements (a recursion
    error and a hang before); random message bytes give BagError, nothing else."""
    from tyre_ros.bag import FieldExtractor
    rng = random.Random(name)
    with deadline():
        try:
            extractor = FieldExtractor('p/msg/A', HOSTILE_SCHEMAS[name], 'x')
        except BagError as exc:
            assert 'contains itself' in str(exc) and name.startswith('contains itself')
            return
        for _ in range(200):
            raw = b'\x00\x01\x00\x00' + bytes(rng.randrange(256)
                                              for _ in range(rng.randrange(64)))
            try:
                value = extractor.extract_many([raw])
            except BagError:
                continue
            assert value.shape == (1,)
