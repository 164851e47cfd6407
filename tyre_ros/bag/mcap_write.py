"""A small MCAP writer (https://mcap.dev/spec): standard library and ``zstandard`` only.

It writes what :class:`tyre_ros.bag.writer.BagWriter` needs and nothing more: a chunked file
(no compression or zstd) with message indexes, one Data End record carrying the data-section
CRC, and a summary section (schemas, channels, statistics, chunk indexes, metadata indexes,
summary offsets) closed by a footer with the summary CRC and the trailing magic.

Schema and Channel records go into the chunk that is open when they are registered, ahead of
any message that uses them (as the ``mcap`` and ``libmcap`` writers do), so every complete
chunk in the file is self-describing; the summary repeats them. A chunk is closed when its
uncompressed records exceed ``chunk_size`` bytes, on :meth:`McapWriter.flush` and on
:meth:`McapWriter.finish`; its Chunk record and Message Index records are handed to the sink in
one ``write`` call, so a process killed afterwards leaves every closed chunk readable.

The sink only needs ``write`` and ``flush``; the writer counts the bytes itself (no ``tell``,
no seeking), so a pipe or an unbuffered file descriptor wrapper works.

Bulk writing: :meth:`McapWriter.add_messages` (one bytes object per message) and
:meth:`McapWriter.add_records` (Message records already laid out back to back, e.g. a numpy
structured array of :data:`MESSAGE_HEAD_FIELDS` and the message's fields) write the records,
message indexes and chunk boundaries of ``add_message`` called message by message.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any, Final, Protocol

import zstandard

if TYPE_CHECKING:   # numpy is imported by the bulk methods only
    import numpy as np
    import numpy.typing as npt

MAGIC: Final = b'\x89MCAP0\r\n'

OP_HEADER: Final = 0x01
OP_FOOTER: Final = 0x02
OP_SCHEMA: Final = 0x03
OP_CHANNEL: Final = 0x04
OP_MESSAGE: Final = 0x05
OP_CHUNK: Final = 0x06
OP_MESSAGE_INDEX: Final = 0x07
OP_CHUNK_INDEX: Final = 0x08
OP_STATISTICS: Final = 0x0B
OP_METADATA: Final = 0x0C
OP_METADATA_INDEX: Final = 0x0D
OP_SUMMARY_OFFSET: Final = 0x0E
OP_DATA_END: Final = 0x0F

COMPRESSION_NONE: Final = ''
COMPRESSION_ZSTD: Final = 'zstd'
COMPRESSIONS: Final = frozenset({COMPRESSION_NONE, COMPRESSION_ZSTD})
DEFAULT_CHUNK_SIZE: Final = 1024 * 1024
ZSTD_LEVEL: Final = 3  #: zstd's default level, what ``zstandard.compress`` uses
#: the zstd levels (negative: faster, larger)
ZSTD_LEVELS: Final = (-(1 << 17), zstandard.MAX_COMPRESSION_LEVEL)   # ZSTD_minCLevel()..
LIBRARY: Final = 'tyre_ros.bag.mcap_write'

_PREFIX = struct.Struct('<BQ')                    # opcode, record length
_MESSAGE_HEAD = struct.Struct('<BQHIQQ')          # prefix + channel, sequence, log, publish
_MESSAGE_FIXED = _MESSAGE_HEAD.size - _PREFIX.size  # 22
_INDEX_ENTRY = struct.Struct('<QQ')               # log_time, offset in the chunk records
_CHUNK_HEAD = struct.Struct('<BQQQQI')            # prefix + start, end, size, crc
_FOOTER_HEAD = struct.Struct('<BQQQ')             # prefix + summary_start, summary_offset_start
_U16, _U32, _U64 = struct.Struct('<H'), struct.Struct('<I'), struct.Struct('<Q')
_U16_U64 = struct.Struct('<HQ')
_CHUNK_INDEX_HEAD = struct.Struct('<QQQQ')        # start, end, chunk offset, chunk length
_STATS_FIXED = struct.Struct('<QHIIIIQQ')
_SUMMARY_OFFSET = struct.Struct('<BQQ')
_FOOTER_BODY = _U64.size * 2 + _U32.size            # 20
_U16_MAX, _U32_MAX = 0xFFFF, 0xFFFF_FFFF

#: the head of a Message record as numpy fields (packed): opcode, record length (the record's
#: size - 9), channel id, sequence, log time, publish time; the message data follows
MESSAGE_HEAD_FIELDS: Final = [('op', 'u1'), ('record_len', '<u8'), ('channel', '<u2'),
                              ('sequence', '<u4'), ('log_time', '<u8'), ('publish_time', '<u8')]
MESSAGE_HEAD_SIZE: Final = _MESSAGE_HEAD.size   # 31


class Sink(Protocol):
    """Where the bytes go: a binary file, a socket wrapper, ..."""

    def write(self, data: bytes | bytearray, /) -> object:
        """Write all of ``data``, as ``io.BufferedWriter.write`` does (no retry here)."""

    def flush(self) -> object:
        """Push buffered bytes to the OS (called by flush() and finish())."""


class McapError(ValueError):
    """Misuse of the writer (unknown id, wrong order of calls, unsupported option)."""


def message_heads(records: Any, sizes: npt.ArrayLike
                  ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """(channel ids, log times) of Message records laid out back to back in ``records``
    (bytes-like, C-contiguous), ``sizes[k]`` bytes each; ``McapError`` when the sizes do not
    add up to the buffer or a record is not a Message record of its size."""
    import numpy as np
    head_dtype = np.dtype(MESSAGE_HEAD_FIELDS)
    buf = _bytes_view(records)
    size = np.asarray(sizes, dtype=np.int64).reshape(-1)
    n = size.size
    if int(size.sum()) != buf.size:
        raise McapError(f'record sizes add up to {int(size.sum())} bytes, the records hold '
                        f'{buf.size}')
    if not n:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    if int(size.min()) < MESSAGE_HEAD_SIZE:
        raise McapError(f'a Message record has at least {MESSAGE_HEAD_SIZE} bytes, got '
                        f'{int(size.min())}')
    if bool(np.all(size == size[0])):   # one record size: a strided view, no gather
        head: npt.NDArray[Any] = np.ndarray((n,), dtype=head_dtype, buffer=buf,
                                            strides=(int(size[0]),))
    else:
        starts = np.cumsum(size) - size     # each head: one element of a byte-strided view
        heads: npt.NDArray[Any] = np.ndarray((buf.size - MESSAGE_HEAD_SIZE + 1,),
                           dtype=np.dtype((np.void, MESSAGE_HEAD_SIZE)), buffer=buf,
                           strides=(1,))
        head = heads[starts].view(head_dtype)
    bad = np.flatnonzero((head['op'] != OP_MESSAGE)
                         | (head['record_len'] != (size - _PREFIX.size).astype(np.uint64)))
    if bad.size:
        k = int(bad[0])
        raise McapError(f'record {k} (of {int(size[k])} bytes) is not a Message record of '
                        f'that size (opcode {int(head["op"][k])}, length '
                        f'{int(head["record_len"][k])})')
    return head['channel'].astype(np.int64), head['log_time'].astype(np.int64)


def _bytes_view(records: Any) -> npt.NDArray[np.uint8]:
    """``records`` as a flat uint8 array without copying (C-contiguous buffers only)."""
    import numpy as np
    if isinstance(records, np.ndarray):
        if not records.flags.c_contiguous:
            raise McapError('records must be C-contiguous')
        return records.reshape(-1).view(np.uint8)
    return np.frombuffer(records, dtype=np.uint8)


def _string(text: str) -> bytes:
    raw = text.encode()
    return _U32.pack(len(raw)) + raw


def _str_map(items: Mapping[str, str]) -> bytes:
    body = b''.join(_string(k) + _string(v) for k, v in items.items())
    return _U32.pack(len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return _PREFIX.pack(opcode, len(body)) + body


class McapWriter:
    """Write one MCAP file to ``sink``; call :meth:`start` first and :meth:`finish` last.

    :param sink: receives the file's bytes in order (never closed by the writer)
    :param chunk_size: a chunk is closed once its uncompressed records exceed this many bytes
    :param compression: :data:`COMPRESSION_ZSTD` or :data:`COMPRESSION_NONE`
    :param level: the zstd level (1 is ~1.5x faster than 3 on replay output, about as small)
    :param threads: zstd worker threads for a chunk (0: in the calling thread; any N >= 1
        writes the same bytes, chunks of a few MiB are split between them)
    """

    def __init__(self, sink: Sink, *, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 compression: str = COMPRESSION_ZSTD, level: int = ZSTD_LEVEL,
                 threads: int = 0) -> None:
        if compression not in COMPRESSIONS:
            raise McapError(f'unsupported chunk compression {compression!r}')
        if chunk_size <= 0:
            raise McapError('chunk_size must be > 0')
        if not ZSTD_LEVELS[0] <= level <= ZSTD_LEVELS[1]:
            raise McapError(f'zstd level {level} not in {ZSTD_LEVELS[0]}..{ZSTD_LEVELS[1]}')
        if threads < 0:
            raise McapError(f'zstd threads must be >= 0, got {threads}')
        self._sink = sink
        self._chunk_size = chunk_size
        self._compression = compression
        self._zstd = (zstandard.ZstdCompressor(level=level, threads=threads) if compression
                      else None)
        self._position = 0        # bytes handed to the sink
        self._data_crc = 0        # CRC-32 of the data section written so far
        self._started = False
        self._finished = False
        self._schemas: list[bytes] = []            # Schema records, id = index + 1
        self._channels: dict[int, bytes] = {}      # id -> Channel record
        self._channel_counts: dict[int, int] = {}  # messages per channel, closed chunks
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._message_count = 0                    # messages in closed chunks
        self._start_time = 0
        self._end_time = 0
        # the open chunk
        self._chunk = bytearray()
        self._direct: memoryview | None = None   # the open chunk's records (add_records)
        self._chunk_messages = 0
        self._chunk_start = 0
        self._chunk_end = 0
        self._message_indexes: dict[int, bytearray] = {}  # channel id -> (log_time, offset)s

    # -- counters ---------------------------------------------------------------------------
    @property
    def message_count(self) -> int:
        """Messages added so far (closed chunks and the open one)."""
        return self._message_count + self._chunk_messages

    @property
    def chunk_count(self) -> int:
        """Chunks written to the sink so far."""
        return len(self._chunk_indexes)

    @property
    def position(self) -> int:
        """Bytes handed to the sink so far (the end of the last record written whole)."""
        return self._position

    @property
    def closed_message_count(self) -> int:
        """Messages in the chunks written to the sink."""
        return self._message_count

    @property
    def closed_channel_counts(self) -> dict[int, int]:
        """Messages per channel id in the chunks written to the sink."""
        return dict(self._channel_counts)

    @property
    def closed_time_range(self) -> tuple[int, int] | None:
        """(first, last) log time in the chunks written to the sink; None before any."""
        return (self._start_time, self._end_time) if self._message_count else None

    @property
    def finished(self) -> bool:
        """True once :meth:`finish` has written the Data End record."""
        return self._finished

    def summary_size(self) -> int:
        """Bytes :meth:`finish` writes after the open chunk: Data End, summary, footer."""
        records = (sum(map(len, self._schemas)) + sum(map(len, self._channels.values()))
                   + sum(map(len, self._chunk_indexes))
                   + sum(map(len, self._metadata_indexes)))
        stats = _PREFIX.size + _STATS_FIXED.size + _U32.size + _U16_U64.size * len(
            self._channel_counts)
        groups = 1 + sum(bool(g) for g in (self._schemas, self._channels, self._chunk_indexes,
                                            self._metadata_indexes))  # + statistics
        offsets = groups * (_PREFIX.size + _SUMMARY_OFFSET.size)
        data_end = _PREFIX.size + _U32.size
        return data_end + records + stats + offsets + _FOOTER_HEAD.size + _U32.size + len(MAGIC)

    def close_chunk_if(self, fits: Callable[[int], bool]) -> bool:
        """Write the open chunk only if ``fits(encoded size)``; whether it was written (or
        there was none). After a failed write, to save the open chunk when there is room."""
        self._check_writing()
        return self._close_chunk(fits)

    def discard_open_chunk(self) -> int:
        """Drop the open chunk (after a failed write); returns how many messages it held.

        Bytes of a chunk whose write failed part-way are past :attr:`position`: truncate the
        file there, and :meth:`finish` then writes a summary of the chunks before it.
        """
        dropped = self._chunk_messages
        self._chunk = bytearray()
        self._direct = None
        self._chunk_messages = 0
        self._message_indexes = {}
        return dropped

    # -- writing ----------------------------------------------------------------------------
    def start(self, profile: str = '', library: str = LIBRARY) -> None:
        """Write the magic and the Header record."""
        if self._started:
            raise McapError('start() called twice')
        self._started = True
        self._write_data(MAGIC + _record(OP_HEADER, _string(profile) + _string(library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Add a Schema record (into the open chunk); returns its id (1, 2, ...)."""
        self._check_writing()
        schema_id = len(self._schemas) + 1
        if schema_id > _U16_MAX:
            raise McapError('too many schemas (ids are 16-bit)')
        record = _record(OP_SCHEMA, _U16.pack(schema_id) + _string(name) + _string(encoding)
                         + _U32.pack(len(data)) + bytes(data))
        self._schemas.append(record)
        self._chunk += record
        self._maybe_close_chunk()
        return schema_id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: Mapping[str, str] | None = None) -> int:
        """Add a Channel record (into the open chunk); returns its id (1, 2, ...).

        ``schema_id`` 0 means a channel without schema.
        """
        self._check_writing()
        if schema_id != 0 and not 1 <= schema_id <= len(self._schemas):
            raise McapError(f'unknown schema id {schema_id}')
        channel_id = len(self._channels) + 1
        if channel_id > _U16_MAX:
            raise McapError('too many channels (ids are 16-bit)')
        record = _record(OP_CHANNEL, _U16.pack(channel_id) + _U16.pack(schema_id)
                         + _string(topic) + _string(message_encoding)
                         + _str_map(metadata or {}))
        self._channels[channel_id] = record
        self._chunk += record
        self._maybe_close_chunk()
        return channel_id

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
        """Append a Message record to the open chunk (closed when it exceeds chunk_size)."""
        index = self._message_indexes.get(channel_id)
        if index is None:
            self._check_writing()
            if channel_id not in self._channels:
                raise McapError(f'unknown channel id {channel_id}')
            index = self._message_indexes[channel_id] = bytearray()
        chunk = self._chunk
        index += _INDEX_ENTRY.pack(log_time, len(chunk))
        chunk += _MESSAGE_HEAD.pack(OP_MESSAGE, _MESSAGE_FIXED + len(data), channel_id,
                                    sequence, log_time, publish_time)
        chunk += data
        if self._chunk_messages:
            if log_time < self._chunk_start:
                self._chunk_start = log_time
            elif log_time > self._chunk_end:
                self._chunk_end = log_time
        else:
            self._chunk_start = self._chunk_end = log_time
        self._chunk_messages += 1
        if len(chunk) > self._chunk_size:
            self._close_chunk()

    def add_messages(self, channel_ids: Any, log_times: Any, datas: Sequence[bytes],
                     publish_times: Any, sequences: Any) -> None:
        """``add_message`` for many messages at once, in order: the same records, message
        indexes and chunk boundaries, built a chunk at a time (numpy for the fixed heads).
        The integer columns are sequences or numpy arrays of one length with ``datas``."""
        import numpy as np
        n = len(datas)
        if not n:
            return
        self._check_writing()
        cids = np.asarray(channel_ids, dtype=np.int64)
        unknown = set(np.unique(cids).tolist()) - set(self._channels)
        if unknown:
            raise McapError(f'unknown channel id {min(unknown)}')
        lengths = np.fromiter(map(len, datas), dtype=np.int64, count=n)
        head = np.zeros(n, dtype=np.dtype([('op', 'u1'), ('len', '<u8'), ('cid', '<u2'),
                                           ('seq', '<u4'), ('log', '<u8'), ('pub', '<u8')]))
        head['op'] = OP_MESSAGE
        head['len'] = _MESSAGE_FIXED + lengths
        head['cid'] = cids
        head['seq'] = np.asarray(sequences, dtype=np.int64) & 0xFFFFFFFF
        logs = np.asarray(log_times, dtype=np.int64)
        head['log'] = logs
        head['pub'] = np.asarray(publish_times, dtype=np.int64)
        raw = head.tobytes()
        size = _MESSAGE_HEAD.size
        total = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(size + lengths, out=total[1:])
        pos = 0
        while pos < n:
            end, close = self._cut(total, pos, n)
            at = len(self._chunk) + total[pos:end] - total[pos]
            parts: list[bytes] = [b''] * (2 * (end - pos))
            parts[0::2] = [raw[i * size:(i + 1) * size] for i in range(pos, end)]
            parts[1::2] = datas[pos:end]
            self._chunk += b''.join(parts)
            self._index_records(cids[pos:end], logs[pos:end], at)
            pos = end
            if close:
                self._close_chunk()

    def _cut(self, total: npt.NDArray[np.int64], pos: int, n: int) -> tuple[int, bool]:
        """Where the records from ``pos`` on (``total``: their cumulative sizes) leave the
        open chunk: the end of those that still fit (at least one), and whether the chunk is
        then full (closes)."""
        import numpy as np
        room = max(self._chunk_size - len(self._chunk), 0)   # > size: closes after one
        end = int(np.searchsorted(total, total[pos] + room, side='right'))
        return min(end, n), end <= n

    def _index_records(self, cids: npt.NDArray[np.int64], logs: npt.NDArray[np.int64],
                       at: npt.NDArray[np.int64]) -> None:
        """Message index entries (log time, offset ``at`` in the chunk's records) of records
        just added to the open chunk, channels in the order they first come (as
        ``add_message`` registers them), and the chunk's time range and count."""
        import numpy as np
        order, first = np.unique(cids, return_index=True)
        for cid in order[np.argsort(first)].tolist():
            sel = cids == cid
            entries = np.empty((int(np.count_nonzero(sel)), 2), dtype='<u8')
            entries[:, 0] = logs[sel]
            entries[:, 1] = at[sel]
            index = self._message_indexes.setdefault(cid, bytearray())
            index += entries.tobytes()
        lo, hi = int(logs.min()), int(logs.max())
        if self._chunk_messages:
            self._chunk_start = min(self._chunk_start, lo)
            self._chunk_end = max(self._chunk_end, hi)
        else:
            self._chunk_start, self._chunk_end = lo, hi
        self._chunk_messages += int(cids.size)

    def add_records(self, records: Any, sizes: npt.ArrayLike,
                    channel_ids: npt.ArrayLike | None = None,
                    log_times: npt.ArrayLike | None = None,
                    after_chunk: Callable[[], None] | None = None) -> None:
        """Append Message records laid out back to back in ``records`` (bytes-like,
        C-contiguous; :data:`MESSAGE_HEAD_FIELDS` and the data), ``sizes[k]`` bytes each:
        the records, message indexes and chunk boundaries of ``add_message`` for the same
        messages. The buffer is not copied where whole chunks lie in it (it must not change
        until this returns). ``channel_ids``/``log_times``: those written in the records
        (from :func:`message_heads`, which is called when they are None); the channels must
        be registered. ``after_chunk`` is called after each chunk written."""
        import numpy as np
        buf = _bytes_view(records)
        size = np.asarray(sizes, dtype=np.int64).reshape(-1)
        if channel_ids is None or log_times is None:
            channel_ids, log_times = message_heads(buf, size)
        cids = np.asarray(channel_ids, dtype=np.int64)
        logs = np.asarray(log_times, dtype=np.int64)
        n = size.size
        if not n:
            return
        self._check_writing()
        if cids.size != n or logs.size != n:
            raise McapError(f'{n} records, {cids.size} channel ids, {logs.size} log times')
        unknown = set(np.unique(cids).tolist()) - set(self._channels)
        if unknown:
            raise McapError(f'unknown channel id {min(unknown)}')
        total = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(size, out=total[1:])
        pos = 0
        while pos < n:
            end, close = self._cut(total, pos, n)
            lo, hi = int(total[pos]), int(total[end])
            base = len(self._chunk)
            if close and not base:
                self._direct = buf[lo:hi].data   # a whole chunk: compressed in place
            else:
                self._chunk += buf[lo:hi].data
            self._index_records(cids[pos:end], logs[pos:end], base + total[pos:end] - lo)
            pos = end
            if close:
                self._close_chunk()
                if after_chunk is not None:
                    after_chunk()

    def flush(self) -> None:
        """Close the open chunk if it holds messages (chunk + message indexes), flush the sink.

        Schema and Channel records registered since the last chunk wait for the next one
        (the summary has them in any case).
        """
        self._check_writing()
        self._close_chunk()
        self._sink.flush()

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a Metadata record to the data section (the open chunk stays open)."""
        self._check_writing()
        record = _record(OP_METADATA, _string(name) + _str_map(data))
        self._metadata_indexes.append(_record(
            OP_METADATA_INDEX, _U64.pack(self._position) + _U64.pack(len(record))
            + _string(name)))
        self._write_data(record)

    def finish(self) -> None:
        """Close the open chunk; write Data End, the summary, the footer and the magic.

        The sink is flushed, not closed.
        """
        self._check_writing()
        self._close_chunk()
        self._write_data(_record(OP_DATA_END, _U32.pack(self._data_crc)))
        self._finished = True
        summary_start = self._position
        summary = bytearray()
        offsets = bytearray()
        stats = (_STATS_FIXED.pack(self._message_count, len(self._schemas), len(self._channels),
                                   0, len(self._metadata_indexes), len(self._chunk_indexes),
                                   self._start_time, self._end_time)
                 + _U32.pack(len(self._channel_counts) * _U16_U64.size)
                 + b''.join(_U16_U64.pack(cid, n) for cid, n in self._channel_counts.items()))
        groups = ((OP_SCHEMA, self._schemas), (OP_CHANNEL, list(self._channels.values())),
                  (OP_STATISTICS, [_record(OP_STATISTICS, stats)]),
                  (OP_CHUNK_INDEX, self._chunk_indexes),
                  (OP_METADATA_INDEX, self._metadata_indexes))
        for opcode, records in groups:
            if not records:
                continue
            group_start = summary_start + len(summary)
            for record in records:
                summary += record
            offsets += _record(OP_SUMMARY_OFFSET, _SUMMARY_OFFSET.pack(
                opcode, group_start, summary_start + len(summary) - group_start))
        summary_offset_start = summary_start + len(summary)
        summary += offsets
        footer_head = _FOOTER_HEAD.pack(OP_FOOTER, _FOOTER_BODY, summary_start,
                                        summary_offset_start)
        summary_crc = zlib.crc32(footer_head, zlib.crc32(summary))
        self._write(summary + footer_head + _U32.pack(summary_crc) + MAGIC)
        self._sink.flush()

    # -- internals --------------------------------------------------------------------------
    def _check_writing(self) -> None:
        if not self._started:
            raise McapError('start() must be called first')
        if self._finished:
            raise McapError('the file is finished')

    def _write(self, data: bytes | bytearray) -> None:
        self._sink.write(data)
        self._position += len(data)

    def _write_data(self, data: bytes | bytearray) -> None:
        self._write(data)
        self._data_crc = zlib.crc32(data, self._data_crc)

    def _maybe_close_chunk(self) -> None:
        if len(self._chunk) > self._chunk_size:
            self._close_chunk()

    def _close_chunk(self, fits: Callable[[int], bool] | None = None) -> bool:
        """Write the open chunk and its message indexes (nothing when it has no messages).

        ``fits(n)``: asked with the encoded size first; False leaves the chunk open, unwritten.
        """
        if not self._chunk_messages:
            return True
        # replaced by a fresh buffer below, so no copy
        records = self._chunk if self._direct is None else self._direct
        crc = zlib.crc32(records)
        payload = self._zstd.compress(records) if self._zstd is not None else records
        compression = _string(self._compression)
        body_length = _CHUNK_HEAD.size - _PREFIX.size + len(compression) + 8 + len(payload)
        chunk_offset = self._position
        out = bytearray(_CHUNK_HEAD.pack(OP_CHUNK, body_length, self._chunk_start,
                                         self._chunk_end, len(records), crc))
        out += compression
        out += _U64.pack(len(payload))
        out += payload
        chunk_length = len(out)
        index_offsets = bytearray()
        for channel_id, entries in self._message_indexes.items():
            index_offsets += _U16_U64.pack(channel_id, chunk_offset + len(out))
            out += _PREFIX.pack(OP_MESSAGE_INDEX, 6 + len(entries))
            out += _U16.pack(channel_id)
            out += _U32.pack(len(entries))
            out += entries
        if fits is not None and not fits(len(out)):
            return False
        self._write_data(out)  # first: if it raises, the summary does not claim this chunk
        self._chunk_indexes.append(_record(
            OP_CHUNK_INDEX,
            _CHUNK_INDEX_HEAD.pack(self._chunk_start, self._chunk_end, chunk_offset, chunk_length)
            + _U32.pack(len(index_offsets)) + index_offsets
            + _U64.pack(len(out) - chunk_length) + compression
            + _U64.pack(len(payload)) + _U64.pack(len(records))))
        for channel_id, entries in self._message_indexes.items():
            self._channel_counts[channel_id] = (self._channel_counts.get(channel_id, 0)
                                                + len(entries) // _INDEX_ENTRY.size)
        if self._message_count:
            self._start_time = min(self._start_time, self._chunk_start)
            self._end_time = max(self._end_time, self._chunk_end)
        else:
            self._start_time, self._end_time = self._chunk_start, self._chunk_end
        self._message_count += self._chunk_messages
        self._chunk = bytearray()
        self._direct = None
        self._chunk_messages = 0
        self._message_indexes = {}
        return True
