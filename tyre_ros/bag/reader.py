"""Reading rosbag2 bags: directories (metadata.yaml 4..9, or none), bare .mcap and .db3 files.

Uses the MCAP summary when the file has one (and its CRC holds), otherwise scans the records;
a file cut off (killed recorder, partial copy) yields every message of its complete chunks
and sets :attr:`Bag.truncated` with a warning naming the offset. Where metadata.yaml and the
MCAP disagree (QoS, file names, counts) the MCAP wins and :attr:`Bag.disagreements` says so.

Corrupt data is never dropped silently: every part of a file the reader cannot use (a chunk
whose CRC or decompression fails, a record whose length runs past the file, rows of a .db3
that are not a message) becomes a :class:`Skip` in :attr:`Bag.skips`, with the file, the
byte offset, the reason and, where the file still tells, the messages lost per topic.
Damage is found while iterating, or up front by :meth:`Bag.verify`, which also makes the
counts true. Every length read from a file is checked against what is left of it before
anything is allocated; only regular files inside a bag directory are opened.
"""

from __future__ import annotations

import heapq
import mmap
import os
import sqlite3
import stat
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
OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX = 0x05, 0x06, 0x07
OP_CHUNK_INDEX, OP_ATTACHMENT, OP_STATISTICS = 0x08, 0x09, 0x0B
OP_METADATA, OP_DATA_END = 0x0C, 0x0F
OP_METADATA_INDEX = 0x0D
#: record kinds that may stand in the data section (anything else there is corruption)
DATA_OPCODES = frozenset({OP_HEADER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK,
                          OP_MESSAGE_INDEX, OP_ATTACHMENT, OP_METADATA, OP_DATA_END, OP_FOOTER})
#: records of the summary section (chunk, attachment and metadata indexes, statistics,
#: summary offsets): skipped by a scan of a file whose footer is damaged
SUMMARY_OPCODES = frozenset({OP_CHUNK_INDEX, 0x0A, OP_STATISTICS, OP_METADATA_INDEX, 0x0E})
RECORD_PREFIX = 9  #: opcode (1) + length (8)
FOOTER_SIZE = RECORD_PREFIX + 20
CHUNK_FIXED = 8 + 8 + 8 + 4 + 4 + 8  #: chunk body without compression name and records
MESSAGE_HEADER = 2 + 4 + 8 + 8
MAX_TIME_NS = 2 ** 63 - 1  #: ROS times are int64 nanoseconds
COMPRESSIONS = ('', 'zstd', 'lz4')
#: no zstd frame expands more than this (a block yields at most 128 KiB from >= 4 bytes)
MAX_ZSTD_RATIO = 1 << 16
MAX_LZ4_RATIO = 256  #: an lz4 sequence encodes at most ~255 bytes per input byte
MAX_METADATA_BYTES = 16 << 20  #: a metadata.yaml larger than this is not a rosbag2 one
MAX_YAML_DEPTH = 64            #: nesting deeper than this in metadata.yaml is refused
_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')
_CHUNK_START = struct.Struct('<QQQII')  # start, end, records size, crc, compression length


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
class Skip:
    """A part of a bag file that could not be used, and what was lost with it.

    ``offset``/``length`` are bytes in ``file`` (for a .db3: the first row id and the
    number of rows). ``messages`` is the number of messages lost (None: the file no longer
    tells); ``topics`` maps each topic known to have lost messages to how many (None:
    unknown). ``channels`` holds the same per channel id while the file is being read.
    """

    file: Path
    offset: int
    length: int
    reason: str
    messages: int | None = None
    topics: dict[str, int | None] = field(default_factory=dict)
    channels: dict[int, int | None] = field(default_factory=dict)
    unit: str = 'B'

    def text(self) -> str:
        where = (f'offset {self.offset} ({self.length} B)' if self.unit == 'B'
                 else f'row {self.offset} ({self.length} row(s))')
        lost = ('an unknown number of messages' if self.messages is None
                else f'{self.messages} message(s)')
        topics = ', '.join(t if n is None else f'{t}: {n}' for t, n in sorted(self.topics.items()))
        return (f'{self.file}: {where}: {self.reason}; skipped {lost}'
                + (f' ({topics})' if topics else ''))


@dataclass
class _Chunk:
    offset: int
    length: int
    start: int
    end: int
    index_offsets: dict[int, int] = field(default_factory=dict)  #: channel -> message index


@dataclass
class _McapFile:
    path: Path
    size: int = 0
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
    skips: list[Skip] = field(default_factory=list)
    verified: bool = False             #: counts come from reading every chunk
    bad_chunks: set[int] = field(default_factory=set)    #: offsets, already in ``skips``
    #: messages of channel ids without a Channel record, per chunk offset (-1: loose)
    orphans: dict[int, dict[int, int]] = field(default_factory=dict)


# -- opening files safely -------------------------------------------------------------------
def _is_regular(path: Path) -> bool:
    try:
        return stat.S_ISREG(path.stat().st_mode)
    except (OSError, ValueError):
        return False


def _inside(root: Path, path: Path) -> bool:
    """``path`` (after following every link) is ``root`` or lies under it."""
    try:
        return path.resolve().is_relative_to(root)
    except (OSError, ValueError, RuntimeError):
        return False


def _open_regular(path: Path) -> BinaryIO:
    """Open a regular file for reading; a FIFO, device or socket is refused, not waited on."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, 'O_CLOEXEC', 0))
    except (OSError, ValueError) as exc:
        raise BagError(f'cannot open: {getattr(exc, "strerror", None) or exc}',
                       source=str(path)) from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise BagError('not a regular file (a FIFO, device or socket is not read)',
                           source=str(path))
        os.set_blocking(fd, True)
        return os.fdopen(fd, 'rb')
    except BaseException:
        os.close(fd)
        raise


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
    """The chunk's records; ``size`` (from the file) is checked before it is allocated."""
    if compression == '':
        return data
    if compression == 'zstd':
        try:
            declared = zstandard.frame_content_size(data)
        except zstandard.ZstdError as exc:
            raise BagError(f'corrupt zstd chunk: {exc}', source=where) from None
        if declared >= 0 and declared != size:
            raise BagError(f'zstd frame holds {declared} bytes, the chunk says {size}',
                           source=where)
        if size > MAX_ZSTD_RATIO * max(len(data), 1):
            raise BagError(f'chunk claims {size} uncompressed bytes from {len(data)} '
                           'compressed ones, more than zstd can expand', source=where)
        try:
            if declared >= 0:
                return zstandard.ZstdDecompressor().decompress(data)
            out = zstandard.ZstdDecompressor().decompressobj().decompress(data)
        except zstandard.ZstdError as exc:
            raise BagError(f'corrupt zstd chunk: {exc}', source=where) from None
        return out
    if compression == 'lz4':
        try:
            import lz4.frame
        except ImportError as exc:
            raise BagError('lz4 chunk: install the lz4 package to read it', source=where) from exc
        try:
            declared = int(lz4.frame.get_frame_info(data).get('content_size') or 0)
            if declared and declared != size:
                raise BagError(f'lz4 frame holds {declared} bytes, the chunk says {size}',
                               source=where)
            if size > MAX_LZ4_RATIO * max(len(data), 1):
                raise BagError(f'chunk claims {size} uncompressed bytes from {len(data)} '
                               'compressed ones, more than lz4 can expand', source=where)
            return bytes(lz4.frame.decompress(data))
        except BagError:
            raise
        except Exception as exc:  # lz4 raises RuntimeError and friends
            raise BagError(f'corrupt lz4 chunk: {exc}', source=where) from None
    raise BagError(f'unsupported chunk compression {compression[:16]!r}', source=where)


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
    if pos != len(view):
        raise BagError(f'{len(view) - pos} stray byte(s) at offset {pos}', source=where)


class _ChunkBody(NamedTuple):
    start: int
    end: int
    records: bytes


def _parse_chunk(body: memoryview, where: str, check_crc: bool = True) -> _ChunkBody:
    cur = _Cursor(body, where)
    start, end = cur.u64(), cur.u64()
    size, crc = cur.u64(), cur.u32()
    compression = cur.string()
    if compression not in COMPRESSIONS:
        raise BagError(f'unsupported chunk compression {compression[:16]!r}', source=where)
    payload = cur.take(cur.u64())
    if cur.pos != len(body):
        raise BagError(f'chunk body has {len(body) - cur.pos} byte(s) after its records',
                       source=where)
    if compression == '' and len(payload) != size:
        raise BagError(f'chunk holds {len(payload)} bytes, its header says {size}',
                       source=where)
    records = _decompress(compression, bytes(payload), size, where)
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


def _message_header(body: memoryview, where: str = '') -> tuple[int, int, int, int]:
    if len(body) < MESSAGE_HEADER:
        raise BagError(f'message record of {len(body)} bytes, shorter than its header',
                       source=where or None)
    cid = _U16.unpack(body[0:2])[0]
    seq = _U32.unpack(body[2:6])[0]
    log_time, pub_time = struct.unpack('<QQ', body[6:22])
    if log_time > MAX_TIME_NS:
        raise BagError(f'message log time {log_time} ns is beyond the int64 range of ROS '
                       'times', source=where or None)
    return cid, seq, log_time, pub_time


def _note_time(mf: _McapFile, start: int, end: int) -> None:
    mf.start = start if mf.start is None else min(mf.start, start)
    mf.end = end if mf.end is None else max(mf.end, end)


Parsed = list[tuple[int, int, int, bytes]]  #: (log time, channel, publish time, data)


def _chunk_messages(mf: _McapFile, body: memoryview, where: str, definitions: bool
                    ) -> Parsed:
    """Every message of one chunk record's body, all or nothing (BagError)."""
    try:
        chunk = _parse_chunk(body, where)
        out: Parsed = []
        for opcode, _, rec in _iter_records(chunk.records, where):
            if opcode == OP_MESSAGE:
                cid, _, log_time, pub_time = _message_header(rec, where)
                out.append((log_time, cid, pub_time, bytes(rec[MESSAGE_HEADER:])))
            elif definitions:
                _handle_definition(mf, opcode, rec, where)
        return out
    except struct.error as exc:
        raise BagError(f'malformed record: {exc}', source=where) from None


def _read_at(fh: BinaryIO, size: int, offset: int, length: int) -> bytes:
    """``length`` bytes at ``offset``, checked against the file size first."""
    if offset < 0 or length < 0 or offset + length > size:
        raise BagError(f'{length} bytes at offset {offset} lie beyond the file end ({size})')
    fh.seek(offset)
    data = fh.read(length)
    if len(data) != length:
        raise BagError(f'read {len(data)} of {length} bytes at offset {offset}')
    return data


def _message_index_counts(mf: _McapFile, fh: BinaryIO, chunk: _Chunk) -> dict[int, int | None]:
    """Messages per channel in a chunk, from its Message Index records (None: unreadable)."""
    out: dict[int, int | None] = {}
    for cid, offset in chunk.index_offsets.items():
        try:
            prefix = _read_at(fh, mf.size, offset, RECORD_PREFIX + 6)
            length = _U64.unpack(prefix[1:9])[0]
            if prefix[0] != OP_MESSAGE_INDEX or _U16.unpack(prefix[9:11])[0] != cid \
                    or length < 6 or offset + RECORD_PREFIX + length > mf.size:
                raise BagError('not a message index')
            out[cid] = _U32.unpack(prefix[11:15])[0] // 16
        except BagError:
            out[cid] = None
    return out


def _skip_chunk(mf: _McapFile, offset: int, length: int, reason: str,
                channels: dict[int, int | None]) -> None:
    mf.bad_chunks.add(offset)
    mf.truncated = True
    known = list(channels.values())
    messages = sum(n for n in known if n is not None) if known and None not in known else None
    mf.skips.append(Skip(mf.path, offset, length, reason, messages, channels=dict(channels)))


# -- the summary --------------------------------------------------------------------------
def _parse_summary(mf: _McapFile, fh: BinaryIO, size: int, summary: bytes,
                   summary_start: int) -> bool:
    """Fill ``mf`` from the summary records; False when they do not cover the file (no
    statistics, or messages outside chunks); BagError when they contradict it."""
    where = str(mf.path)
    stats: dict[int, int] | None = None
    stats_total = stats_chunks = 0
    metadata_offsets = []
    for opcode, _, body in _iter_records(summary, f'{where}: summary at {summary_start}'):
        cur = _Cursor(body, where)
        if opcode in (OP_SCHEMA, OP_CHANNEL):
            _handle_definition(mf, opcode, body, where)
        elif opcode == OP_CHUNK_INDEX:
            start, end, offset, length = cur.u64(), cur.u64(), cur.u64(), cur.u64()
            index_offsets = cur.int_map()
            if offset < len(MCAP_MAGIC) or length < RECORD_PREFIX + CHUNK_FIXED \
                    or offset + length > summary_start:
                raise BagError(f'chunk index entry (offset {offset}, length {length}) lies '
                               f'outside the data section (offsets 8 to {summary_start})')
            prefix = _read_at(fh, size, offset, RECORD_PREFIX)
            if prefix[0] != OP_CHUNK or RECORD_PREFIX + _U64.unpack(prefix[1:])[0] != length:
                raise BagError(f'chunk index entry (offset {offset}, length {length}) does '
                               'not match the record there')
            index_offsets = {c: o for c, o in index_offsets.items()
                             if offset + length <= o < summary_start}
            mf.chunks.append(_Chunk(offset, length, start, end, index_offsets))
        elif opcode == OP_STATISTICS:
            stats_total = cur.u64()
            cur.u16(), cur.u32(), cur.u32(), cur.u32()
            stats_chunks = cur.u32()
            start, end = cur.u64(), cur.u64()
            stats = cur.int_map()
            if stats_total:
                _note_time(mf, start, end)
        elif opcode == OP_METADATA_INDEX:
            offset, length = cur.u64(), cur.u64()
            if cur.string() == 'rosbag2':
                metadata_offsets.append((offset, length))
    if stats is None or (not mf.chunks and any(stats.values())):
        return False  # no statistics, or messages outside chunks: scan instead
    if stats_chunks != len(mf.chunks):
        raise BagError(f'the statistics count {stats_chunks} chunks, the summary indexes '
                       f'{len(mf.chunks)}')
    if sum(stats.values()) != stats_total:
        raise BagError(f'the statistics count {stats_total} messages, their channels '
                       f'{sum(stats.values())}')
    mf.counts = dict(stats)
    for offset, length in metadata_offsets:
        try:
            record = _read_at(fh, size, offset, length)
            for opcode, _, body in _iter_records(record, f'{where}: metadata at {offset}'):
                _handle_definition(mf, opcode, body, where)
        except BagError as exc:
            mf.warnings.append(f'{where}: metadata record at offset {offset} unreadable '
                               f'({exc.reason})')
    return True


def _read_summary(mf: _McapFile, fh: BinaryIO, size: int) -> bool:
    """Fill ``mf`` from the summary section; False when the file has no usable one."""
    where = str(mf.path)
    footer_at = size - len(MCAP_MAGIC) - FOOTER_SIZE
    if footer_at < len(MCAP_MAGIC):
        return False
    tail = _read_at(fh, size, footer_at, FOOTER_SIZE + len(MCAP_MAGIC))
    if tail[-len(MCAP_MAGIC):] != MCAP_MAGIC or tail[0] != OP_FOOTER:
        return False
    summary_start = _U64.unpack(tail[9:17])[0]
    summary_crc = _U32.unpack(tail[25:29])[0]
    if summary_start == 0:
        return False
    problem = ''
    if not len(MCAP_MAGIC) < summary_start <= footer_at:
        problem = f'the footer puts the summary at offset {summary_start}, outside the file'
    else:
        summary = _read_at(fh, size, summary_start, footer_at - summary_start)
        if summary_crc and zlib.crc32(tail[:25], zlib.crc32(summary)) != summary_crc:
            problem = 'summary CRC mismatch'
        else:
            try:
                if _parse_summary(mf, fh, size, summary, summary_start):
                    return True
            except (BagError, struct.error) as exc:
                problem = f'summary unusable: {getattr(exc, "reason", exc)}'
    if problem:
        mf.warnings.append(f'{where}: {problem}; read the data section instead')
    mf.schemas.clear()
    mf.channels.clear()
    mf.chunks.clear()
    mf.counts.clear()
    mf.metadata.clear()
    mf.start = mf.end = None
    return False


# -- scanning the data section ------------------------------------------------------------
def _plausible_chunk(view: Any, pos: int, size: int) -> bool:
    """A Chunk record starts at ``pos``: its lengths agree with each other and the file."""
    length = _U64.unpack_from(view, pos + 1)[0]
    if length < CHUNK_FIXED or pos + RECORD_PREFIX + length > size:
        return False
    clen = _CHUNK_START.unpack_from(view, pos + RECORD_PREFIX)[4]
    if clen > 4:
        return False
    name_at = pos + RECORD_PREFIX + _CHUNK_START.size
    if bytes(view[name_at:name_at + clen]) not in (b'', b'zstd', b'lz4'):
        return False
    records = _U64.unpack_from(view, name_at + clen)[0]
    return bool(length == CHUNK_FIXED + clen + records)


def _find_chunk(fh: BinaryIO, size: int, start: int) -> int | None:
    """Offset of the next plausible Chunk record at or after ``start`` (resynchronising
    after a damaged record), or None."""
    last = size - RECORD_PREFIX - CHUNK_FIXED
    if start > last:
        return None
    with mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as view:
        pos = start
        while True:
            pos = view.find(b'\x06', pos, last + 1)
            if pos < 0:
                return None
            if _plausible_chunk(view, pos, size):
                return pos
            pos += 1


def _scan(mf: _McapFile, fh: BinaryIO, size: int) -> None:
    """Linear scan of the data section. A damaged record is skipped (and reported), the
    scan resumes at the next plausible chunk; it stops (truncated) at an incomplete end."""
    where = str(mf.path)
    pos = len(MCAP_MAGIC)
    pending: Skip | None = None     # the chunk just skipped: its message indexes tell the loss
    chunk_counts: dict[int, dict[int, int]] = {}

    def skip(at: int, length: int, reason: str) -> Skip:
        mf.truncated = True
        item = Skip(mf.path, at, length, reason)
        mf.skips.append(item)
        mf.bad_chunks.add(at)
        return item

    try:
        while True:
            if pos + RECORD_PREFIX > size:
                mf.truncated = True
                mf.warnings.append(f'file ends at offset {size} without a footer (truncated); '
                                   f'read everything up to offset {pos}')
                skip(pos, size - pos, 'incomplete record at the end of the file' if pos < size
                     else 'the file ends here without a footer (truncated): whatever was '
                     'recorded after this point is not in it')
                break
            prefix = _read_at(fh, size, pos, RECORD_PREFIX)
            opcode = prefix[0]
            (length,) = _U64.unpack(prefix[1:])
            end = pos + RECORD_PREFIX + length
            record_where = f'{where}: record 0x{opcode:02x} at offset {pos}'
            if end > size:
                resume = _find_chunk(fh, size, pos + 1)
                if resume is None:
                    mf.truncated = True
                    if opcode in DATA_OPCODES:
                        mf.warnings.append(
                            f'record 0x{opcode:02x} at offset {pos} needs {length} bytes but the '
                            f'file ends at {size} (truncated); messages after offset {pos} are '
                            'lost')
                        skip(pos, size - pos, f'incomplete record 0x{opcode:02x} (truncated)')
                    else:
                        skip(pos, size - pos, f'unknown record 0x{opcode:02x} (corrupt); '
                                              'no readable chunk after it')
                    break
                skip(pos, resume - pos, f'record 0x{opcode:02x} claims {length} bytes, '
                                        f'beyond the file end (corrupt); resumed at the next '
                                        f'chunk, at offset {resume}')
                pending = None
                pos = resume
                continue
            if opcode == OP_FOOTER:
                break
            if opcode == OP_MESSAGE_INDEX:
                if pending is not None and length >= 6:
                    head = _read_at(fh, size, pos + RECORD_PREFIX, 6)
                    cid = _U16.unpack(head[:2])[0]
                    pending.channels[cid] = _U32.unpack(head[2:])[0] // 16
                    known = list(pending.channels.values())
                    pending.messages = (None if None in known
                                        else sum(n for n in known if n is not None))
                pos = end
                continue
            pending = None
            if opcode == OP_DATA_END:  # the summary follows: the data section is complete
                if not mf.warnings:
                    mf.warnings.append(f'{where}: no usable summary after the data section '
                                       f'(cut or damaged after offset {pos}); every message '
                                       'was read from the data section')
                break
            if opcode in SUMMARY_OPCODES or opcode == OP_ATTACHMENT or (
                    opcode == OP_HEADER and pos == len(MCAP_MAGIC)):
                pos = end
                continue
            if opcode not in DATA_OPCODES:  # nor a summary record: a damaged opcode
                pending = skip(pos, end - pos, f'unknown record 0x{opcode:02x} (corrupt)')
                pos = end
                continue
            body = memoryview(_read_at(fh, size, pos + RECORD_PREFIX, length))
            try:
                if opcode == OP_CHUNK:
                    counts: dict[int, int] = {}
                    messages = _chunk_messages(mf, body, record_where, True)
                    for _, cid, _, _ in messages:
                        counts[cid] = counts.get(cid, 0) + 1
                    if messages:  # the times of the messages, not of the (unchecked) header
                        times = [m[0] for m in messages]
                        first, last = min(times), max(times)
                        _note_time(mf, first, last)
                        mf.chunks.append(_Chunk(pos, RECORD_PREFIX + length, first, last))
                    chunk_counts[pos] = counts
                elif opcode == OP_MESSAGE:
                    cid, _, log_time, pub_time = _message_header(body, record_where)
                    chunk_counts[pos] = {cid: 1}
                    _note_time(mf, log_time, log_time)
                    mf.loose.append((log_time, pos, cid, pub_time, bytes(body[MESSAGE_HEADER:])))
                else:
                    _handle_definition(mf, opcode, body, record_where)
            except (BagError, struct.error) as exc:
                reason = f'{getattr(exc, "reason", exc)} (corrupt)'
                if opcode == OP_CHUNK:
                    # a wrong length field: another chunk may start inside this record
                    resume = _find_chunk(fh, size, pos + 1)
                    if resume is not None and resume < end:
                        skip(pos, resume - pos, f'{reason}; resumed at the next chunk, at '
                                                f'offset {resume}')
                        pos = resume
                        continue
                item = skip(pos, end - pos, reason)
                if opcode == OP_MESSAGE:
                    item.messages = 1
                elif opcode != OP_CHUNK:
                    item.messages = 0
                pending = item if opcode == OP_CHUNK else None
            pos = end
    finally:
        for offset, counts in chunk_counts.items():
            for cid, n in counts.items():
                mf.counts[cid] = mf.counts.get(cid, 0) + n
                if cid not in mf.channels:
                    mf.orphans.setdefault(offset, {})[cid] = n
        for item in mf.skips:
            if item.messages is None and item.channels and None not in item.channels.values():
                item.messages = sum(n for n in item.channels.values() if n is not None)
        mf.verified = True


def _load_mcap(path: Path) -> tuple[_McapFile, BinaryIO]:
    fh = _open_regular(path)
    try:
        size = os.fstat(fh.fileno()).st_size
        magic = fh.read(len(MCAP_MAGIC))
        if magic != MCAP_MAGIC:
            raise BagError('not an MCAP file (no MCAP magic at offset 0)', source=str(path))
        mf = _McapFile(path, size)
        prefix = fh.read(RECORD_PREFIX)
        if len(prefix) == RECORD_PREFIX and prefix[0] == OP_HEADER:
            length = _U64.unpack(prefix[1:])[0]
            if len(MCAP_MAGIC) + RECORD_PREFIX + length <= size:
                try:
                    cur = _Cursor(fh.read(length), str(path))
                    mf.profile, mf.library = cur.string(), cur.string()
                except BagError:
                    pass
        else:
            raise BagError('MCAP file has no Header record at offset 8', source=str(path))
        if not _read_summary(mf, fh, size):
            _scan(mf, fh, size)
        return mf, fh
    except BagError as exc:
        fh.close()
        if exc.source is None:
            raise BagError(exc.reason, source=str(path)) from None
        raise
    except (OSError, struct.error, UnicodeDecodeError, ValueError) as exc:
        fh.close()
        raise BagError(f'corrupt MCAP file: {exc}', source=str(path)) from exc


def _load_chunk(mf: _McapFile, fh: BinaryIO, chunk: _Chunk) -> Parsed | None:
    """A chunk's messages of known channels, or None (reported) when it is unreadable."""
    if chunk.offset in mf.bad_chunks:
        return None
    where = f'{mf.path}: chunk at offset {chunk.offset}'
    try:
        raw = _read_at(fh, mf.size, chunk.offset, chunk.length)
        if raw[0] != OP_CHUNK or RECORD_PREFIX + _U64.unpack(raw[1:9])[0] != chunk.length:
            raise BagError('no chunk record there')
        messages = _chunk_messages(mf, memoryview(raw)[RECORD_PREFIX:], where, False)
    except BagError as exc:
        _skip_chunk(mf, chunk.offset, chunk.length, f'{exc.reason} (corrupt)',
                    _message_index_counts(mf, fh, chunk))
        return None
    orphans: dict[int, int] = {}
    for _, cid, _, _ in messages:
        if cid not in mf.channels:
            orphans[cid] = orphans.get(cid, 0) + 1
    if orphans:
        mf.orphans[chunk.offset] = orphans
        messages = [m for m in messages if m[1] in mf.channels]
    return messages


def _verify_file(mf: _McapFile, fh: BinaryIO) -> None:
    """Read every chunk: the unreadable ones become skips, the counts those of the chunks."""
    if mf.verified:
        return
    counts: dict[int, int] = {}
    mf.start = mf.end = None
    for chunk in mf.chunks:
        messages = _load_chunk(mf, fh, chunk)
        if messages is None:
            continue
        for _, cid, _, _ in messages:
            counts[cid] = counts.get(cid, 0) + 1
        if messages:
            times = [m[0] for m in messages]
            chunk.start, chunk.end = min(times), max(times)
            _note_time(mf, chunk.start, chunk.end)
    for _, _, cid, _, _ in mf.loose:
        counts[cid] = counts.get(cid, 0) + 1
    if not mf.skips and not mf.orphans and counts != {c: n for c, n in mf.counts.items() if n}:
        mf.warnings.append(f'{mf.path}: the statistics count {sum(mf.counts.values())} '
                           f'messages, the chunks hold {sum(counts.values())} (listed: the '
                           'chunks)')
    mf.counts = counts
    mf.verified = True


def _iter_file_messages(mf: _McapFile, fh: BinaryIO, wanted: set[int] | None
                        ) -> Iterator[tuple[int, int, int, int, bytes]]:
    """(log_time, order, channel_id, publish_time, data) in log-time order (stable)."""
    chunks = sorted(mf.chunks, key=lambda c: (c.start, c.offset))
    heap: list[tuple[int, int, int, int, bytes]] = []
    for item in mf.loose:
        if (wanted is None or item[2] in wanted) and item[2] in mf.channels:
            heapq.heappush(heap, item)
    index = 0
    order = 0
    while index < len(chunks) or heap:
        # load every chunk that may hold a message earlier than the heap's head
        while index < len(chunks) and (not heap or chunks[index].start <= heap[0][0]):
            chunk = chunks[index]
            index += 1
            for log_time, cid, pub_time, data in _load_chunk(mf, fh, chunk) or ():
                if wanted is None or cid in wanted:
                    order += 1
                    heapq.heappush(heap, (log_time, order, cid, pub_time, data))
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
    except (KeyError, TypeError, ValueError, AttributeError, OverflowError,
            RecursionError) as exc:
        if isinstance(exc, BagError):
            raise
        raise BagError(f'malformed rosbag2 metadata: {type(exc).__name__}: {str(exc)[:200]}',
                       source=where) from None


class _MetadataLoader(yaml.SafeLoader):
    """SafeLoader that refuses nesting deeper than ``MAX_YAML_DEPTH`` (instead of running
    into Python's recursion limit)."""

    _depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        self._depth += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                raise yaml.composer.ComposerError(
                    None, None, f'nested deeper than {MAX_YAML_DEPTH} levels',
                    self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def yaml_problem(exc: yaml.YAMLError) -> str:
    """What is wrong and where (line, column), without quoting the text."""
    if isinstance(exc, yaml.MarkedYAMLError):
        mark = exc.problem_mark or exc.context_mark
        at = f' at line {mark.line + 1}, column {mark.column + 1}' if mark is not None else ''
        return f'{exc.problem or exc.context or "malformed YAML"}{at}'
    return 'malformed YAML'


def read_metadata(path: Path) -> BagMetadata:
    """Parse a metadata.yaml file (a regular file of at most ``MAX_METADATA_BYTES``)."""
    try:
        with _open_regular(path) as fh:
            raw = fh.read(MAX_METADATA_BYTES + 1)
    except OSError as exc:
        raise BagError(f'cannot read metadata: {exc.strerror}', source=str(path)) from None
    if len(raw) > MAX_METADATA_BYTES:
        raise BagError(f'cannot read metadata: larger than {MAX_METADATA_BYTES} bytes',
                       source=str(path))
    try:
        text = raw.decode('utf-8')
    except UnicodeDecodeError as exc:
        raise BagError(f'cannot read metadata: not UTF-8 text (byte {exc.start})',
                       source=str(path)) from None
    try:
        data = yaml.load(text, Loader=_MetadataLoader)  # noqa: S506 - a SafeLoader
    except yaml.YAMLError as exc:
        raise BagError(f'cannot read metadata: {yaml_problem(exc)}', source=str(path)) from None
    except RecursionError:
        raise BagError('cannot read metadata: nested too deeply', source=str(path)) from None
    return parse_metadata(data, str(path))


#: a messages row that is a message: integer time, blob data, a known topic
_DB3_VALID = ("coalesce(typeof(id) = 'integer' AND typeof(timestamp) = 'integer' "
              "AND typeof(data) = 'blob' AND topic_id IN "
              "(SELECT id FROM topics WHERE typeof(id) = 'integer'), 0)")


def _load_db3(path: Path) -> tuple[_McapFile, sqlite3.Connection]:
    """A rosbag2 sqlite3 file, presented like an MCAP file (channels = topics table)."""
    with _open_regular(path) as fh:
        if fh.read(len(SQLITE_MAGIC)) != SQLITE_MAGIC:
            raise BagError('not an SQLite (.db3) file (bad magic at offset 0)', source=str(path))
    conn = None
    try:
        conn = sqlite3.connect(f'{path.resolve().as_uri()}?mode=ro', uri=True)
        columns = {row[1] for row in conn.execute('PRAGMA table_info(topics)')}
        if not columns:
            raise BagError('no topics table: not a rosbag2 sqlite3 bag', source=str(path))
        mf = _McapFile(path, profile='ros2', library='sqlite3', verified=True)
        definitions: dict[str, tuple[str, str]] = {}
        tables = {row[0] for row in conn.execute('SELECT name FROM sqlite_master')}
        if 'message_definitions' in tables:
            for topic_type, enc, text in conn.execute(
                    'SELECT topic_type, encoding, encoded_message_definition '
                    'FROM message_definitions'):
                definitions[str(topic_type)] = (str(enc or ''), str(text or ''))
        qos_col = 'offered_qos_profiles' if 'offered_qos_profiles' in columns else "''"
        hash_col = 'type_description_hash' if 'type_description_hash' in columns else "''"
        for tid, name, msg_type, fmt, qos, type_hash in conn.execute(
                f'SELECT id, name, type, serialization_format, {qos_col}, {hash_col} '
                'FROM topics'):
            if not isinstance(tid, int):
                mf.warnings.append(f'{path}: topics row {str(name)[:100]!r} has no integer id '
                                   f'({str(tid)[:20]!r}); its messages cannot be attributed')
                continue
            enc, text = definitions.get(str(msg_type), ('', ''))
            mf.schemas[tid] = (str(msg_type), enc, text)
            mf.channels[tid] = (str(name), tid, str(fmt or ''),
                                {'offered_qos_profiles': str(qos or ''),
                                 'topic_type_hash': str(type_hash or '')})
        for tid, count, start, end in conn.execute(
                'SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages '
                f'WHERE {_DB3_VALID} GROUP BY topic_id'):
            mf.counts[tid] = int(count)
            _note_time(mf, int(start), int(end))
        for tid, count, first in conn.execute(
                'SELECT topic_id, COUNT(*), MIN(id) FROM messages '
                f'WHERE NOT ({_DB3_VALID}) GROUP BY topic_id'):
            mf.truncated = True
            channel = tid if isinstance(tid, int) else -1
            mf.skips.append(Skip(path, int(first) if isinstance(first, int) else 0, int(count),
                                 'rows that are not messages (timestamp not an integer, data '
                                 'not a blob, or a topic id the topics table lacks)',
                                 int(count), channels={channel: int(count)}, unit='row'))
        if 'schema' in tables:
            row = conn.execute('SELECT ros_distro FROM schema').fetchone()
            if row:
                mf.metadata['rosbag2'] = {'ROS_DISTRO': str(row[0])}
        return mf, conn
    except BagError:
        if conn is not None:
            conn.close()
        raise
    except (sqlite3.Error, ValueError, TypeError, OverflowError) as exc:
        if conn is not None:
            conn.close()
        raise BagError(f'corrupt sqlite3 bag: {exc}', source=str(path)) from None


def _iter_db3_messages(mf: _McapFile, conn: sqlite3.Connection, wanted: set[int] | None
                       ) -> Iterator[tuple[int, int, int, int, bytes]]:
    query = f'SELECT timestamp, id, topic_id, data FROM messages WHERE {_DB3_VALID}'
    params: list[int] = []
    if wanted is not None:
        query += f' AND topic_id IN ({",".join("?" * len(wanted))})'
        params = sorted(wanted)
    last = 0
    try:
        for stamp, rowid, tid, data in conn.execute(query + ' ORDER BY timestamp, id', params):
            last = rowid  # all three integers, data a blob: checked by the query
            yield stamp, rowid, tid, stamp, bytes(data)
    except sqlite3.Error as exc:
        mf.truncated = True
        mf.skips.append(Skip(mf.path, last, 0, f'sqlite3 error after this row: {exc}',
                             unit='row'))


def _load_file(path: Path) -> tuple[_McapFile, BinaryIO | sqlite3.Connection]:
    if path.suffix == DB3_SUFFIX:
        return _load_db3(path)
    return _load_mcap(path)


def _topics_of(mf: _McapFile, warnings: list[str]) -> dict[str, TopicInfo]:
    topics: dict[str, TopicInfo] = {}
    for cid, (topic, sid, encoding, meta) in sorted(mf.channels.items()):
        schema = mf.schemas.get(sid, ('', '', ''))
        try:
            qos = parse_qos_profiles(meta.get('offered_qos_profiles', ''),
                                     f'{mf.path}: channel {topic}')
        except (BagError, RecursionError) as exc:
            warnings.append(f'{mf.path}: channel {topic}: QoS unreadable, using the defaults '
                            f'({getattr(exc, "reason", "nested too deeply")})')
            qos = []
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
    """An opened bag: topics, time span, counts, warnings, skips and message iteration."""

    def __init__(self, path: Path, storage: str, files: list[Path],
                 metadata: BagMetadata | None, notes: Iterable[str] = (),
                 warnings: Iterable[str] = ()) -> None:
        self.path = path
        self.storage = storage  #: 'mcap' or 'sqlite3'
        self.files = files
        self.metadata = metadata  #: parsed metadata.yaml, None if absent
        self._notes = list(notes)
        self._open_warnings = list(warnings)
        self.warnings: list[str] = []
        self.disagreements: list[str] = []
        self.topics: dict[str, TopicInfo] = {}
        self.start_time_ns: int | None = None
        self.end_time_ns: int | None = None
        self.message_count = 0
        self._mcaps: list[tuple[_McapFile, BinaryIO | sqlite3.Connection]] = []
        self._closed_skips: list[Skip] = []
        try:
            for file in files:
                self._mcaps.append(_load_file(file))
        except BagError:
            self.close()
            raise
        self._tally()

    def _tally(self) -> None:
        """Topics, counts, time span, warnings and disagreements from the files' state."""
        self.warnings = []
        self.topics = {}
        for mf, _ in self._mcaps:
            self.warnings.extend(mf.warnings)
            for name, info in _topics_of(mf, self.warnings).items():
                if name in self.topics:
                    self.topics[name].message_count += info.message_count
                else:
                    self.topics[name] = info
        self.warnings.extend(self._open_warnings)
        starts = [mf.start for mf, _ in self._mcaps if mf.start is not None]
        ends = [mf.end for mf, _ in self._mcaps if mf.end is not None]
        self.start_time_ns = min(starts) if starts else None
        self.end_time_ns = max(ends) if ends else None
        self.message_count = sum(t.message_count for t in self.topics.values())
        if self.metadata is None and self.path.is_dir() \
                and not os.path.lexists(self.path / METADATA_FILENAME):
            self.warnings.append(f'{self.path}: no {METADATA_FILENAME} (recording not '
                                 'closed?); listing from the MCAP file')
        self.disagreements = list(self._notes)
        if self.metadata is not None:
            self._compare(self.metadata)

    def verify(self) -> list[Skip]:
        """Read (CRC-check, decompress) every chunk now: unreadable ones become
        :attr:`skips`, and the counts and time span become those of the readable data."""
        for mf, fh in self._mcaps:
            if not isinstance(fh, sqlite3.Connection):
                _verify_file(mf, fh)
        self._tally()
        return self.skips

    @property
    def verified(self) -> bool:
        """True when the counts are those of the data (scanned, or :meth:`verify` ran)."""
        return all(mf.verified for mf, _ in self._mcaps)

    @property
    def skips(self) -> list[Skip]:
        """Everything found unreadable so far (by opening, :meth:`verify` or iterating)."""
        if not self._mcaps:
            return list(self._closed_skips)
        out: list[Skip] = []
        for mf, _ in self._mcaps:
            for item in mf.skips:
                topics: dict[str, int | None] = {}
                for cid, n in item.channels.items():
                    name = mf.channels[cid][0] if cid in mf.channels else f'channel id {cid}'
                    old = topics.get(name, 0)
                    topics[name] = None if n is None or old is None else old + n
                item.topics = topics
                out.append(item)
            orphans: dict[int, int] = {}
            for per_chunk in mf.orphans.values():
                for cid, n in per_chunk.items():
                    orphans[cid] = orphans.get(cid, 0) + n
            first = min(mf.orphans, default=0)
            for cid, n in sorted(orphans.items()):
                out.append(Skip(mf.path, first, 0, f'messages of channel id {cid}, which has '
                                'no Channel record', n, {f'channel id {cid}': n}))
        return out

    def skip_summary(self) -> str:
        """One line: how many messages were skipped, in how many places, of which topics
        ('48 message(s) in 1 damaged part(s) of the bag (/a: 24, /b: 24)'); '' when none."""
        skips = self.skips
        if not skips:
            return ''
        known = sum(s.messages for s in skips if s.messages is not None)
        unknown = sum(1 for s in skips if s.messages is None)
        topics: dict[str, int | None] = {}
        for item in skips:
            for name, n in item.topics.items():
                old = topics.get(name, 0)
                topics[name] = None if n is None or old is None else old + n
        lost = (f'{known} message(s)' if not unknown else 'an unknown number of messages'
                if not known else f'{known} message(s) and an unknown number more')
        listing = ', '.join(t if n is None else f'{t}: {n}' for t, n in sorted(topics.items()))
        return (f'{lost} in {len(skips)} damaged part(s) of the bag'
                + (f' ({listing})' if listing else ''))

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
        """Messages in log-time order; ``topics`` restricts to those names. What cannot be
        read is left out and added to :attr:`skips`."""
        wanted_names = None if topics is None else set(topics)
        iterators = []
        for number, (mf, fh) in enumerate(self._mcaps):
            wanted = None if wanted_names is None else {
                cid for cid, ch in mf.channels.items() if ch[0] in wanted_names}
            lookup = {cid: (ch[0], mf.schemas.get(ch[1], ('',))[0])
                      for cid, ch in mf.channels.items()}
            source = (_iter_db3_messages(mf, fh, wanted) if isinstance(fh, sqlite3.Connection)
                      else _iter_file_messages(mf, fh, wanted))
            iterators.append(_tagged(source, number, lookup))
        for log_time, _, _, cid, pub_time, data, lookup in heapq.merge(*iterators):
            if cid not in lookup:
                continue  # counted as an orphan by the file reader
            topic, msg_type = lookup[cid]
            yield BagMessage(topic, msg_type, log_time, data, pub_time)

    def close(self) -> None:
        if self._mcaps:
            self._closed_skips = self.skips  # still answered once the files are closed
        for _, fh in self._mcaps:
            fh.close()
        self._mcaps = []

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def _tagged(source: Iterator[tuple[int, int, int, int, bytes]], number: int,
            lookup: dict[int, tuple[str, str]]) -> Iterator[tuple[Any, ...]]:
    """A file's messages as ``Bag.messages`` merges them: (log time, file number, order,
    channel, publish time, data, the file's channel lookup). A function, so that each file
    keeps its own number and lookup (a generator expression in the loop would see the last
    file's)."""
    return ((t, number, o, cid, p, d, lookup) for t, o, cid, p, d in source)


def _dedupe(paths: list[Path]) -> list[Path]:
    seen: set[Path] = set()
    out = []
    for p in paths:
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            out.append(p)
    return out


def open_bag(path: str | os.PathLike[str]) -> Bag:
    """Open a rosbag2 directory (metadata.yaml optional) or a bare ``.mcap``/``.db3`` file.

    In a directory only regular files that lie inside it (after following links) are
    opened; metadata.yaml entries pointing elsewhere are refused with a warning that names
    the entry, and their contents are never read.
    """
    path = Path(path)
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise BagError('no such bag (file or directory)', source=str(path)) from None
    except (OSError, ValueError) as exc:
        raise BagError(f'cannot open: {getattr(exc, "strerror", None) or exc}',
                       source=str(path)) from None
    if stat.S_ISREG(mode):
        storage = 'sqlite3' if path.suffix == DB3_SUFFIX else 'mcap'
        return Bag(path, storage, [path], None)
    if not stat.S_ISDIR(mode):
        raise BagError('not a bag: neither a regular file nor a directory (a FIFO, device '
                       'or socket is not read)', source=str(path))
    root = path.resolve()
    meta_path = path / METADATA_FILENAME
    notes: list[str] = []
    warnings: list[str] = []
    metadata = None
    if os.path.lexists(meta_path):
        if not _inside(root, meta_path):
            warnings.append(f'{meta_path}: a link to outside the bag directory; not read')
        elif not _is_regular(meta_path):
            warnings.append(f'{meta_path}: not a regular file; not read')
        else:
            try:
                metadata = read_metadata(meta_path)
            except BagError as exc:  # the data files still tell what the bag holds
                warnings.append(f'{exc}; ignored')
    try:
        entries = sorted(path.iterdir())
    except OSError as exc:
        raise BagError(f'cannot list the bag directory: {exc.strerror}',
                       source=str(path)) from None
    on_disk: list[Path] = []
    for entry in entries:
        if entry.suffix not in (MCAP_SUFFIX, DB3_SUFFIX):
            continue
        if not _is_regular(entry):
            warnings.append(f'{entry}: not a regular file (a FIFO, device, socket or '
                            'directory); not read')
        elif not _inside(root, entry):
            warnings.append(f'{entry}: a link to outside the bag directory; not read')
        else:
            on_disk.append(entry)
    files: list[Path] = []
    if metadata is not None:
        if metadata.storage_identifier not in ('', 'mcap', 'sqlite3'):
            raise BagError(f'storage {metadata.storage_identifier[:64]!r} is not supported '
                           '(mcap, sqlite3)', source=str(meta_path))
        for rel in metadata.relative_file_paths:
            candidate = path / rel
            if not _inside(root, candidate):
                warnings.append(f'{meta_path}: relative_file_paths entry {rel[:200]!r} lies '
                                'outside the bag directory; not opened')
            elif candidate in on_disk or (_is_regular(candidate)
                                          and candidate.suffix in (MCAP_SUFFIX, DB3_SUFFIX)):
                files.append(candidate)
            elif (path / Path(rel).name) in on_disk:
                files.append(path / Path(rel).name)
                notes.append(f'{meta_path}: file {rel} found as {Path(rel).name}')
            else:
                notes.append(f'{meta_path}: names {rel[:200]}, which does not exist (or is not '
                             'a regular .mcap/.db3 file)')
        files = _dedupe(files)
        extra = [p for p in on_disk if p.resolve() not in {f.resolve() for f in files}]
        if extra:
            notes.append(f'{meta_path}: does not list {", ".join(p.name for p in extra)}')
            files.extend(extra)
    else:
        files = on_disk
    if not files:
        found = ', '.join(p.name for p in entries) or 'nothing'
        raise BagError(f'no .mcap or .db3 file in the bag directory (found: {found[:500]})'
                       + ''.join(f'; {w}' for w in warnings), source=str(path))
    storage = 'sqlite3' if all(f.suffix == DB3_SUFFIX for f in files) else 'mcap'
    return Bag(path, storage, files, metadata, notes, warnings)
