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
"""

from __future__ import annotations

import json
import os
import queue
import re
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

from tyre_ros.bag.errors import BagError
from tyre_ros.bag.mcap_write import COMPRESSION_NONE, COMPRESSION_ZSTD, McapWriter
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

    def close(self) -> None:
        os.close(self._fd)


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


class BagWriter:
    """Write a rosbag2 MCAP bag. Use as a context manager or call :meth:`close`.

    :param path: bag directory to create (must not exist or be empty)
    :param compression: ``'zstd'`` (chunk compression) or ``'none'``
    :param chunk_size: uncompressed bytes after which a chunk is written out
    :param flush_interval_s: a non-empty chunk is written out at least this often
    :param max_queue_bytes: messages waiting for the writer thread beyond this are dropped
    :param fsync: also fsync after each chunk (survives power loss, slower)
    :param custom_data: metadata.yaml custom_data
    """

    def __init__(self, path: str | os.PathLike[str], *, compression: str = 'zstd',
                 chunk_size: int = DEFAULT_CHUNK_SIZE,
                 flush_interval_s: float = DEFAULT_FLUSH_INTERVAL_S,
                 max_queue_bytes: int = DEFAULT_MAX_QUEUE_BYTES, fsync: bool = False,
                 custom_data: dict[str, str] | None = None) -> None:
        if compression not in COMPRESSIONS:
            raise BagError(f'compression must be one of {sorted(COMPRESSIONS)}, '
                           f'got {compression!r}', source=str(path))
        if chunk_size <= 0 or flush_interval_s <= 0 or max_queue_bytes <= 0:
            raise BagError('chunk_size, flush_interval_s and max_queue_bytes must be > 0',
                           source=str(path))
        self.path = Path(path)
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise BagError('bag directory already exists and is not empty',
                           source=str(self.path))
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            self.file_path = self.path / f'{self.path.name}_0.mcap'
            self._sink = _DirectSink(self.file_path)
        except OSError as exc:
            raise BagError(f'cannot create bag: {exc}', source=str(self.path)) from exc
        self.compression = compression
        self.custom_data = dict(custom_data or {})
        self._fsync = fsync
        self._flush_interval = flush_interval_s
        self._mcap = McapWriter(self._sink, chunk_size=chunk_size,
                                compression=COMPRESSIONS[compression])
        self._mcap.start(profile=MCAP_PROFILE, library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._lock = threading.Lock()        # the MCAP writer (file I/O happens under it)
        self._bytes_lock = threading.Lock()  # the queue size only: never held during I/O
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._queued_bytes = 0
        self._max_queue_bytes = max_queue_bytes
        self.dropped = 0  #: messages dropped because the queue was full
        self.written = 0  #: messages handed to the MCAP writer
        self._start_ns: int | None = None
        self._end_ns: int | None = None
        self._error: BaseException | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._run, name='tyre_ros-bag-writer', daemon=True)
        self._thread.start()

    # -- public API -------------------------------------------------------------------------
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
            schema_id = self._schemas.get(definition.msg_type)
            if schema_id is None:
                schema_id = self._mcap.register_schema(
                    definition.msg_type, definition.encoding, definition.text.encode())
                self._schemas[definition.msg_type] = schema_id
            channel_id = self._mcap.register_channel(
                name, SERIALIZATION_FORMAT, schema_id,
                {'offered_qos_profiles': qos_yaml_text(profiles),
                 'topic_type_hash': definition.type_hash})
            self._topics[name] = _Topic(name, definition.msg_type, profiles,
                                        definition.type_hash, channel_id)

    def write(self, topic: str, cdr_bytes: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> bool:
        """Enqueue one serialized message; False if it was dropped (queue full). Never blocks."""
        if self._error is not None:
            raise BagError(f'writer thread failed: {self._error}', source=str(self.file_path))
        self._check_open()
        if topic not in self._topics:
            raise BagError(f'unknown topic {topic!r}: call add_topic first',
                           source=str(self.file_path))
        size = len(cdr_bytes)
        if self._queued_bytes + size > self._max_queue_bytes:
            self.dropped += 1
            return False
        with self._bytes_lock:
            self._queued_bytes += size
        self._queue.put((topic, bytes(cdr_bytes), int(log_time_ns),
                         int(log_time_ns if publish_time_ns is None else publish_time_ns)))
        return True

    def flush(self, timeout_s: float = 10.0) -> None:
        """Block until everything enqueued so far is in the file (chunk closed)."""
        self._check_open()
        done = threading.Event()
        self._queue.put((_FLUSH, done))
        if not done.wait(timeout_s):
            raise BagError(f'flush did not finish within {timeout_s} s',
                           source=str(self.file_path))
        if self._error is not None:
            raise BagError(f'writer thread failed: {self._error}', source=str(self.file_path))

    def close(self) -> None:
        """Drain the queue, write the summary, the rosbag2 record and metadata.yaml."""
        if self._closed:
            return
        self._closed = True
        self._queue.put((_STOP, None))
        self._thread.join()
        try:
            meta = self.metadata()
            self._mcap.flush()
            self._mcap.add_metadata('rosbag2', {'serialized_metadata': dump_metadata_body(meta),
                                                'ROS_DISTRO': ROS_DISTRO})
            self._mcap.finish()
            if self._fsync:
                self._sink.fsync()
            self._sink.close()
            write_metadata(self.path, meta)
        except OSError as exc:
            raise BagError(f'cannot finish bag: {exc}', source=str(self.file_path)) from exc
        if self._error is not None:
            raise BagError(f'writer thread failed: {self._error}', source=str(self.file_path))

    def metadata(self) -> BagMetadata:
        """The metadata as it stands (what close() writes)."""
        start = self._start_ns or 0
        duration = (self._end_ns - start) if self._end_ns is not None else 0
        name = self.file_path.name
        topics = [TopicRecord(t.name, t.msg_type, t.count, SERIALIZATION_FORMAT, t.qos,
                              t.type_hash) for t in self._topics.values()]
        return BagMetadata(
            version=METADATA_VERSION, storage_identifier=STORAGE_IDENTIFIER,
            starting_time_ns=start, duration_ns=duration, message_count=self.written,
            topics=topics, relative_file_paths=[name],
            compression_format='', compression_mode='', ros_distro=ROS_DISTRO,
            custom_data=self.custom_data,
            files=[{'path': name, 'starting_time': {'nanoseconds_since_epoch': start},
                    'duration': {'nanoseconds': duration}, 'message_count': self.written}])

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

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
            try:
                if item is not None and item[0] is _STOP:
                    return
                if item is not None and item[0] is _FLUSH:
                    with self._lock:
                        self._mcap.flush()
                    pending = 0
                    last_flush = time.monotonic()
                    item[1].set()
                    continue
                if item is not None:
                    self._write_one(*item)
                    pending += 1
                if pending and time.monotonic() - last_flush >= self._flush_interval:
                    with self._lock:
                        self._mcap.flush()
                        if self._fsync:
                            self._sink.fsync()
                    pending = 0
                    last_flush = time.monotonic()
            except Exception as exc:  # noqa: BLE001 - reported to the caller by write/close
                self._error = exc
                if item is not None and item[0] is _FLUSH:
                    item[1].set()

    def _write_one(self, topic: str, data: bytes, log_time: int, publish_time: int) -> None:
        info = self._topics[topic]
        with self._bytes_lock:
            self._queued_bytes -= len(data)
        with self._lock:
            self._mcap.add_message(info.channel_id, log_time, data, publish_time,
                                   sequence=info.sequence)
        info.sequence += 1
        info.count += 1
        self.written += 1
        self._start_ns = log_time if self._start_ns is None else min(self._start_ns, log_time)
        self._end_ns = log_time if self._end_ns is None else max(self._end_ns, log_time)
