"""Writing a replay's outputs window by window (``tyre-ros replay`` streaming, issue 11).

:class:`WindowWriter` takes each window's model results per wheel and writes the messages
``fast_output.write_bag`` writes for the same replay — per topic the same messages (bytes,
log times, sequence numbers) in the same order, the patch decimation counted across windows,
the topics registered alike — but time-interleaved as a recorder writes them: a window's
messages sorted by (stamp, wheel order, kind: wrench, patch, patch_values).

Wrenches are never a bytes object each: a wheel's WrenchStamped records are fixed-size (one
frame id), so the window's MCAP Message records (head, CDR) are one numpy structured array,
handed to ``BagWriter.write_records``; the writer thread chunks, indexes, compresses and
writes them while the caller computes the next window (memory: the queue's bound; the
buffers come back to a pool once written). Patches (``PatchBatchEncoder.encode_packed``: one
buffer of payloads) and patch values get their record heads as one structured array; heads
and payloads are scattered into the window's buffer by numpy, one copy per payload length.
"""

from __future__ import annotations

import queue
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import numpy.typing as npt

from tyre_ros.bag import BagError, BagWriter
from tyre_ros.bag.cdr_write import (
    wrench_stamped_constants,
    wrench_stamped_fields,
    wrench_stamped_values,
)
from tyre_ros.bag.mcap_write import MESSAGE_HEAD_FIELDS, MESSAGE_HEAD_SIZE, OP_MESSAGE
from tyre_ros.core.conventions import Status
from tyre_ros.core.errors import TyreRosError
from tyre_ros.node.messages import PATCH_VALUES_TYPE
from tyre_ros.replay.engine import wrench_values
from tyre_ros.replay.fast_output import (
    PATCH_TYPE,
    WRENCH_TYPE,
    PatchBatchEncoder,
    _patch_forms,
    _void,
    _patch_values_encoder,
)

#: the writer's zstd level and chunk size (bench/bench_write.py: level 1 is ~1.5x faster than
#: 3 and as small on replay output; 4 MiB chunks compress ~20 % faster than 768 KiB)
ZSTD_LEVEL = 1
CHUNK_SIZE = 4 * 1024 * 1024
#: zstd worker threads (0: the bag writer's thread compresses)
THREADS = 0
#: bytes of records waiting for the writer thread before ``write`` waits (bounded memory)
MAX_QUEUE_BYTES = 64 * 1024 * 1024
_HEAD = np.dtype(MESSAGE_HEAD_FIELDS)
_U32 = 0xFFFF_FFFF
_NO_FLUSH_S = 1e9   # chunks close when full (and at close): the same file for the same input

#: one window of one wheel: stamps [ns], the model result, the loads, the wheel states
WheelWindow = tuple[npt.NDArray[np.int64], Any, npt.NDArray[np.float64],
                    Mapping[str, npt.NDArray[Any]] | None]


@dataclass
class _Wheel:
    name: str
    topics: tuple[str, str, str]            # wrench, patch, patch_values
    present: tuple[bool, bool, bool]
    dtype: np.dtype[Any]                    # a wrench's Message record
    template: npt.NDArray[Any]              # its constant fields
    encoder: PatchBatchEncoder
    patch_count: int = 0                    # valid samples so far (the decimation count)
    last_t: int | None = None               # stamp of the last valid sample
    seen: bool = False                      # had samples (write_bag: had results)
    counts: list[int] = field(default_factory=lambda: [0, 0, 0])


@dataclass
class _Source:
    """One topic's messages of one wheel in a window."""

    wheel: _Wheel
    kind: int                               # 0 wrench, 1 patch, 2 patch_values
    t: npt.NDArray[np.int64]
    records: Any = None                     # patches: (heads, payloads, payload lengths)
    sizes: npt.NDArray[np.int64] | None = None
    cols: Sequence[npt.NDArray[np.float64]] = ()   # wrenches: the six values


class WindowWriter:
    """Write a replay's wrench and patch topics window by window (see the module docstring).

    :param out: the bag directory to create
    :param namespace: the node's namespace (topics ``<namespace>/<wheel>/wrench`` ...)
    :param wheels: the wheels, in the node's order (the order at equal stamps)
    :param values: the node's parameter values of the run (``frame_id_template``,
        ``patch_decimation``, ``patch.strings``, ``patch.numeric``)
    :param model_kind: the model's kind (the patch's ``model`` value)
    :param patches: None = every ``patch_decimation``-th valid sample as the node, 0 = no
        patch topics, N = every N-th
    :param compression: ``'zstd'`` or ``'none'``
    :param compression_level: the zstd level
    :param compression_threads: zstd's worker threads (0: the bag writer's thread)
    :param chunk_size: uncompressed bytes of an MCAP chunk
    :param max_queue_bytes: records waiting for the writer thread beyond this make
        :meth:`write` wait (the memory bound)
    """

    def __init__(self, out: str | Path, namespace: str, wheels: Sequence[str],
                 values: Mapping[str, Any], model_kind: str, *, node_name: str = 'tyre_node',
                 patches: int | None = None, compression: str = 'zstd',
                 compression_level: int = ZSTD_LEVEL, compression_threads: int = THREADS,
                 chunk_size: int = CHUNK_SIZE, max_queue_bytes: int = MAX_QUEUE_BYTES) -> None:
        if patches is not None and patches < 0:
            raise TyreRosError(f'patches must be None or >= 0, got {patches}', key='patches')
        if len(set(wheels)) != len(wheels):
            raise TyreRosError(f'wheels must be distinct, got {list(wheels)}', key='wheels')
        self.model_kind = model_kind
        self._every = int(values['patch_decimation']) if patches is None else int(patches)
        strings, numeric = _patch_forms(values)
        self._strings = strings and patches != 0
        self._numeric = numeric and patches != 0
        self._writer = BagWriter(str(out), compression=compression,
                                 compression_level=compression_level,
                                 compression_threads=compression_threads, chunk_size=chunk_size,
                                 flush_interval_s=_NO_FLUSH_S, max_queue_bytes=max_queue_bytes)
        self._wheels: list[_Wheel] = []
        self._index: dict[str, int] = {}
        self._closed = False
        self._scratch = np.empty((0, 0), dtype=np.uint8)   # wheel records before the merge
        self._free: queue.SimpleQueue[npt.NDArray[np.uint8]] = queue.SimpleQueue()
        try:
            for wheel in wheels:
                self._index[wheel] = len(self._wheels)
                self._wheels.append(self._add_wheel(wheel, namespace, values, node_name))
        except BaseException:
            self._abandon()
            raise

    def _add_wheel(self, wheel: str, namespace: str, values: Mapping[str, Any],
                   node_name: str) -> _Wheel:
        topics = (f'{namespace}/{wheel}/wrench', f'{namespace}/{wheel}/patch',
                  f'{namespace}/{wheel}/patch_values')
        present = (True, self._strings, self._numeric)
        for topic, kind, there in zip(topics, (WRENCH_TYPE, PATCH_TYPE, PATCH_VALUES_TYPE),
                                      present, strict=True):
            if there:
                self._writer.add_topic(topic, kind)
        frame = str(values['frame_id_template']).format(wheel=wheel)
        dtype = np.dtype([*MESSAGE_HEAD_FIELDS, *wrench_stamped_fields(frame)])
        template = np.zeros(1, dtype=dtype)
        template['op'] = OP_MESSAGE
        template['record_len'] = dtype.itemsize - 9
        template['channel'] = self._writer.claim_sequences(topics[0], 0)[0]
        wrench_stamped_constants(template, frame)
        return _Wheel(wheel, topics, present, dtype, template,
                      PatchBatchEncoder(f'{node_name}: {wheel} patch', wheel, frame))

    # -- public API -------------------------------------------------------------------------
    @property
    def bag(self) -> BagWriter:
        """The bag writer (its ``error``, ``lost``, ``path``)."""
        return self._writer

    def write(self, window: Mapping[str, WheelWindow]) -> None:
        """Write one window: per wheel (stamps, model result, loads, wheel states or None),
        the next samples of that wheel (each wheel's valid samples in stamp order across
        windows; a wheel may be missing from a window)."""
        if self._closed:
            raise TyreRosError('the window writer is closed')
        unknown = [w for w in window if w not in self._index]
        if unknown:
            raise TyreRosError(f'window has wheel {unknown[0]!r}; the writer writes '
                               f'{[w.name for w in self._wheels]}', key='wheels')
        valid = [(wheel, self._valid(wheel, *window[wheel.name][:2]))
                 for wheel in self._wheels if wheel.name in window]   # all checked first
        sources: list[_Source] = []
        for wheel, (ok, t) in valid:
            if ok is not None:
                _, result, fz, states = window[wheel.name]
                sources += self._wheel_sources(wheel, ok, t, result, fz, states)
        if not sources:
            return
        records, sizes, buffer = self._merge(sources)
        done = None if buffer is None else (lambda: self._free.put(buffer))
        self._writer.write_records(records, sizes, done)   # False after a failure: close raises

    def close(self) -> dict[str, int]:
        """Finish the bag (waits for the writer thread); messages per topic, as
        ``fast_output.write_bag`` counts them. ``BagError`` if the recording failed."""
        if not self._closed:
            self._closed = True
            self._writer.close()
        counts: dict[str, int] = {}
        for wheel in self._wheels:
            if wheel.seen:
                for k in range(3):
                    if wheel.present[k] and (wheel.counts[k] or k == 0):
                        counts[wheel.topics[k]] = wheel.counts[k]
        return counts

    def __enter__(self) -> WindowWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            self.close()
        else:
            self._abandon()

    # -- internals --------------------------------------------------------------------------
    def _abandon(self) -> None:
        """Close after an error of the caller's (the bag is finished with what it got)."""
        self._closed = True
        try:
            self._writer.close()
        except BagError:
            pass

    @staticmethod
    def _valid(wheel: _Wheel, t_ns: Any, result: Any
               ) -> tuple[npt.NDArray[np.bool_] | None, npt.NDArray[np.int64]]:
        """(valid mask or None without samples, valid stamps), checked for stamp order."""
        stamps = np.asarray(t_ns, dtype=np.int64)
        if not stamps.size:
            return None, stamps
        ok = np.asarray(result.status) == Status.OK
        if ok.shape != stamps.shape:
            raise TyreRosError(f'{stamps.size} stamps but {ok.size} results', key=wheel.name)
        t = stamps[ok]
        if t.size > 1 and bool(np.any(t[1:] < t[:-1])):
            j = int(np.flatnonzero(t[1:] < t[:-1])[0])
            raise TyreRosError(f'valid samples must come in stamp order; {int(t[j + 1])} ns '
                               f'follows {int(t[j])} ns', key=wheel.name)
        if t.size and wheel.last_t is not None and int(t[0]) < wheel.last_t:
            raise TyreRosError(f'window starts at {int(t[0])} ns, before the last sample '
                               f'of the previous one ({wheel.last_t} ns)', key=wheel.name)
        return ok, t

    def _wheel_sources(self, wheel: _Wheel, ok: npt.NDArray[np.bool_],
                       t: npt.NDArray[np.int64], result: Any, fz: Any,
                       states: Mapping[str, Any] | None) -> list[_Source]:
        wheel.seen = True
        if not t.size:
            return []
        wheel.last_t = int(t[-1])
        out = [_Source(wheel, 0, t, cols=wrench_values(result, np.asarray(fz), ok))]
        if self._every and (self._strings or self._numeric):
            first = -(wheel.patch_count + 1) % self._every   # count % every == 0
            chosen = np.arange(first, t.size, self._every)
            if chosen.size:
                rows = np.flatnonzero(ok)[chosen]
                patch = {name: np.asarray(v)[rows] for name, v in
                         {**(states or {}), **result.patch_columns()}.items()}
                tp = t[chosen]
                at = np.arange(chosen.size)
                if self._strings:
                    packed = wheel.encoder.encode_packed(tp, patch, at, self.model_kind)
                    out.append(self._bytes_source(1, wheel, tp, packed))
                if self._numeric:
                    datas = _patch_values_encoder(tp, patch, at)(at)
                    out.append(self._bytes_source(2, wheel, tp, datas))
        wheel.patch_count += t.size
        return out

    def _fill_wrenches(self, out: npt.NDArray[Any], source: _Source) -> None:
        """The wrench records of ``source`` into ``out``, whose constant fields are set."""
        wheel, t = source.wheel, source.t
        _, first = self._writer.claim_sequences(wheel.topics[0], t.size)
        wheel.counts[0] += t.size
        out['sequence'] = (np.arange(first, first + t.size, dtype=np.int64) & _U32)
        out['log_time'] = t
        out['publish_time'] = t
        wrench_stamped_values(out, t, source.cols)

    def _wrench_records(self, source: _Source) -> npt.NDArray[Any]:
        wheel = source.wheel
        out = np.empty(source.t.size, dtype=wheel.dtype)
        out.view(np.uint8).reshape(out.size, -1)[:] = wheel.template.view(np.uint8)
        self._fill_wrenches(out, source)
        return out

    def _bytes_source(self, kind: int, wheel: _Wheel, t: npt.NDArray[np.int64],
                      datas: list[bytes] | tuple[npt.NDArray[np.uint8], npt.NDArray[np.int64]]
                      ) -> _Source:
        """Message records around per-message payloads (patches): a list of bytes, or
        ``encode_packed``'s (buffer, lengths). The heads are one structured array; the merge
        lays heads and payloads out in numpy."""
        if isinstance(datas, tuple):
            payload, lengths = datas
        else:
            payload = np.frombuffer(b''.join(datas), dtype=np.uint8)
            lengths = np.fromiter(map(len, datas), dtype=np.int64, count=len(datas))
        n = lengths.size
        cid, first = self._writer.claim_sequences(wheel.topics[kind], n)
        wheel.counts[kind] += n
        head = np.empty(n, dtype=_HEAD)
        head['op'] = OP_MESSAGE
        head['record_len'] = MESSAGE_HEAD_SIZE - 9 + lengths
        head['channel'] = cid
        head['sequence'] = np.arange(first, first + n, dtype=np.int64) & _U32
        head['log_time'] = t
        head['publish_time'] = t
        return _Source(wheel, kind, t, (head, payload, lengths), MESSAGE_HEAD_SIZE + lengths)

    def _merge(self, sources: list[_Source]
               ) -> tuple[Any, npt.NDArray[np.int64], npt.NDArray[np.uint8] | None]:
        """The window's records sorted by (stamp, wheel, kind, sample), their sizes, and the
        pooled buffer they are in (or None)."""
        if all(s.kind == 0 for s in sources) and len(
                {s.wheel.dtype.itemsize for s in sources}) == 1:
            return self._merge_wrenches(sources)
        sizes = np.concatenate([self._sizes_of(s) for s in sources])
        order = np.argsort(np.concatenate([s.t for s in sources]), kind='stable')
        out_sizes = sizes[order]
        total = int(out_sizes.sum())
        where = np.empty_like(out_sizes)               # each record's start in the output
        where[order] = np.cumsum(out_sizes) - out_sizes
        buffer = self._buffer(total)
        at = 0
        for source in sources:
            dst = where[at:at + source.t.size]
            at += source.t.size
            if source.kind == 0:
                records = self._wrench_records(source)
                size = records.itemsize
                _void(buffer, size, total - size + 1)[dst] = records.view((np.void, size))
                continue
            head, payload, lengths = source.records
            _void(buffer, MESSAGE_HEAD_SIZE, total - MESSAGE_HEAD_SIZE + 1)[dst] = \
                head.view((np.void, MESSAGE_HEAD_SIZE))
            starts = np.cumsum(lengths) - lengths
            body = dst + MESSAGE_HEAD_SIZE
            for length in np.unique(lengths).tolist():  # payloads: one copy a length
                if not length:
                    continue
                sel = np.flatnonzero(lengths == length)
                _void(buffer, length, total - length + 1)[body[sel]] = \
                    _void(payload, length, payload.size - length + 1)[starts[sel]]
        return buffer[:total], out_sizes, buffer

    def _merge_wrenches(self, sources: list[_Source]
                        ) -> tuple[Any, npt.NDArray[np.int64], npt.NDArray[np.uint8]]:
        """Wrenches only, one record size: no bytes object per message, no per-message step
        in Python; the records in a buffer of the pool."""
        size = sources[0].wheel.dtype.itemsize
        n = sources[0].t.size
        total = sum(s.t.size for s in sources)
        sizes = np.full(total, size, dtype=np.int64)
        buffer = self._buffer(total * size)
        if all(s.t.size == n for s in sources) and all(
                np.array_equal(s.t, sources[0].t) for s in sources[1:]):
            # the same stamps on every wheel (one tick each): tick after tick, wheel after
            # wheel, built in place
            raw = buffer[:total * size].reshape(n, len(sources), size)
            raw[:] = np.stack([s.wheel.template.view(np.uint8) for s in sources])
            for j, source in enumerate(sources):
                self._fill_wrenches(raw[:, j].view(source.wheel.dtype)[:, 0], source)
            return raw, sizes, buffer
        # wheel after wheel into a scratch buffer, then one row take into the pool's buffer
        if self._scratch.shape[0] < total or self._scratch.shape[1] != size:
            self._scratch = np.empty((total, size), dtype=np.uint8)
        at = 0
        for source in sources:
            rows = self._scratch[at:at + source.t.size]
            rows[:] = source.wheel.template.view(np.uint8)
            self._fill_wrenches(rows.view(source.wheel.dtype)[:, 0], source)
            at += source.t.size
        order = np.argsort(np.concatenate([s.t for s in sources]), kind='stable')
        out = buffer[:total * size].reshape(total, size)
        np.take(self._scratch[:total], order, axis=0, out=out)
        return out, sizes, buffer

    def _buffer(self, nbytes: int) -> npt.NDArray[np.uint8]:
        """A buffer of at least ``nbytes`` from the pool (those the writer thread is done
        with: touching fresh memory costs more than filling it), or a new one."""
        while True:
            try:
                buffer = self._free.get_nowait()
            except queue.Empty:
                return np.empty(nbytes, dtype=np.uint8)
            if buffer.size >= nbytes:
                return buffer

    def _sizes_of(self, source: _Source) -> npt.NDArray[np.int64]:
        """A source's record sizes."""
        if source.kind == 0:
            return np.full(source.t.size, source.wheel.dtype.itemsize, dtype=np.int64)
        assert source.sizes is not None
        return source.sizes
