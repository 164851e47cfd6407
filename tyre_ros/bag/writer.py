"""Recording rosbag2 (Jazzy, storage ``mcap``) bags from already-serialized CDR messages.

Layout written, as ``ros2 bag record -s mcap`` does in Jazzy: a directory ``<path>`` with
``<name>_0.mcap`` and, at close, ``metadata.yaml`` (version 9). The MCAP file has profile
``ros2``, one ``ros2msg`` schema per type with the full concatenated definition, one ``cdr``
channel per topic with ``offered_qos_profiles`` and ``topic_type_hash`` metadata, chunked
messages (optionally zstd) with message indexes, a ``rosbag2`` metadata record and a summary.

Writing never blocks the caller: :meth:`BagWriter.write` enqueues to a background thread; when
more than ``max_queue_bytes`` wait (slow disk), new messages are dropped and counted in
:attr:`BagWriter.dropped`. Chunks go to the file as they fill and at least every
``flush_interval_s`` seconds, with unbuffered writes, so a run killed with SIGKILL keeps every
message up to the last completed chunk (see :func:`tyre_ros.bag.reader.open_bag`).

Bulk writing (the replay's output): :meth:`BagWriter.write_records` hands Message records
already laid out back to back (numpy-built, with channel ids and sequence numbers from
:meth:`BagWriter.claim_sequences`) to the same thread, which chunks, indexes, compresses and
writes them while the caller builds the next ones; it waits for room in the queue instead of
dropping. :meth:`BagWriter.write_many` writes in the caller's thread.
"""

from __future__ import annotations

import errno
import json
import os
import queue
import re
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Protocol

from tyre_ros.bag.errors import BagError
from tyre_ros.bag.mcap_write import (
    COMPRESSION_NONE,
    COMPRESSION_ZSTD,
    ZSTD_LEVEL,
    ZSTD_LEVELS,
    McapError,
    McapWriter,
    message_heads,
)
from tyre_ros.bag.msgdefs import message_definition
from tyre_ros.bag.qos import RECORDED_DEFAULT_QOS, QosProfile, qos_yaml_text

METADATA_FILENAME = 'metadata.yaml'
METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'
STORAGE_IDENTIFIER = 'mcap'
SERIALIZATION_FORMAT = 'cdr'
_PLAIN_RE = re.compile(r'^[A-Za-z_/][A-Za-z0-9_./:+-]*$')
_YAML_WORDS = frozenset({'true', 'false', 'null', 'yes', 'no', 'on', 'off', 'y', 'n', '~'})


@dataclass
class TopicRecord:
    """One entry of topics_with_message_count."""

    name: str
    msg_type: str
    message_count: int
    serialization_format: str = SERIALIZATION_FORMAT
    qos_profiles: list[QosProfile] = field(default_factory=list)
    type_description_hash: str = ''


@dataclass
class BagMetadata:
    """The fields of rosbag2_bagfile_information this package reads and writes."""

    version: int
    storage_identifier: str
    starting_time_ns: int
    duration_ns: int
    message_count: int
    topics: list[TopicRecord]
    relative_file_paths: list[str]
    compression_format: str = ''
    compression_mode: str = ''
    ros_distro: str = ''
    custom_data: dict[str, str] = field(default_factory=dict)
    files: list[dict[str, Any]] = field(default_factory=list)


def _scalar(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, int):
        return str(value)
    text = str(value)
    if text and _PLAIN_RE.match(text) and text.lower() not in _YAML_WORDS:
        return text
    return json.dumps(text)  # a JSON string is a valid YAML double-quoted scalar


def _emit(value: Any, indent: int, lines: list[str], lead: str = '') -> None:
    """Block YAML in yaml-cpp's layout (sequences indented under their key)."""
    pad = ' ' * indent
    if isinstance(value, dict):
        if not value:
            lines[-1] += ' {}'
            return
        first = True
        for key, item in value.items():
            prefix = lead if first else ' ' * len(lead)
            first = False
            if isinstance(item, (dict, list)) and item:
                lines.append(f'{pad}{prefix}{key}:')
                _emit(item, indent + len(prefix) + 2, lines)
            elif item is None:
                lines.append(f'{pad}{prefix}{key}: ~')
            elif isinstance(item, (dict, list)):
                lines.append(f'{pad}{prefix}{key}: {"{}" if isinstance(item, dict) else "[]"}')
            else:
                lines.append(f'{pad}{prefix}{key}: {_scalar(item)}')
    elif isinstance(value, list):
        for item in value:
            if isinstance(item, dict):
                _emit(item, indent, lines, lead='- ')
            else:
                lines.append(f'{pad}- {_scalar(item)}')


def metadata_dict(meta: BagMetadata) -> dict[str, Any]:
    """rosbag2_bagfile_information as version 9 orders it (rosbag2_storage/yaml.hpp)."""
    return {
        'version': meta.version,
        'storage_identifier': meta.storage_identifier,
        'duration': {'nanoseconds': meta.duration_ns},
        'starting_time': {'nanoseconds_since_epoch': meta.starting_time_ns},
        'message_count': meta.message_count,
        'topics_with_message_count': [
            {'topic_metadata': {
                'name': t.name, 'type': t.msg_type,
                'serialization_format': t.serialization_format,
                'offered_qos_profiles': [q.to_dict() for q in t.qos_profiles],
                'type_description_hash': t.type_description_hash},
             'message_count': t.message_count} for t in meta.topics],
        'compression_format': meta.compression_format,
        'compression_mode': meta.compression_mode,
        'relative_file_paths': list(meta.relative_file_paths),
        'files': meta.files,
        'custom_data': dict(meta.custom_data) or None,
        'ros_distro': meta.ros_distro,
    }


def dump_metadata_body(meta: BagMetadata) -> str:
    """The unwrapped YAML (what the MCAP ``rosbag2`` record holds as serialized_metadata)."""
    lines: list[str] = []
    _emit(metadata_dict(meta), 0, lines)
    return '\n'.join(lines)


def dump_metadata(meta: BagMetadata) -> str:
    """The full metadata.yaml text."""
    lines = ['rosbag2_bagfile_information:']
    _emit(metadata_dict(meta), 2, lines)
    return '\n'.join(lines) + '\n'


def write_metadata(directory: Path, meta: BagMetadata) -> Path:
    """Write ``metadata.yaml`` atomically (temp file + rename)."""
    path = directory / METADATA_FILENAME
    tmp = path.with_suffix('.yaml.tmp')
    tmp.write_text(dump_metadata(meta), encoding='utf-8')
    os.replace(tmp, path)
    return path




MCAP_PROFILE = 'ros2'
LIBRARY = 'tyre_ros bag writer (tyre_ros.bag.mcap_write)'
DEFAULT_CHUNK_SIZE = 768 * 1024  #: libmcap's default, which rosbag2 uses
DEFAULT_FLUSH_INTERVAL_S = 1.0
DEFAULT_MAX_QUEUE_BYTES = 64 * 1024 * 1024
COMPRESSIONS = {'none': COMPRESSION_NONE, 'zstd': COMPRESSION_ZSTD}
_POLL_S = 0.05


class Sink(Protocol):
    """Where :class:`BagWriter` puts the file's bytes (``_DirectSink``; tests inject others).

    ``truncate`` and ``linked`` are optional: without them a failed write cannot be cut
    back and a removed file is not noticed.
    """

    def write(self, data: bytes | bytearray | memoryview, /) -> object: ...
    def flush(self) -> object: ...
    def fsync(self) -> None: ...
    def close(self) -> None: ...


class _DirectSink:
    """Unbuffered file sink: every record the MCAP writer emits reaches the OS at once."""

    def __init__(self, path: Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
        return len(data)

    def flush(self) -> None:
        return None

    def fsync(self) -> None:
        os.fsync(self._fd)

    def truncate(self, size: int) -> None:
        """Cut the file back to ``size`` bytes (a write that failed part-way)."""
        os.ftruncate(self._fd, size)
        os.lseek(self._fd, size, os.SEEK_SET)

    def linked(self) -> bool:
        """False once the file has been removed from its directory (writes go nowhere)."""
        return os.fstat(self._fd).st_nlink > 0

    def close(self) -> None:
        os.close(self._fd)


class _Reserve:
    """Disk space held back for the end of the recording.

    A file next to the MCAP (``.<name>.reserve``) allocated with ``posix_fallocate`` to the
    size that the summary, the footer and metadata.yaml will need, grown as chunks are
    written. When the disk fills up, it is released first, so the recording can still be
    finished as a valid MCAP up to the last complete chunk. Removed at close.
    """

    STEP = 64 * 1024

    def __init__(self, path: Path, size: int) -> None:
        self.path = path
        self.size = 0
        self._fd: int | None = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        try:
            self.grow(size)
        except OSError:
            self.release()
            raise

    def grow(self, size: int) -> None:
        """Hold at least ``size`` bytes; ``OSError`` (ENOSPC) when the disk cannot. A file
        system without fallocate (EOPNOTSUPP, EINVAL) gets no reserve."""
        if self._fd is None or size <= self.size:
            return
        size = -(-size // self.STEP) * self.STEP
        try:
            os.posix_fallocate(self._fd, 0, size)
        except OSError as exc:
            if exc.errno not in (errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS):
                raise
            self.release()
            return
        self.size = size

    def release(self) -> None:
        """Give the space back (idempotent, never raises)."""
        fd, self._fd = self._fd, None
        self.size = 0
        if fd is not None:
            try:
                os.close(fd)
            except OSError:
                pass
        try:
            os.unlink(self.path)
        except OSError:
            pass


@dataclass
class _Topic:
    name: str
    msg_type: str
    qos: list[QosProfile]
    type_hash: str
    channel_id: int
    count: int = 0
    sequence: int = 0


_FLUSH = object()
_STOP = object()
_RECORDS = object()
#: bytes held back beyond the computed size of the summary and metadata.yaml
RESERVE_MARGIN = 16 * 1024


def failure_text(exc: BaseException) -> str:
    """``[Errno 28] No space left on device`` / the message of a BagError, on one line."""
    if isinstance(exc, OSError) and exc.strerror:
        return f'[Errno {exc.errno}] {exc.strerror}'
    return str(exc).replace('\n', ' ')


class BagWriter:
    """Write a rosbag2 MCAP bag. Use as a context manager or call :meth:`close`.

    :meth:`write_records` (pre-built Message records, the replay's bulk output) goes through
    the same thread and failure handling; it waits for room instead of dropping.

    A failing disk (full, EIO, the file or its directory removed) stops the recording, never
    the caller: the writer thread cuts the file back to the last complete chunk and
    finishes it there (summary and footer, in the space held back for them, so every MCAP
    reader opens it), :attr:`error` says why, and :meth:`write` returns False from then on
    and counts the message in :attr:`lost`. :meth:`close` still writes metadata.yaml when it
    can and then raises ``BagError`` naming the failure. The recording does not resume when
    space comes back.

    :param path: bag directory to create (must not exist or be empty)
    :param compression: ``'zstd'`` (chunk compression) or ``'none'``
    :param compression_level: the zstd level (``mcap_write.ZSTD_LEVEL`` = 3 by default)
    :param compression_threads: zstd's own worker threads (0: the writer thread compresses)
    :param chunk_size: uncompressed bytes after which a chunk is written out
    :param flush_interval_s: a non-empty chunk is written out at least this often
    :param max_queue_bytes: messages waiting for the writer thread beyond this are dropped
    :param fsync: also fsync after each chunk (survives power loss, slower)
    :param custom_data: metadata.yaml custom_data
    :param open_sink: opens the .mcap file (default: an unbuffered file); for fault injection
    """

    def __init__(self, path: str | os.PathLike[str], *, compression: str = 'zstd',
                 compression_level: int = ZSTD_LEVEL, compression_threads: int = 0,
                 chunk_size: int = DEFAULT_CHUNK_SIZE,
                 flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S,
                 max_queue_bytes: int = DEFAULT_MAX_QUEUE_BYTES, fsync: bool = False,
                 custom_data: dict[str, str] | None = None,
                 open_sink: Callable[[Path], Sink] | None = None) -> None:
        if compression not in COMPRESSIONS:
            raise BagError(f'compression must be one of {sorted(COMPRESSIONS)}, '
                           f'got {compression!r}', source=str(path))
        if chunk_size <= 0 or flush_interval_s <= 0 or max_queue_bytes <= 0:
            raise BagError('chunk_size, flush_interval_s and max_queue_bytes must be > 0',
                           source=str(path))
        self.path = Path(path)
        self.file_path = self.path / f'{self.path.name}_0.mcap'
        if not ZSTD_LEVELS[0] <= compression_level <= ZSTD_LEVELS[1]:
            raise BagError(f'compression_level {compression_level} not in '
                           f'{ZSTD_LEVELS[0]}..{ZSTD_LEVELS[1]}', source=str(path))
        if compression_threads < 0:
            raise BagError(f'compression_threads must be >= 0, got {compression_threads}',
                           source=str(path))
        try:
            if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
                raise BagError('bag directory already exists and is not empty',
                               source=str(self.path))
            self.path.mkdir(parents=True, exist_ok=True)
            self._sink: Sink = (open_sink or _DirectSink)(self.file_path)
        except OSError as exc:
            raise BagError(f'cannot create bag: {failure_text(exc)}',
                           source=str(self.path)) from None
        self.compression = compression
        self.custom_data = dict(custom_data or {})
        self._fsync = fsync
        self._flush_interval = flush_interval_s
        self._mcap = McapWriter(self._sink, chunk_size=chunk_size,
                                compression=COMPRESSIONS[compression], level=compression_level,
                                threads=compression_threads)
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._by_channel: dict[int, _Topic] = {}
        self._lock = threading.Lock()        # the MCAP writer (file I/O happens under it)
        self._bytes_lock = threading.Lock()  # the queue size only: never held during I/O
        self._room = threading.Condition(self._bytes_lock)  # write_records waits on it
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._queued_bytes = 0
        self._max_queue_bytes = max_queue_bytes
        self.dropped = 0  #: messages dropped because the queue was full
        self.written = 0  #: messages handed to the MCAP writer
        self._lost_queued = 0  # accepted, then not in the file (writer thread)
        self._lost_refused = 0  # refused by write() after the failure (caller thread)
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._error: BaseException | None = None
        self._finish_error: BaseException | None = None
        self._closed = False
        self._chunks_seen = 0
        try:
            self._mcap.start(profile=MCAP_PROFILE, library=LIBRARY)
            self._reserve = _Reserve(self.path / f'.{self.file_path.name}.reserve',
                                     self._reserve_needed())
        except OSError as exc:
            self._close_sink()
            raise BagError(f'cannot create bag: {failure_text(exc)}',
                           source=str(self.path)) from None
        self._thread = threading.Thread(target=self._run, name='tyre_ros-bag-writer', daemon=True)
        self._thread.start()

    # -- public API -------------------------------------------------------------------------
    @property
    def error(self) -> str | None:
        """Why the recording stopped (one line), or None while it is fine."""
        exc = self._error
        return None if exc is None else failure_text(exc)

    @property
    def lost(self) -> int:
        """Messages given to :meth:`write` that are not in the file because it failed."""
        return self._lost_queued + self._lost_refused

    @property
    def complete(self) -> bool:
        """After a failure: whether the file was finished (summary, footer) all the same."""
        return self._mcap.finished and self._finish_error is None

    def add_topic(self, name: str, msg_type: str, qos: QosProfile | list[QosProfile] | None = None
                  ) -> None:
        """Declare a topic; its schema comes from the installed package of ``msg_type``."""
        self._check_open()
        if name in self._topics:
            if self._topics[name].msg_type != msg_type:
                raise BagError(f'topic {name} already added with type '
                               f'{self._topics[name].msg_type}', source=str(self.file_path))
            return
        definition = message_definition(msg_type)
        profiles = [RECORDED_DEFAULT_QOS] if qos is None else (
            [qos] if isinstance(qos, QosProfile) else list(qos))
        with self._lock:
            if self._error is not None:  # failed: nothing is written any more
                return
            try:
                schema_id = self._schemas.get(definition.msg_type)
                if schema_id is None:
                    schema_id = self._mcap.register_schema(
                        definition.msg_type, definition.encoding, definition.text.encode())
                    self._schemas[definition.msg_type] = schema_id
                channel_id = self._mcap.register_channel(
                    name, SERIALIZATION_FORMAT, schema_id,
                    {'offered_qos_profiles': qos_yaml_text(profiles),
                     'topic_type_hash': definition.type_hash})
            except OSError as exc:
                self._fail(exc)
                return
            self._topics[name] = _Topic(name, definition.msg_type, profiles,
                                        definition.type_hash, channel_id)
            self._by_channel[channel_id] = self._topics[name]

    def write(self, topic: str, cdr_bytes: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> bool:
        """Enqueue one serialized message; False if it was dropped (queue full, counted in
        :attr:`dropped`) or the recording has failed (counted in :attr:`lost`). Never blocks
        and never raises for a disk error."""
        if self._error is not None:
            self._lost_refused += 1
            return False
        self._check_open()
        if topic not in self._topics:
            raise BagError(f'unknown topic {topic!r}: call add_topic first',
                           source=str(self.file_path))
        size = len(cdr_bytes)
        if self._queued_bytes + size > self._max_queue_bytes:
            self.dropped += 1
            return False
        info = self._topics[topic]
        with self._bytes_lock:
            self._queued_bytes += size
            sequence = info.sequence   # numbered here: write_records' numbers come after
            info.sequence += 1
        self._queue.put((topic, bytes(cdr_bytes), int(log_time_ns),
                         int(log_time_ns if publish_time_ns is None else publish_time_ns),
                         sequence))
        return True

    def claim_sequences(self, topic: str, count: int) -> tuple[int, int]:
        """(MCAP channel id, first sequence number) of the next ``count`` messages on
        ``topic``, for records the caller builds for :meth:`write_records` (sequence numbers
        are per topic, from 0, in the order messages are handed over; MCAP keeps them modulo
        2**32)."""
        self._check_open()
        info = self._topics.get(topic)
        if info is None:
            raise BagError(f'unknown topic {topic!r}: call add_topic first',
                           source=str(self.file_path))
        if count < 0:
            raise BagError(f'count must be >= 0, got {count}', source=str(self.file_path))
        with self._bytes_lock:
            first = info.sequence
            info.sequence += count
        return info.channel_id, first

    def write_records(self, records: Any, sizes: Any,
                      done: Callable[[], object] | None = None) -> bool:
        """Hand over MCAP Message records laid out back to back (bytes-like or a
        C-contiguous numpy array, not copied: do not change it afterwards), ``sizes[k]``
        bytes each, with channel ids and sequence numbers from :meth:`claim_sequences`.

        The writer thread puts them into chunks (the records, message indexes and chunk
        boundaries of ``write`` message by message), compresses and writes them, so the
        caller can go on. Waits while more than ``max_queue_bytes`` are queued (never drops);
        ``write`` calls made meanwhile may be dropped. False if the recording has failed
        (counted in :attr:`lost`; ``close`` says why). ``BagError`` for records that are not
        Message records of their sizes, or of no topic added. ``done``: called (in the writer
        thread) once the records are no longer used, when they were accepted (True), so the
        caller can reuse the buffer."""
        try:
            channels, log_times = message_heads(records, sizes)
        except McapError as exc:
            raise BagError(f'write_records: {exc}', source=str(self.file_path)) from None
        import numpy as np
        n = channels.size
        if self._error is not None:
            self._lost_refused += n
            return False
        self._check_open()
        if not n:
            return True
        unknown = set(np.unique(channels).tolist()) - set(self._by_channel)
        if unknown:
            raise BagError(f'write_records: channel id {min(unknown)} is no topic added',
                           source=str(self.file_path))
        size = int(np.asarray(sizes, dtype=np.int64).sum())
        with self._room:
            while (self._queued_bytes and self._queued_bytes + size > self._max_queue_bytes
                   and self._error is None):
                self._room.wait(_POLL_S)
            if self._error is None:
                self._queued_bytes += size
        if self._error is not None:
            self._lost_refused += n
            return False
        self._queue.put((_RECORDS, records, np.asarray(sizes, dtype=np.int64).reshape(-1),
                         channels, log_times, size, done))
        return True

    def write_many(self, topics: Sequence[str], which: Sequence[int],
                   datas: Sequence[bytes], log_times_ns: Sequence[int]) -> bool:
        """Write many serialized messages at once, in order: message ``k`` on topic
        ``topics[which[k]]`` (the replay's bulk output; topics no message goes to need not
        have been added). Waits for the queue first (after
        ``write`` calls: ``flush``), then writes in the caller's thread; never drops. False
        if the recording has failed (counted in :attr:`lost`; ``close`` says why)."""
        if self._error is not None:
            self._lost_refused += len(datas)
            return False
        self._check_open()
        import numpy as np
        used = set(np.unique(np.asarray(which, dtype=np.int64)).tolist())
        for k, topic in enumerate(topics):   # only those a message goes to must exist
            if k in used and topic not in self._topics:
                raise BagError(f'unknown topic {topic!r}: call add_topic first',
                               source=str(self.file_path))
        if used and (min(used) < 0 or max(used) >= len(topics)):
            raise BagError(f'topic index out of range 0..{len(topics) - 1}',
                           source=str(self.file_path))
        if self._queued_bytes:
            try:
                self.flush(60.0)
            except BagError:
                pass  # the failure is reported below and by close()
        self._guarded(self._write_many, topics, which, datas, log_times_ns)
        return self._error is None

    def _write_many(self, topics: Sequence[str], which: Sequence[int], datas: Sequence[bytes],
                    log_times_ns: Sequence[int]) -> None:
        import numpy as np
        infos = [self._topics[t] for t in topics]
        pick = np.asarray(which, dtype=np.int64)
        times = np.asarray(log_times_ns, dtype=np.int64)
        cids = np.asarray([i.channel_id for i in infos], dtype=np.int64)[pick]
        seqs = np.empty(pick.size, dtype=np.int64)
        for k, info in enumerate(infos):
            sel = np.flatnonzero(pick == k)
            seqs[sel] = info.sequence + np.arange(sel.size)
        self._mcap.add_messages(cids, times, datas, times, seqs)
        for k, info in enumerate(infos):
            count = int(np.count_nonzero(pick == k))
            info.sequence += count
            info.count += count
        self.written += pick.size
        if pick.size:
            lo, hi = int(times.min()), int(times.max())
            self._start_ns = lo if self._start_ns is None else min(self._start_ns, lo)
            self._end_ns = hi if self._end_ns is None else max(self._end_ns, hi)
        if self._mcap.chunk_count != self._chunks_seen:
            self._chunks_seen = self._mcap.chunk_count
            self._after_chunks()

    def flush(self, timeout_s: float = 10.0) -> None:
        """Block until everything enqueued so far is in the file (chunk closed)."""
        self._check_open()
        done = threading.Event()
        self._queue.put((_FLUSH, done))
        if not done.wait(timeout_s):
            raise BagError(f'flush did not finish within {timeout_s} s',
                           source=str(self.file_path))
        if self._error is not None:
            raise BagError(f'recording failed: {self.error}', source=str(self.file_path))

    def close(self) -> None:
        """Drain the queue, write the summary, the rosbag2 record and metadata.yaml.

        After a failure the file has already been finished at its last complete chunk;
        metadata.yaml is still written when possible, then ``BagError`` names the failure.
        """
        if self._closed:
            return
        self._closed = True
        self._queue.put((_STOP, None))
        self._thread.join()
        with self._lock:
            if self._error is None:
                try:
                    self._mcap.flush()
                except OSError as exc:
                    self._fail(exc)
                else:
                    self._finish_file()
        self._close_sink()
        self._reserve.release()
        meta_error = None
        try:
            write_metadata(self.path, self.metadata())
        except OSError as exc:
            meta_error = exc
        if self._error is not None:
            meta = ('' if meta_error is None
                    else f'; metadata.yaml not written ({failure_text(meta_error)})')
            raise BagError(f'recording failed: {self.error}; {self._kept_text()}{meta}',
                           source=str(self.file_path))
        if meta_error is not None:
            raise BagError(f'cannot write metadata.yaml: {failure_text(meta_error)}',
                           source=str(self.path))

    def metadata(self) -> BagMetadata:
        """The metadata as it stands (what close() writes; after a failure, what the file
        holds)."""
        if self._error is not None:
            counts = self._mcap.closed_channel_counts
            for t in self._topics.values():
                t.count = counts.get(t.channel_id, 0)
            span = self._mcap.closed_time_range
            start, end = span if span is not None else (0, None)
            message_count = self._mcap.closed_message_count
        else:
            start, end, message_count = self._start_ns or 0, self._end_ns, self.written
        duration = (end - start) if end is not None else 0
        name = self.file_path.name
        topics = [TopicRecord(t.name, t.msg_type, t.count, SERIALIZATION_FORMAT, t.qos,
                              t.type_hash) for t in self._topics.values()]
        return BagMetadata(
            version=METADATA_VERSION, storage_identifier=STORAGE_IDENTIFIER,
            starting_time_ns=start, duration_ns=duration, message_count=message_count,
            topics=topics, relative_file_paths=[name],
            compression_format='', compression_mode='', ros_distro=ROS_DISTRO,
            custom_data=self.custom_data,
            files=[{'path': name, 'starting_time': {'nanoseconds_since_epoch': start},
                    'duration': {'nanoseconds': duration}, 'message_count': message_count}])

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # -- failure handling -------------------------------------------------------------------
    def _kept_text(self) -> str:
        state = ('finished' if self.complete
                 else 'not finished (no summary: readers that need one will not open it)')
        return (f'the file holds {self._mcap.closed_message_count} messages up to its last '
                f'complete chunk ({state}), {self.lost} were lost')

    def _reserve_needed(self) -> int:
        meta = len(dump_metadata_body(self.metadata()))
        # the rosbag2 Metadata record and its index, then metadata.yaml on the same disk
        return self._mcap.summary_size() + 2 * meta + RESERVE_MARGIN

    def _after_chunks(self) -> None:
        """After chunks were written: notice a removed file, hold back summary space."""
        linked = getattr(self._sink, 'linked', None)
        if linked is not None and not linked():
            raise BagError('the recording file was removed (its directory deleted?); what '
                           'was written since is gone', source=str(self.file_path))
        self._reserve.grow(self._reserve_needed())

    def _truncate(self, size: int) -> None:
        truncate = getattr(self._sink, 'truncate', None)
        if truncate is not None:
            try:
                truncate(size)
            except OSError:
                pass

    def _fail(self, exc: BaseException) -> None:
        """Stop recording (call with ``_lock`` held): cut the file back to the last complete
        chunk and finish it there."""
        if self._error is not None:
            return
        self._error = exc
        self._truncate(self._mcap.position)
        if isinstance(exc, OSError) and not self._mcap.finished:
            # the open chunk after all, if the disk has room for it and for the summary
            self._reserve.release()
            try:
                self._mcap.close_chunk_if(self._room_for)
            except OSError:
                self._truncate(self._mcap.position)
        self._lost_queued += self._mcap.discard_open_chunk()
        if not self._mcap.finished:
            self._finish_file()

    def _room_for(self, chunk_bytes: int) -> bool:
        """Whether the disk has ``chunk_bytes`` free beyond what the summary needs."""
        try:
            st = os.statvfs(self.path)
        except OSError:
            return False
        return st.f_bavail * st.f_frsize >= chunk_bytes + self._reserve_needed()

    def _finish_file(self) -> None:
        """The rosbag2 record, Data End, summary and footer, in the space held back for them
        (released first); on a disk error the file is cut back to where it was."""
        self._reserve.release()
        end = self._mcap.position
        try:
            self._mcap.add_metadata('rosbag2', {
                'serialized_metadata': dump_metadata_body(self.metadata()),
                'ROS_DISTRO': ROS_DISTRO})
            self._mcap.finish()
            if self._fsync:
                self._sink.fsync()
        except OSError as exc:
            self._finish_error = exc
            self._truncate(end)
            if self._error is None:
                self._error = exc

    def _close_sink(self) -> None:
        try:
            self._sink.close()
        except OSError as exc:
            if self._error is None:
                self._error = exc

    # -- writer thread ----------------------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise BagError('bag writer is closed', source=str(self.file_path))

    def _run(self) -> None:
        last_flush = time.monotonic()
        pending = 0
        while True:
            try:
                item = self._queue.get(timeout=_POLL_S)
            except queue.Empty:
                item = None
            if item is not None and item[0] is _STOP:
                return
            if item is not None and item[0] is _RECORDS:
                if self._error is None:
                    self._guarded(self._write_records, *item[1:6])
                else:
                    self._discard_records(item[5], item[2].size)
                if item[6] is not None:
                    try:
                        item[6]()
                    except Exception:  # noqa: BLE001 - the caller's; never the thread
                        pass
                item = None   # done; write()'s chunk may still be due below
            if item is not None and item[0] is _FLUSH:
                if self._error is None:
                    self._guarded(self._flush_chunk)
                pending = 0
                last_flush = time.monotonic()
                item[1].set()
                continue
            if self._error is not None:  # failed: drain and count
                if item is not None:
                    self._discard(item[1])
                continue
            if item is not None:
                self._guarded(self._write_one, *item)
                pending += 1
            if pending and time.monotonic() - last_flush >= self._flush_interval:
                self._guarded(self._flush_chunk)
                pending = 0
                last_flush = time.monotonic()

    def _guarded(self, func: Callable[..., None], *args: Any) -> None:
        """Run a writing step; a failure stops the recording (never the thread)."""
        with self._lock:
            try:
                func(*args)
            except Exception as exc:  # noqa: BLE001 - reported through error/close
                self._fail(exc)

    def _flush_chunk(self) -> None:
        self._mcap.flush()
        if self._fsync:
            self._sink.fsync()
        self._chunks_seen = self._mcap.chunk_count
        self._after_chunks()

    def _discard(self, data: bytes) -> None:
        with self._bytes_lock:
            self._queued_bytes -= len(data)
        self._lost_queued += 1

    def _discard_records(self, size: int, count: int) -> None:
        with self._room:
            self._queued_bytes -= size
            self._room.notify_all()
        self._lost_queued += count

    def _write_records(self, records: Any, sizes: Any, channels: Any, log_times: Any,
                       size: int) -> None:
        import numpy as np
        with self._room:
            self._queued_bytes -= size
            self._room.notify_all()
        before = self._mcap.message_count
        try:
            self._mcap.add_records(records, sizes, channels, log_times,
                                   after_chunk=self._records_chunk)
        finally:   # what went to the MCAP writer (all, or up to a failed chunk)
            added = self._mcap.message_count - before
            self._lost_queued += channels.size - added
            if added:
                counts = np.bincount(channels[:added])
                for cid in np.flatnonzero(counts).tolist():
                    self._by_channel[cid].count += int(counts[cid])
                self.written += added
                lo, hi = int(log_times[:added].min()), int(log_times[:added].max())
                self._start_ns = lo if self._start_ns is None else min(self._start_ns, lo)
                self._end_ns = hi if self._end_ns is None else max(self._end_ns, hi)

    def _records_chunk(self) -> None:
        self._chunks_seen = self._mcap.chunk_count
        self._after_chunks()

    def _write_one(self, topic: str, data: bytes, log_time: int, publish_time: int,
                   sequence: int) -> None:
        info = self._topics[topic]
        with self._bytes_lock:
            self._queued_bytes -= len(data)
        try:
            self._mcap.add_message(info.channel_id, log_time, data, publish_time,
                                   sequence=sequence)
        except OSError:  # closing the full chunk failed: the message is in the open chunk
            self._count(info, log_time)
            raise
        self._count(info, log_time)
        if self._mcap.chunk_count != self._chunks_seen:  # add_message closed a full chunk
            self._chunks_seen = self._mcap.chunk_count
            self._after_chunks()

    def _count(self, info: _Topic, log_time: int) -> None:
        info.count += 1
        self.written += 1
        self._start_ns = log_time if self._start_ns is None else min(self._start_ns, log_time)
        self._end_ns = log_time if self._end_ns is None else max(self._end_ns, log_time)
