"""Reading rosbag2 bags: directories (metadata.yaml 4..9, or none), bare .mcap and .db3 files.

Uses the MCAP summary when the file has one, otherwise scans the records; a file cut off
(killed recorder, partial copy) yields every message of its complete chunks and sets
:attr:`Bag.truncated` with a warning naming the offset. Where metadata.yaml and the MCAP
disagree (QoS, file names, counts) the MCAP wins and :attr:`Bag.disagreements` says so.
"""

from __future__ import annotations

import heapq
import os
import sqlite3
import struct
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO, NamedTuple

import yaml
import zstandard

from tyre_ros.bag.errors import BagError
from tyre_ros.bag.qos import QosProfile, parse_qos_profiles, qos_summary
from tyre_ros.bag.writer import METADATA_FILENAME, BagMetadata, TopicRecord

MCAP_MAGIC = b'\x89MCAP0\r\n'
MCAP_SUFFIX = '.mcap'
DB3_SUFFIX = '.db3'
SQLITE_MAGIC = b'SQLite format 3\x00'
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL = 0x01, 0x02, 0x03, 0x04
OP_MESSAGE, OP_CHUNK = 0x05, 0x06
OP_CHUNK_INDEX, OP_STATISTICS, OP_METADATA, OP_DATA_END = 0x08, 0x0B, 0x0C, 0x0F
OP_METADATA_INDEX = 0x0D
RECORD_PREFIX = 9  #: opcode (1) + length (8)
FOOTER_SIZE = RECORD_PREFIX + 20
_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')


class BagMessage(NamedTuple):
    """One message as stored: CDR bytes, not decoded."""

    topic: str
    msg_type: str
    log_time_ns: int
    data: bytes
    publish_time_ns: int


@dataclass
class TopicInfo:
    """A topic of the bag, from the MCAP channel (and its schema)."""

    name: str
    msg_type: str
    message_count: int
    serialization_format: str
    qos_profiles: list[QosProfile]
    type_hash: str = ''
    schema_text: str = ''

    @property
    def qos_summary(self) -> str:
        return qos_summary(self.qos_profiles)


@dataclass
class _Chunk:
    offset: int
    length: int
    start: int
    end: int


@dataclass
class _McapFile:
    path: Path
    profile: str = ''
    library: str = ''
    schemas: dict[int, tuple[str, str, str]] = field(default_factory=dict)
    channels: dict[int, tuple[str, int, str, dict[str, str]]] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    chunks: list[_Chunk] = field(default_factory=list)
    loose: list[tuple[int, int, int, int, bytes]] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    start: int | None = None
    end: int | None = None
    truncated: bool = False
    warnings: list[str] = field(default_factory=list)


# -- low-level record parsing -------------------------------------------------------------
class _Cursor:
    def __init__(self, data: bytes | memoryview, where: str) -> None:
        self.data = memoryview(data)
        self.pos = 0
        self.where = where

    def take(self, n: int) -> memoryview:
        if self.pos + n > len(self.data):
            raise BagError(f'record ends early (needs {n} bytes at {self.pos})', source=self.where)
        view = self.data[self.pos:self.pos + n]
        self.pos += n
        return view

    def u16(self) -> int:
        return int(_U16.unpack(self.take(2))[0])

    def u32(self) -> int:
        return int(_U32.unpack(self.take(4))[0])

    def u64(self) -> int:
        return int(_U64.unpack(self.take(8))[0])

    def string(self) -> str:
        return bytes(self.take(self.u32())).decode('utf-8', 'replace')

    def str_map(self) -> dict[str, str]:
        end = self.u32() + self.pos
        out = {}
        while self.pos < end:
            key = self.string()
            out[key] = self.string()
        return out

    def int_map(self) -> dict[int, int]:
        end = self.u32() + self.pos
        out = {}
        while self.pos < end:
            key = self.u16()
            out[key] = self.u64()
        return out


def _decompress(compression: str, data: bytes, size: int, where: str) -> bytes:
    if compression == '':
        return data
    if compression == 'zstd':
        try:
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        except zstandard.ZstdError as exc:
            raise BagError(f'corrupt zstd chunk: {exc}', source=where) from exc
    if compression == 'lz4':
        try:
            import lz4.frame
        except ImportError as exc:
            raise BagError('lz4 chunk: install the lz4 package to read it', source=where) from exc
        return bytes(lz4.frame.decompress(data))
    raise BagError(f'unsupported chunk compression {compression!r}', source=where)


def _iter_records(data: bytes | memoryview, where: str) -> Iterator[tuple[int, int, memoryview]]:
    view = memoryview(data)
    pos = 0
    while pos + RECORD_PREFIX <= len(view):
        opcode = view[pos]
        (length,) = _U64.unpack(view[pos + 1:pos + RECORD_PREFIX])
        body_start = pos + RECORD_PREFIX
        if body_start + length > len(view):
            raise BagError(f'record 0x{opcode:02x} at offset {pos} runs past the end',
                           source=where)
        yield opcode, pos, view[body_start:body_start + length]
        pos = body_start + length


class _ChunkBody(NamedTuple):
    start: int
    end: int
    records: bytes


def _parse_chunk(body: memoryview, where: str, check_crc: bool = True) -> _ChunkBody:
    cur = _Cursor(body, where)
    start, end = cur.u64(), cur.u64()
    size, crc = cur.u64(), cur.u32()
    compression = cur.string()
    records = _decompress(compression, bytes(cur.take(cur.u64())), size, where)
    if len(records) != size:
        raise BagError(f'chunk decompressed to {len(records)} bytes, expected {size}',
                       source=where)
    if check_crc and crc and zlib.crc32(records) != crc:
        raise BagError('chunk CRC mismatch', source=where)
    return _ChunkBody(start, end, records)


def _handle_definition(mf: _McapFile, opcode: int, body: memoryview, where: str) -> None:
    cur = _Cursor(body, where)
    if opcode == OP_SCHEMA:
        sid, name, enc = cur.u16(), cur.string(), cur.string()
        mf.schemas[sid] = (name, enc, bytes(cur.take(cur.u32())).decode('utf-8', 'replace'))
    elif opcode == OP_CHANNEL:
        cid, sid, topic, enc = cur.u16(), cur.u16(), cur.string(), cur.string()
        mf.channels[cid] = (topic, sid, enc, cur.str_map())
    elif opcode == OP_METADATA:
        name = cur.string()
        mf.metadata[name] = cur.str_map()


def _message_header(body: memoryview) -> tuple[int, int, int, int]:
    cid = _U16.unpack(body[0:2])[0]
    seq = _U32.unpack(body[2:6])[0]
    log_time, pub_time = struct.unpack('<QQ', body[6:22])
    return cid, seq, log_time, pub_time


def _note_time(mf: _McapFile, start: int, end: int) -> None:
    mf.start = start if mf.start is None else min(mf.start, start)
    mf.end = end if mf.end is None else max(mf.end, end)


def _read_summary(mf: _McapFile, fh: BinaryIO, size: int) -> bool:
    """Fill ``mf`` from the summary section; False when the file has no usable one."""
    where = str(mf.path)
    if size < len(MCAP_MAGIC) * 2 + FOOTER_SIZE:
        return False
    fh.seek(size - len(MCAP_MAGIC) - FOOTER_SIZE)
    tail = fh.read(FOOTER_SIZE + len(MCAP_MAGIC))
    if tail[-len(MCAP_MAGIC):] != MCAP_MAGIC or tail[0] != OP_FOOTER:
        return False
    summary_start = _U64.unpack(tail[9:17])[0]
    if summary_start == 0 or summary_start >= size:
        return False
    fh.seek(summary_start)
    summary = fh.read(size - len(MCAP_MAGIC) - FOOTER_SIZE - summary_start)
    stats: dict[int, int] | None = None
    metadata_offsets = []
    for opcode, _, body in _iter_records(summary, f'{where}: summary at {summary_start}'):
        cur = _Cursor(body, where)
        if opcode in (OP_SCHEMA, OP_CHANNEL):
            _handle_definition(mf, opcode, body, where)
        elif opcode == OP_CHUNK_INDEX:
            start, end, offset, length = cur.u64(), cur.u64(), cur.u64(), cur.u64()
            mf.chunks.append(_Chunk(offset, length, start, end))
        elif opcode == OP_STATISTICS:
            count = cur.u64()
            cur.u16(), cur.u32(), cur.u32(), cur.u32(), cur.u32()
            start, end = cur.u64(), cur.u64()
            stats = cur.int_map()
            if count:
                _note_time(mf, start, end)
        elif opcode == OP_METADATA_INDEX:
            offset, length = cur.u64(), cur.u64()
            if cur.string() == 'rosbag2':
                metadata_offsets.append((offset, length))
    if stats is None or (not mf.chunks and any(stats.values())):
        mf.schemas.clear()
        mf.channels.clear()
        mf.chunks.clear()
        mf.start = mf.end = None
        return False  # no statistics, or messages outside chunks: scan instead
    mf.counts = dict(stats)
    for offset, length in metadata_offsets:
        fh.seek(offset)
        record = fh.read(length)
        for opcode, _, body in _iter_records(record, f'{where}: metadata at {offset}'):
            _handle_definition(mf, opcode, body, where)
    return True


def _scan(mf: _McapFile, fh: BinaryIO, size: int) -> None:
    """Linear scan of the data section; stops (truncated) at the first incomplete record."""
    where = str(mf.path)
    pos = len(MCAP_MAGIC)
    while True:
        fh.seek(pos)
        prefix = fh.read(RECORD_PREFIX)
        if len(prefix) < RECORD_PREFIX:
            mf.truncated = True
            mf.warnings.append(f'file ends at offset {size} without a footer (truncated); '
                               f'read everything up to offset {pos}')
            return
        opcode = prefix[0]
        (length,) = _U64.unpack(prefix[1:])
        if pos + RECORD_PREFIX + length > size:
            mf.truncated = True
            mf.warnings.append(
                f'record 0x{opcode:02x} at offset {pos} needs {length} bytes but the file ends '
                f'at {size} (truncated); messages after offset {pos} are lost')
            return
        if opcode == OP_FOOTER:
            return
        if opcode == OP_DATA_END:
            pos += RECORD_PREFIX + length
            continue
        body = memoryview(fh.read(length))
        record_where = f'{where}: record 0x{opcode:02x} at offset {pos}'
        try:
            if opcode == OP_CHUNK:
                chunk = _parse_chunk(body, record_where)
                for inner_op, _, inner in _iter_records(chunk.records, record_where):
                    if inner_op == OP_MESSAGE:
                        cid, _, log_time, _ = _message_header(inner)
                        mf.counts[cid] = mf.counts.get(cid, 0) + 1
                        _note_time(mf, log_time, log_time)
                    else:
                        _handle_definition(mf, inner_op, inner, record_where)
                mf.chunks.append(_Chunk(pos, RECORD_PREFIX + length, chunk.start, chunk.end))
            elif opcode == OP_MESSAGE:
                cid, _, log_time, pub_time = _message_header(body)
                mf.counts[cid] = mf.counts.get(cid, 0) + 1
                _note_time(mf, log_time, log_time)
                mf.loose.append((log_time, pos, cid, pub_time, bytes(body[22:])))
            elif opcode == OP_HEADER and pos == len(MCAP_MAGIC):
                pass
            else:
                _handle_definition(mf, opcode, body, record_where)
        except BagError as exc:
            mf.truncated = True
            mf.warnings.append(f'{exc}; stopped reading there')
            return
        pos += RECORD_PREFIX + length


def _load_mcap(path: Path) -> tuple[_McapFile, BinaryIO]:
    try:
        fh = path.open('rb')
    except OSError as exc:
        raise BagError(f'cannot open: {exc.strerror}', source=str(path)) from exc
    try:
        size = os.fstat(fh.fileno()).st_size
        magic = fh.read(len(MCAP_MAGIC))
        if magic != MCAP_MAGIC:
            raise BagError(f'not an MCAP file (bad magic {magic[:8]!r} at offset 0)',
                           source=str(path))
        mf = _McapFile(path)
        prefix = fh.read(RECORD_PREFIX)
        if len(prefix) == RECORD_PREFIX and prefix[0] == OP_HEADER:
            body = fh.read(_U64.unpack(prefix[1:])[0])
            try:
                cur = _Cursor(body, str(path))
                mf.profile, mf.library = cur.string(), cur.string()
            except BagError:
                pass
        else:
            raise BagError('MCAP file has no Header record at offset 8', source=str(path))
        if not _read_summary(mf, fh, size):
            _scan(mf, fh, size)
        return mf, fh
    except BagError:
        fh.close()
        raise
    except (OSError, struct.error, UnicodeDecodeError) as exc:
        fh.close()
        raise BagError(f'corrupt MCAP file: {exc}', source=str(path)) from exc


def _iter_file_messages(mf: _McapFile, fh: BinaryIO, wanted: set[int] | None
                        ) -> Iterator[tuple[int, int, int, int, bytes]]:
    """(log_time, order, channel_id, publish_time, data) in log-time order (stable)."""
    chunks = sorted(mf.chunks, key=lambda c: (c.start, c.offset))
    heap: list[tuple[int, int, int, int, bytes]] = []
    for item in mf.loose:
        if wanted is None or item[2] in wanted:
            heapq.heappush(heap, item)
    index = 0
    order = 0
    while index < len(chunks) or heap:
        # load every chunk that may hold a message earlier than the heap's head
        while index < len(chunks) and (not heap or chunks[index].start <= heap[0][0]):
            chunk = chunks[index]
            index += 1
            where = f'{mf.path}: chunk at offset {chunk.offset}'
            fh.seek(chunk.offset)
            raw = fh.read(chunk.length)
            try:
                body = next(_iter_records(raw, where))[2]
                records = _parse_chunk(body, where).records
                for opcode, _, rec in _iter_records(records, where):
                    if opcode != OP_MESSAGE:
                        continue
                    cid, _, log_time, pub_time = _message_header(rec)
                    if wanted is None or cid in wanted:
                        order += 1
                        heapq.heappush(heap, (log_time, order, cid, pub_time,
                                              bytes(rec[22:])))
            except (BagError, StopIteration) as exc:
                mf.truncated = True
                mf.warnings.append(f'{where}: unreadable chunk skipped ({exc})')
        if heap:
            yield heapq.heappop(heap)
def _get(node: dict[str, Any], key: str, where: str, default: Any = None) -> Any:
    if key in node:
        return node[key]
    if default is not None:
        return default
    raise BagError(f'missing key {key!r}', source=where)


def parse_metadata(data: Any, where: str) -> BagMetadata:
    """A loaded metadata mapping (with or without the rosbag2_bagfile_information wrapper)."""
    if isinstance(data, dict) and 'rosbag2_bagfile_information' in data:
        data = data['rosbag2_bagfile_information']
    if not isinstance(data, dict):
        raise BagError('no rosbag2_bagfile_information mapping', source=where)
    try:
        version = int(_get(data, 'version', where))
        topics = []
        for i, entry in enumerate(_get(data, 'topics_with_message_count', where, []) or []):
            tmeta = entry['topic_metadata']
            topics.append(TopicRecord(
                name=str(tmeta['name']), msg_type=str(tmeta['type']),
                message_count=int(entry.get('message_count', 0)),
                serialization_format=str(tmeta.get('serialization_format', '')),
                qos_profiles=parse_qos_profiles(tmeta.get('offered_qos_profiles', ''),
                                                f'{where}: topic {i} ({tmeta["name"]})'),
                type_description_hash=str(tmeta.get('type_description_hash', '') or '')))
        return BagMetadata(
            version=version,
            storage_identifier=str(data.get('storage_identifier', '')),
            starting_time_ns=int((data.get('starting_time') or {}).get(
                'nanoseconds_since_epoch', 0)),
            duration_ns=int((data.get('duration') or {}).get('nanoseconds', 0)),
            message_count=int(data.get('message_count', 0)),
            topics=topics,
            relative_file_paths=[str(p) for p in data.get('relative_file_paths') or []],
            compression_format=str(data.get('compression_format', '') or ''),
            compression_mode=str(data.get('compression_mode', '') or ''),
            ros_distro=str(data.get('ros_distro', '') or ''),
            custom_data={str(k): str(v) for k, v in (data.get('custom_data') or {}).items()},
            files=list(data.get('files') or []),
        )
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        if isinstance(exc, BagError):
            raise
        raise BagError(f'malformed rosbag2 metadata: {exc!r}', source=where) from exc


def read_metadata(path: Path) -> BagMetadata:
    """Parse a metadata.yaml file."""
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise BagError(f'cannot read metadata: {exc}', source=str(path)) from exc
    return parse_metadata(data, str(path))


def _load_db3(path: Path) -> tuple[_McapFile, sqlite3.Connection]:
    """A rosbag2 sqlite3 file, presented like an MCAP file (channels = topics table)."""
    with path.open('rb') as fh:
        if fh.read(len(SQLITE_MAGIC)) != SQLITE_MAGIC:
            raise BagError('not an SQLite (.db3) file (bad magic at offset 0)', source=str(path))
    try:
        conn = sqlite3.connect(f'file:{path}?mode=ro', uri=True)
        columns = {row[1] for row in conn.execute('PRAGMA table_info(topics)')}
        if not columns:
            raise BagError('no topics table: not a rosbag2 sqlite3 bag', source=str(path))
        mf = _McapFile(path, profile='ros2', library='sqlite3')
        definitions: dict[str, tuple[str, str]] = {}
        tables = {row[0] for row in conn.execute('SELECT name FROM sqlite_master')}
        if 'message_definitions' in tables:
            for topic_type, enc, text in conn.execute(
                    'SELECT topic_type, encoding, encoded_message_definition '
                    'FROM message_definitions'):
                definitions[topic_type] = (enc, text)
        qos_col = 'offered_qos_profiles' if 'offered_qos_profiles' in columns else "''"
        hash_col = 'type_description_hash' if 'type_description_hash' in columns else "''"
        for tid, name, msg_type, fmt, qos, type_hash in conn.execute(
                f'SELECT id, name, type, serialization_format, {qos_col}, {hash_col} '
                'FROM topics'):
            enc, text = definitions.get(msg_type, ('', ''))
            mf.schemas[tid] = (msg_type, enc, text)
            mf.channels[tid] = (name, tid, fmt, {'offered_qos_profiles': qos or '',
                                                 'topic_type_hash': type_hash or ''})
        for tid, count, start, end in conn.execute(
                'SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages '
                'GROUP BY topic_id'):
            mf.counts[tid] = int(count)
            _note_time(mf, int(start), int(end))
        if 'schema' in tables:
            row = conn.execute('SELECT ros_distro FROM schema').fetchone()
            if row:
                mf.metadata['rosbag2'] = {'ROS_DISTRO': str(row[0])}
        return mf, conn
    except sqlite3.DatabaseError as exc:
        raise BagError(f'corrupt sqlite3 bag: {exc}', source=str(path)) from exc


def _iter_db3_messages(conn: sqlite3.Connection, wanted: set[int] | None
                       ) -> Iterator[tuple[int, int, int, int, bytes]]:
    query = 'SELECT timestamp, id, topic_id, data FROM messages'
    params: list[int] = []
    if wanted is not None:
        query += f' WHERE topic_id IN ({",".join("?" * len(wanted))})'
        params = sorted(wanted)
    for stamp, rowid, tid, data in conn.execute(query + ' ORDER BY timestamp, id', params):
        yield int(stamp), int(rowid), int(tid), int(stamp), bytes(data)


def _load_file(path: Path) -> tuple[_McapFile, BinaryIO | sqlite3.Connection]:
    if path.suffix == DB3_SUFFIX:
        return _load_db3(path)
    return _load_mcap(path)


def _topics_of(mf: _McapFile) -> dict[str, TopicInfo]:
    topics: dict[str, TopicInfo] = {}
    for cid, (topic, sid, encoding, meta) in sorted(mf.channels.items()):
        schema = mf.schemas.get(sid, ('', '', ''))
        qos = parse_qos_profiles(meta.get('offered_qos_profiles', ''),
                                 f'{mf.path}: channel {topic}')
        count = mf.counts.get(cid, 0)
        if topic in topics:  # same topic split over several channels/files
            topics[topic].message_count += count
            continue
        topics[topic] = TopicInfo(topic, schema[0], count, encoding, qos,
                                  meta.get('topic_type_hash', ''), schema[2])
    return topics


def _qos_diff(yaml_side: list[QosProfile], mcap_side: list[QosProfile]) -> str:
    if len(yaml_side) != len(mcap_side):
        return f'{len(yaml_side)} profiles vs {len(mcap_side)}'
    diffs: list[str] = []
    for a, b in zip(yaml_side, mcap_side, strict=True):
        da, db = a.to_dict(), b.to_dict()
        diffs.extend(f'{k} {da[k]} vs {db[k]}' for k in da if da[k] != db[k])
    return '; '.join(dict.fromkeys(diffs))


class Bag:
    """An opened bag: topics, time span, counts, warnings, and message iteration."""

    def __init__(self, path: Path, storage: str, files: list[Path],
                 metadata: BagMetadata | None) -> None:
        self.path = path
        self.storage = storage  #: 'mcap' or 'sqlite3'
        self.files = files
        self.metadata = metadata  #: parsed metadata.yaml, None if absent
        self.warnings: list[str] = []
        self.disagreements: list[str] = []
        self._mcaps: list[tuple[_McapFile, BinaryIO | sqlite3.Connection]] = []
        try:
            for file in files:
                self._mcaps.append(_load_file(file))
        except BagError:
            self.close()
            raise
        self.topics: dict[str, TopicInfo] = {}
        for mf, _ in self._mcaps:
            self.warnings.extend(mf.warnings)
            for name, info in _topics_of(mf).items():
                if name in self.topics:
                    self.topics[name].message_count += info.message_count
                else:
                    self.topics[name] = info
        starts = [mf.start for mf, _ in self._mcaps if mf.start is not None]
        ends = [mf.end for mf, _ in self._mcaps if mf.end is not None]
        self.start_time_ns: int | None = min(starts) if starts else None
        self.end_time_ns: int | None = max(ends) if ends else None
        self.message_count = sum(t.message_count for t in self.topics.values())
        if metadata is None and path.is_dir():
            self.warnings.append(f'{path}: no {METADATA_FILENAME} (recording not closed?); '
                                 'listing from the MCAP file')
        if metadata is not None:
            self._compare(metadata)

    @property
    def truncated(self) -> bool:
        """True when some file was cut off or had unreadable chunks."""
        return any(mf.truncated for mf, _ in self._mcaps)

    @property
    def duration_ns(self) -> int:
        if self.start_time_ns is None or self.end_time_ns is None:
            return 0
        return self.end_time_ns - self.start_time_ns

    @property
    def libraries(self) -> list[str]:
        return [mf.library for mf, _ in self._mcaps]

    @property
    def ros_distro(self) -> str:
        for mf, _ in self._mcaps:
            record = mf.metadata.get('rosbag2', {})
            if record.get('ROS_DISTRO'):
                return record['ROS_DISTRO']
        return self.metadata.ros_distro if self.metadata else ''

    def _compare(self, meta: BagMetadata) -> None:
        where = str(self.path / METADATA_FILENAME)
        if meta.message_count != self.message_count:
            self.disagreements.append(f'{where}: message_count {meta.message_count}, '
                                      f'the MCAP has {self.message_count}')
        by_name: dict[str, TopicRecord] = {t.name: t for t in meta.topics}
        for name, info in self.topics.items():
            record = by_name.get(name)
            if record is None:
                self.disagreements.append(f'{where}: topic {name} is not listed')
                continue
            if record.msg_type != info.msg_type:
                self.disagreements.append(f'{where}: {name} type {record.msg_type}, '
                                          f'the MCAP has {info.msg_type}')
            if record.message_count != info.message_count:
                self.disagreements.append(f'{where}: {name} message_count '
                                          f'{record.message_count}, the MCAP has '
                                          f'{info.message_count}')
            if record.qos_profiles != info.qos_profiles:
                self.disagreements.append(
                    f'{where}: {name} QoS differs from the MCAP channel (using the MCAP): '
                    f'{_qos_diff(record.qos_profiles, info.qos_profiles)}')
        for name in by_name.keys() - self.topics.keys():
            self.disagreements.append(f'{where}: lists topic {name}, the MCAP has no channel')

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Messages in log-time order; ``topics`` restricts to those names."""
        wanted_names = None if topics is None else set(topics)
        iterators = []
        for number, (mf, fh) in enumerate(self._mcaps):
            wanted = None if wanted_names is None else {
                cid for cid, ch in mf.channels.items() if ch[0] in wanted_names}
            lookup = {cid: (ch[0], mf.schemas.get(ch[1], ('',))[0])
                      for cid, ch in mf.channels.items()}
            source = (_iter_db3_messages(fh, wanted) if isinstance(fh, sqlite3.Connection)
                      else _iter_file_messages(mf, fh, wanted))
            iterators.append(((t, number, o, cid, p, d, lookup)
                              for t, o, cid, p, d in source))
        for log_time, _, _, cid, pub_time, data, lookup in heapq.merge(*iterators):
            if cid not in lookup:
                continue  # channel lost with an incomplete chunk
            topic, msg_type = lookup[cid]
            yield BagMessage(topic, msg_type, log_time, data, pub_time)

    def close(self) -> None:
        for _, fh in self._mcaps:
            fh.close()
        self._mcaps = []

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def open_bag(path: str | os.PathLike[str]) -> Bag:
    """Open a rosbag2 directory (metadata.yaml optional) or a bare ``.mcap``/``.db3`` file."""
    path = Path(path)
    if not path.exists():
        raise BagError('no such bag (file or directory)', source=str(path))
    if path.is_file():
        storage = 'sqlite3' if path.suffix == DB3_SUFFIX else 'mcap'
        return Bag(path, storage, [path], None)
    meta_path = path / METADATA_FILENAME
    metadata = read_metadata(meta_path) if meta_path.is_file() else None
    on_disk = sorted(p for p in path.iterdir() if p.suffix in (MCAP_SUFFIX, DB3_SUFFIX))
    notes: list[str] = []
    files: list[Path] = []
    if metadata is not None:
        if metadata.storage_identifier not in ('', 'mcap', 'sqlite3'):
            raise BagError(f'storage {metadata.storage_identifier!r} is not supported '
                           '(mcap, sqlite3)', source=str(meta_path))
        for rel in metadata.relative_file_paths:
            candidate = path / rel
            if candidate.is_file():
                files.append(candidate)
            elif (path / Path(rel).name).is_file():
                files.append(path / Path(rel).name)
                notes.append(f'{meta_path}: file {rel} found as {Path(rel).name}')
            else:
                notes.append(f'{meta_path}: names {rel}, which does not exist')
        extra = [p for p in on_disk if p not in files]
        if extra:
            notes.append(f'{meta_path}: does not list {", ".join(p.name for p in extra)}')
            files.extend(extra)
    else:
        files = on_disk
    if not files:
        raise BagError(f'no .mcap or .db3 file in the bag directory (found: '
                       f'{", ".join(p.name for p in path.iterdir()) or "nothing"})',
                       source=str(path))
    storage = 'sqlite3' if all(f.suffix == DB3_SUFFIX for f in files) else 'mcap'
    bag = Bag(path, storage, files, metadata)
    bag.disagreements[:0] = notes
    return bag
