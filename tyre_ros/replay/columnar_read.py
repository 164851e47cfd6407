"""Reading a recording's input series chunk by chunk with numpy (``inputs.collect``'s fast
path), as a stream of windows: :func:`iter_event_windows` yields the events of a bag in bag
order, a window of at least ``min_events`` events at a time, holding only the chunks that
may still hold earlier messages; ``collect_columnar`` is their concatenation.

Fixed-layout fields (``std_msgs/Float64`` and ``--map`` fields at a fixed offset) are read
from whole decompressed MCAP chunks instead of message by message:

* a chunk of messages of one record size (the common case: fixed-size messages, after any
  Schema/Channel records) is viewed as a strided array of records (zero copy): channel,
  log time, encapsulation and the field are strided views of the chunk's bytes;
* any other chunk is read at the offsets of its Message Index records (fields gathered by
  residue views: ``np.frombuffer(buf, dtype, offset=r)`` for each alignment residue ``r``).

Same result as ``collect``: the same events in the same order (the reader's log-time order,
file order on ties, files merged by time), the same values, the same skips. Whatever this
path does not handle exactly goes back to the per-message reader:

* a chunk without message indexes (and not of one record size), whose indexes do not tile
  its records, with a message of an unknown channel, or that does not parse (corrupt:
  ``reader._load_chunk`` reads it and reports the skip exactly as the per-message path
  does) is read by ``_load_chunk``;
* the whole bag (:class:`NotColumnar` from :func:`iter_event_windows`): before the first
  window .db3 files, wanted messages outside chunks, a field that is not at a fixed offset;
  mid-stream a chunk whose messages start before its recorded start time (the reader's lazy
  merge might then order them otherwise), or messages too short for the field or of an
  unknown encapsulation (the per-message path raises its error, with its numbering).

The bag order of a message is its position among the wanted messages (inputs and
``others``) in the order above, as ``collect`` numbers them. Chunks are read in (start
time, file, offset) order; a message read is numbered once its log time is below the
smallest start time of the chunks not read yet (over every file; equal times wait: a later
chunk may hold the same time). So the reader holds the chunks that overlap the read front
in time, less than a window of numbered events, and the chunks a thread has read and
decompressed ahead (``prefetch``): nothing that grows with the bag's length.
"""

from __future__ import annotations

import math
import os
import struct
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from tyre_ros.bag import Bag
from tyre_ros.bag import reader as rd
from tyre_ros.bag.cdr import BIG_ENDIAN_KINDS, ENCAPSULATION_HEADER_SIZE, LITTLE_ENDIAN_KINDS
from tyre_ros.bag.cdr import PRIMITIVES
from tyre_ros.bag.errors import BagError

IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]
KeyArray = npt.NDArray[np.int32]
FieldLayout = tuple[tuple[int, str], ...]   #: a field's (offset, primitive) leaves
OtherMessage = tuple[int, int, bytes]       #: (bag order, log time, CDR)

DEFAULT_MIN_EVENTS = 1 << 18
PREFETCH_CHUNKS = 16            #: at most this many chunks read ahead
PREFETCH_BYTES = 16 << 20       #: nor more than this many (compressed) bytes, beyond one
_DATA = rd.RECORD_PREFIX + rd.MESSAGE_HEADER      # a message's data, from its record start
_U1 = np.dtype('u1')
_U2 = np.dtype('<u2')
_U8 = np.dtype('<u8')
_LITTLE = np.zeros(256, dtype=bool)
_LITTLE[list(LITTLE_ENDIAN_KINDS)] = True
_BIG = np.zeros(256, dtype=bool)
_BIG[list(BIG_ENDIAN_KINDS)] = True
_UNKNOWN_CHANNEL = -2       # in a file's channel table: no Channel record (-1: not wanted)


class NotColumnar(Exception):
    """This bag (from :func:`iter_event_windows`) or chunk (inside) needs the per-message
    path."""


@dataclass(frozen=True)
class EventWindow:
    """The events of a stretch of the bag, in bag order: as ``inputs.Events``' fields (the
    rows sorted by bag order, then key), ``others`` every wanted topic's messages in it."""

    order: IntArray                 #: bag order (a running count over inputs and ``others``)
    t_ns: IntArray                  #: log time
    key: KeyArray                   #: index into the layout's keys (``inputs.split_sources``)
    value: FloatArray
    others: dict[str, list[OtherMessage]]   #: topic -> (order, log time, CDR)


# -- what to read ---------------------------------------------------------------------------
@dataclass
class _Group:
    """The events of slot ``slot`` (a topic's ``slot``-th key) of the topics whose slot has
    this field layout."""

    slot: int
    layout: FieldLayout
    member: npt.NDArray[np.bool_]   #: per topic id
    key: KeyArray                   #: per topic id
    scale: FloatArray               #: per topic id (1.0: not multiplied)
    scaled: bool
    all_series: bool                #: every series topic is a member


@dataclass
class _Plan:
    names: list[str]                #: topic id -> topic name; series first, then others
    n_series: int
    groups: list[_Group]
    others: list[str]               #: the caller's ``others`` (each gets a list)


def _plan(bag: Bag, layout: Any, others: Sequence[str]) -> tuple[_Plan, tuple[Any, ...],
                                                                  tuple[Any, ...]]:
    """The plan, the keys and the constants; NotColumnar when the bag or layout needs the
    per-message path."""
    from tyre_ros.bag.cdr import FieldExtractor
    from tyre_ros.replay.inputs import extractor, split_sources
    if any(not hasattr(fh, 'seek') for _, fh in bag._mcaps):
        raise NotColumnar('.db3 file')
    by_topic, keys, constants, sources = split_sources(layout)
    series: list[tuple[str, list[tuple[int, FieldLayout, float]]]] = []
    for topic, indices in by_topic.items():
        if topic not in bag.topics:
            continue                  # no message of it (the per-message path reads none)
        slots = []
        for index in indices:
            try:
                ex = extractor(bag, sources[index])
            except BagError:
                raise NotColumnar('no extractor') from None
            if not isinstance(ex, FieldExtractor) or ex.fixed_offsets is None:
                raise NotColumnar('a field not at a fixed offset')
            slots.append((index, tuple(ex.fixed_offsets), sources[index].scale))
        series.append((topic, slots))
    wanted_others = list(dict.fromkeys(t for t in others if t in bag.topics
                                       and t not in by_topic))
    names = [t for t, _ in series] + wanted_others
    n = len(names)
    groups: dict[tuple[int, FieldLayout], _Group] = {}
    for tid, (_, slots) in enumerate(series):
        for slot, (index, lay, scale) in enumerate(slots):
            g = groups.get((slot, lay))
            if g is None:
                g = groups[(slot, lay)] = _Group(slot, lay, np.zeros(n, dtype=bool),
                                                 np.zeros(n, dtype=np.int32),
                                                 np.ones(n), False, False)
            g.member[tid] = True
            g.key[tid] = index
            g.scale[tid] = scale
            g.scaled = g.scaled or scale != 1.0
    for g in groups.values():
        g.all_series = bool(g.member[:len(series)].all())
    wanted = set(names)
    for mf, _ in bag._mcaps:
        if any(item[2] in mf.channels and mf.channels[item[2]][0] in wanted
               for item in mf.loose):
            raise NotColumnar('messages outside chunks')
    return (_Plan(names, len(series), list(groups.values()), list(dict.fromkeys(others))),
            tuple(keys), tuple(constants))


# -- one chunk's messages -------------------------------------------------------------------
def _gather(buf: bytes, at: IntArray, dtype: np.dtype[Any]) -> npt.NDArray[Any]:
    """The ``dtype`` values at byte offsets ``at`` of ``buf`` (each fits), by one strided
    view of ``buf`` per alignment residue."""
    size = dtype.itemsize
    if size == 1:
        return np.frombuffer(buf, dtype=dtype)[at]
    residue = at % size
    counts = np.bincount(residue, minlength=size)
    out = np.empty(at.size, dtype=dtype)
    for r in np.flatnonzero(counts).tolist():
        view = np.frombuffer(buf, dtype=dtype, count=(len(buf) - r) // size, offset=r)
        if counts[r] == at.size:
            return view[(at - r) // size]
        sel = residue == r
        out[sel] = view[(at[sel] - r) // size]
    return out


class _Messages:
    """The wanted messages of one chunk, in record order: log time, topic id, and their
    fields at data-relative offsets."""

    t: IntArray
    tid: npt.NDArray[np.int32]
    t_sorted: bool                  #: ``t`` is non-decreasing
    t_min: int                      #: the least of ``t`` (0 when empty)

    def _times(self) -> None:
        t = self.t
        self.t_sorted = t.size < 2 or bool((t[1:] >= t[:-1]).all())
        self.t_min = 0 if not t.size else int(t[0]) if self.t_sorted else int(t.min())

    def field(self, offset: int, dtype: np.dtype[Any], sel: IntArray | None
              ) -> npt.NDArray[Any]:
        """The ``dtype`` value at ``offset`` of each message's data (``sel``: of those)."""
        raise NotImplementedError

    def short(self, need: int, sel: IntArray | None) -> bool:
        """Some message (of ``sel``) has less than ``need`` bytes of data."""
        raise NotImplementedError

    def data(self, i: int) -> bytes:
        raise NotImplementedError


class _Strided(_Messages):
    """A chunk of messages of one record size: strided views of its records."""

    def __init__(self, records: bytes, first: int, size: int, count: int,
                 keep: IntArray | None, t: IntArray, tid: npt.NDArray[np.int32]) -> None:
        self.records, self.first, self.size, self.count = records, first, size, count
        self.keep, self.t, self.tid = keep, t, tid
        self._times()

    def field(self, offset: int, dtype: np.dtype[Any], sel: IntArray | None
              ) -> npt.NDArray[Any]:
        view: npt.NDArray[Any] = np.ndarray((self.count,), dtype=dtype, buffer=self.records,
                                            offset=self.first + _DATA + offset,
                                            strides=(self.size,))
        idx = self.keep if sel is None else sel if self.keep is None else self.keep[sel]
        return view if idx is None else view[idx]

    def short(self, need: int, sel: IntArray | None) -> bool:
        return self.size - _DATA < need and bool(self.t.size) and (sel is None or bool(sel.size))

    def data(self, i: int) -> bytes:
        at = self.first + _DATA + self.size * (i if self.keep is None else int(self.keep[i]))
        return self.records[at:at + self.size - _DATA]


class _Listed(_Messages):
    """Messages at listed data offsets of a buffer."""

    def __init__(self, buf: bytes, t: IntArray, tid: npt.NDArray[np.int32], start: IntArray,
                 length: IntArray) -> None:
        self.buf, self.t, self.tid, self.start, self.length = buf, t, tid, start, length
        self._times()

    def field(self, offset: int, dtype: np.dtype[Any], sel: IntArray | None
              ) -> npt.NDArray[Any]:
        at = self.start if sel is None else self.start[sel]
        return _gather(self.buf, at + offset, dtype)

    def short(self, need: int, sel: IntArray | None) -> bool:
        lengths = self.length if sel is None else self.length[sel]
        return bool((lengths < need).any())

    def data(self, i: int) -> bytes:
        s = int(self.start[i])
        return self.buf[s:s + int(self.length[i])]


def _index_offsets(mf: Any, fh: Any, chunk: Any) -> IntArray:
    """Offsets (in the decompressed records) of every message the chunk's Message Index
    records list."""
    if not chunk.index_offsets:
        raise NotColumnar('no message index')
    parts = []
    for cid, offset in chunk.index_offsets.items():
        try:
            prefix = rd._read_at(fh, mf.size, offset, rd.RECORD_PREFIX + 6)
        except BagError:
            raise NotColumnar('unreadable message index') from None
        length = rd._U64.unpack(prefix[1:9])[0]
        if prefix[0] != rd.OP_MESSAGE_INDEX or rd._U16.unpack(prefix[9:11])[0] != cid \
                or length < 6 or offset + rd.RECORD_PREFIX + length > mf.size:
            raise NotColumnar('not a message index')
        size = rd._U32.unpack(prefix[11:15])[0]
        if size % 16 or 6 + size > length:
            raise NotColumnar('message index length')
        try:
            body = rd._read_at(fh, mf.size, offset + rd.RECORD_PREFIX + 6, size)
        except BagError:
            raise NotColumnar('unreadable message index') from None
        parts.append(np.frombuffer(body, dtype='<u8').reshape(-1, 2)[:, 1])
    offsets = np.concatenate(parts) if parts else np.zeros(0, dtype=np.uint64)
    if offsets.size and int(offsets.max()) >= 1 << 62:
        raise NotColumnar('offset out of range')
    return np.sort(offsets.astype(np.int64), kind='stable')    # merges the sorted runs


def _pread(fd: int, size: int, offset: int, length: int) -> bytes | None:
    """``rd._read_at`` by ``os.pread`` (no shared file position: safe beside the reader's
    own reads); None where it would raise."""
    if offset < 0 or length < 0 or offset + length > size:
        return None
    parts = []
    got = 0
    while got < length:
        part = os.pread(fd, length - got, offset + got)
        if not part:
            return None
        parts.append(part)
        got += len(part)
    return parts[0] if len(parts) == 1 else b''.join(parts)


def _fetch(fd: int, size: int, path: Any, chunk: Any) -> bytes | None:
    """The chunk's decompressed records, checked as ``_load_chunk`` checks them; None when
    they do not pass (``_load_chunk`` then reads the chunk and reports it). Touches nothing
    shared: runs in the prefetch thread."""
    try:
        raw = _pread(fd, size, chunk.offset, chunk.length)
        if raw is None or raw[0] != rd.OP_CHUNK \
                or rd.RECORD_PREFIX + rd._U64.unpack(raw[1:9])[0] != chunk.length:
            return None
        where = f'{path}: chunk at offset {chunk.offset}'
        return rd._parse_chunk(memoryview(raw)[rd.RECORD_PREFIX:], where).records
    except (BagError, struct.error, OSError):
        return None


def _wanted(table: npt.NDArray[np.int32], tid_all: npt.NDArray[np.int32]
            ) -> IntArray | None:
    """The messages of wanted topics (None: all); NotColumnar for an unknown channel."""
    if not tid_all.size:
        return None
    low = int(tid_all.min())
    if low >= 0:
        return None
    if low == _UNKNOWN_CHANNEL:
        raise NotColumnar('orphans')
    return np.flatnonzero(tid_all >= 0)


def _strided(records: bytes, table: npt.NDArray[np.int32]) -> _Strided | None:
    """The chunk as records of one size after its leading non-message records; None when
    it is not."""
    size = len(records)
    pos = 0
    while pos + rd.RECORD_PREFIX <= size and records[pos] != rd.OP_MESSAGE:
        pos += rd.RECORD_PREFIX + rd._U64.unpack_from(records, pos + 1)[0]
    if pos == size:
        return _Strided(records, 0, _DATA, 0, None, np.zeros(0, dtype=np.int64),
                        np.zeros(0, dtype=np.int32))
    if pos + rd.RECORD_PREFIX > size:
        return None
    length = rd._U64.unpack_from(records, pos + 1)[0]
    record = rd.RECORD_PREFIX + length
    if length < rd.MESSAGE_HEADER or (size - pos) % record:
        return None
    count = (size - pos) // record

    def column(offset: int, dtype: np.dtype[Any]) -> npt.NDArray[Any]:
        return np.ndarray((count,), dtype=dtype, buffer=records, offset=pos + offset,
                          strides=(record,))

    if not bool((column(0, _U1) == rd.OP_MESSAGE).all()) \
            or not bool((column(1, _U8) == length).all()):
        return None
    tid_all = table[column(rd.RECORD_PREFIX, _U2)]
    keep = _wanted(table, tid_all)
    stamps = column(rd.RECORD_PREFIX + 6, _U8)
    if keep is not None and int(stamps.max()) > rd.MAX_TIME_NS:
        raise NotColumnar('log time beyond int64')
    msgs = _Strided(records, pos, record, count, keep,
                    (stamps if keep is None else stamps[keep]).astype(np.int64),
                    tid_all if keep is None else tid_all[keep])
    if msgs.t_min < 0:           # all wanted: a log time beyond int64 wraps to below 0
        raise NotColumnar('log time beyond int64')
    return msgs


def _listed(mf: Any, fh: Any, chunk: Any, records: bytes, table: npt.NDArray[np.int32]
            ) -> _Listed:
    """The chunk's messages at the offsets of its message indexes (checked to tile the
    records as ``_load_chunk`` reads them)."""
    where = f'{mf.path}: chunk at offset {chunk.offset}'
    offsets = _index_offsets(mf, fh, chunk)
    size = len(records)
    if offsets.size:
        if int(offsets[-1]) + _DATA > size or bool((np.diff(offsets) <= 0).any()):
            raise NotColumnar('offsets')
        if bool((_gather(records, offsets, _U1) != rd.OP_MESSAGE).any()):
            raise NotColumnar('not a message')
        lengths = _gather(records, offsets + 1, _U8)
        if bool((lengths < rd.MESSAGE_HEADER).any()) or bool((lengths > size).any()):
            raise NotColumnar('length')
        ends = offsets + rd.RECORD_PREFIX + lengths.astype(np.int64)
    else:
        ends = offsets
    # the gaps between indexed messages: records other than messages only, ending on the end
    starts_gap = np.concatenate(([0], ends))
    ends_gap = np.concatenate((offsets, [size]))
    if bool((ends_gap < starts_gap).any()):
        raise NotColumnar('overlap')
    for lo, hi in zip(starts_gap[ends_gap > starts_gap].tolist(),
                      ends_gap[ends_gap > starts_gap].tolist(), strict=True):
        try:
            for opcode, _, _ in rd._iter_records(memoryview(records)[lo:hi], where):
                if opcode == rd.OP_MESSAGE:
                    raise NotColumnar('message not indexed')
        except BagError:
            raise NotColumnar('gap') from None
    body = offsets + rd.RECORD_PREFIX
    tid_all = table[_gather(records, body, _U2)]
    stamps = _gather(records, body + 6, _U8)
    if stamps.size and int(stamps.max()) > rd.MAX_TIME_NS:
        raise NotColumnar('log time beyond int64')
    keep = _wanted(table, tid_all)
    start = body + rd.MESSAGE_HEADER
    length = ends - start
    if keep is not None:
        stamps, tid_all, start, length = stamps[keep], tid_all[keep], start[keep], length[keep]
    return _Listed(records, stamps.astype(np.int64), tid_all, start, length)


def _slow(mf: Any, fh: Any, chunk: Any, table: npt.NDArray[np.int32]) -> _Listed | None:
    """The chunk read by the per-message reader (which reports it when unreadable)."""
    messages = rd._load_chunk(mf, fh, chunk)
    if messages is None:
        return None
    cid = np.fromiter((m[1] for m in messages), dtype=np.int64, count=len(messages))
    keep = np.flatnonzero(table[cid] >= 0) if cid.size else cid
    datas = [messages[i][3] for i in keep.tolist()]
    lengths = np.fromiter((len(d) for d in datas), dtype=np.int64, count=len(datas))
    starts = np.zeros(len(datas), dtype=np.int64)
    if len(datas) > 1:
        np.cumsum(lengths[:-1], out=starts[1:])
    t = np.fromiter((messages[i][0] for i in keep.tolist()), dtype=np.int64, count=keep.size)
    return _Listed(b''.join(datas), t, table[cid[keep]], starts, lengths)


def _read_chunk(mf: Any, fh: Any, chunk: Any, table: npt.NDArray[np.int32],
                records: bytes | None) -> _Messages | None:
    """The chunk's wanted messages from its ``records`` (None: they did not pass), or None
    when it is unreadable (reported by ``_load_chunk``)."""
    if records is not None:
        try:
            return _strided(records, table) or _listed(mf, fh, chunk, records, table)
        except NotColumnar:
            pass
    return _slow(mf, fh, chunk, table)


# -- events of one chunk --------------------------------------------------------------------
def _values(msgs: _Messages, sel: IntArray | None, layout: FieldLayout) -> FloatArray:
    """``FieldExtractor._gather`` on the messages ``sel`` (NotColumnar where it would
    raise)."""
    last_offset, last_type = layout[-1]
    if msgs.short(ENCAPSULATION_HEADER_SIZE + last_offset + PRIMITIVES[last_type][0], sel):
        raise NotColumnar('short message')
    kinds = msgs.field(1, _U1, sel)
    big: npt.NDArray[np.bool_] | None = None
    little = _LITTLE[kinds]
    if not bool(little.all()):
        big = _BIG[kinds]
        if not bool((little | big).all()):
            raise NotColumnar('encapsulation')
    values = []
    for offset, prim in layout:
        code = PRIMITIVES[prim][1]
        dtype = np.dtype(code if code != '?' else 'u1').newbyteorder('<')
        raw = msgs.field(ENCAPSULATION_HEADER_SIZE + offset, dtype, sel)
        out = raw.astype(np.float64)
        if big is not None:
            out[big] = raw[big].byteswap()
        values.append(out)
    if len(values) == 2:
        return values[0] + values[1] * 1e-9   # type: ignore[no-any-return]
    return values[0]


@dataclass
class _Piece:
    """One chunk's wanted messages, sorted by (log time, order in the file), and their
    events (rows) and other topics' messages, sorted by message."""

    file: int
    t: IntArray
    o0: int                              #: order in the file of the chunk's first message
    perm: IntArray | None                #: message -> record index (None: the same)
    row_msg: IntArray | None             #: per row: its message (None: row i = message i)
    key: KeyArray
    value: FloatArray
    other_msg: list[int]
    other_tid: list[int]
    other_data: list[bytes]
    pos: int = 0                         #: messages released
    row_pos: int = 0
    other_pos: int = 0
    n: int = field(init=False)

    def __post_init__(self) -> None:
        self.n = int(self.t.size)

    def o(self, lo: int, hi: int) -> IntArray:
        if self.perm is None:
            return np.arange(self.o0 + lo, self.o0 + hi, dtype=np.int64)
        return self.perm[lo:hi] + self.o0

    def sort_key(self, i: int) -> tuple[int, int, int]:
        """Message ``i``'s place in the bag: (log time, file, order in the file)."""
        return (int(self.t[i]), self.file,
                self.o0 + (i if self.perm is None else int(self.perm[i])))


def _piece(msgs: _Messages, plan: _Plan, file: int, o0: int, start: int) -> _Piece:
    """The piece of a chunk's (>= 1) wanted messages (``o0``: the first one's order in the
    file; ``start``: the chunk's recorded start time)."""
    t, tid = msgs.t, msgs.tid
    n = int(t.size)
    if msgs.t_min < start:
        raise NotColumnar('a chunk with messages before its start time')
    any_other = len(plan.names) > plan.n_series and int(tid.max()) >= plan.n_series
    rows: list[tuple[IntArray | None, KeyArray, FloatArray]] = []
    for g in plan.groups:
        sel: IntArray | None = None
        if not (g.all_series and not any_other):
            member = g.member[tid]
            if not bool(member.all()):
                sel = np.flatnonzero(member)
                if not sel.size:
                    continue
        mine = tid if sel is None else tid[sel]
        values = _values(msgs, sel, g.layout)
        if g.scaled:
            scale = g.scale[mine]
            scaled = scale != 1.0
            if bool(scaled.any()):
                values[scaled] *= scale[scaled]
        rows.append((sel, g.key[mine], values))
    row_msg: IntArray | None
    if len(rows) == 1:
        row_msg, key, value = rows[0]
    elif not rows:
        row_msg, key, value = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int32),
                               np.zeros(0))
    else:
        row_msg = np.concatenate([np.arange(n) if s is None else s for s, _, _ in rows])
        key = np.concatenate([k for _, k, _ in rows])
        value = np.concatenate([v for _, _, v in rows])
        idx = np.lexsort((key, row_msg))
        row_msg, key, value = row_msg[idx], key[idx], value[idx]
    other_msg: list[int] = []
    other_tid: list[int] = []
    if any_other:
        other_msg = np.flatnonzero(tid >= plan.n_series).tolist()
        other_tid = tid[other_msg].tolist()
    other_data = [msgs.data(i) for i in other_msg]
    perm = None
    if not msgs.t_sorted:                                  # not in log-time order: sort
        perm = np.argsort(t, kind='stable')
        rank = np.empty(n, dtype=np.int64)
        rank[perm] = np.arange(n)
        t = t[perm]
        row_msg = rank if row_msg is None else rank[row_msg]
        idx = np.lexsort((key, row_msg))
        row_msg, key, value = row_msg[idx], key[idx], value[idx]
        if other_msg:
            moved = sorted(zip(rank[other_msg].tolist(), other_tid, other_data, strict=True))
            other_msg = [m for m, _, _ in moved]
            other_tid = [k for _, k, _ in moved]
            other_data = [d for _, _, d in moved]
    return _Piece(file, t, o0, perm, row_msg, key, value, other_msg, other_tid, other_data)


# -- the stream -----------------------------------------------------------------------------
@dataclass
class _File:
    number: int
    mf: Any
    fh: Any
    table: npt.NDArray[np.int32]         #: channel id -> topic id (-1 unwanted, -2 unknown)
    order: int = 0                       #: wanted messages read so far
    fd: int = -1                         #: a duplicate of the file's descriptor (prefetch)


Rows = tuple[IntArray | int, IntArray, KeyArray, FloatArray]   #: order (int: a run), t, key, value


def _concat(rows: Sequence[Rows]) -> tuple[IntArray, IntArray, KeyArray, FloatArray]:
    """The rows as one set of columns."""
    if not rows:
        return (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64),
                np.zeros(0, dtype=np.int32), np.zeros(0))
    if len(rows) == 1:
        o, t, key, value = rows[0]
        if isinstance(o, int):
            o = np.arange(o, o + t.size, dtype=np.int64)
        return o, t, key, value
    sizes = [r[1].size for r in rows]
    order = np.empty(sum(sizes), dtype=np.int64)
    at = 0
    for (o, _, _, _), n in zip(rows, sizes, strict=True):
        if isinstance(o, int):
            order[at:at + n] = np.arange(o, o + n, dtype=np.int64)
        else:
            order[at:at + n] = o
        at += n
    return (order, np.concatenate([r[1] for r in rows]), np.concatenate([r[2] for r in rows]),
            np.concatenate([r[3] for r in rows]))


class _Stream:
    """The reading: every file's chunks in (start time, file, offset) order (the order in
    which the per-message reader's merge needs them), ``prefetch`` of them read and
    decompressed ahead in a thread."""

    def __init__(self, bag: Bag, plan: _Plan, min_events: int,
                 progress: Callable[[int], None] | None, prefetch: int | None = None) -> None:
        self.plan = plan
        self.min_events = min_events
        self.progress = progress
        name_id = {n: i for i, n in enumerate(plan.names)}
        self.files: list[_File] = []
        self.sequence: list[tuple[_File, Any]] = []
        for number, (mf, fh) in enumerate(bag._mcaps):
            table = np.full(1 << 16, _UNKNOWN_CHANNEL, dtype=np.int32)
            for cid, ch in mf.channels.items():
                table[cid] = name_id.get(ch[0], -1)
            f = _File(number, mf, fh, table)
            self.files.append(f)
            self.sequence.extend((f, c) for c in mf.chunks if c.offset not in mf.bad_chunks)
        # the file readers' order (start, offset), merged by start, file order on ties: the
        # next chunk to read is always one with the least start time not read yet
        self.sequence.sort(key=lambda fc: (fc[1].start, fc[0].number, fc[1].offset))
        if prefetch is None:     # about a window's chunks: read while the caller works
            messages = sum(sum(mf.counts.values()) for mf, _ in bag._mcaps)
            per_chunk = max(messages / max(len(self.sequence), 1), 1.0)
            prefetch = min(PREFETCH_CHUNKS, max(2, math.ceil(min_events / per_chunk)))
        self.prefetch = prefetch
        self.buffer: list[_Piece] = []
        self.base = 0                    # messages released
        self.read = 0                    # messages read
        self.rows: list[Rows] = []
        self.n_rows = 0
        self.others: list[tuple[int, int, int, bytes]] = []   # (order, tid, t, data)

    def __iter__(self) -> Iterator[EventWindow]:
        pool = None
        ahead: deque[tuple[Future[bytes | None], int]] = deque()   # and compressed bytes
        queued = 0
        try:
            for f in self.files:
                f.fd = os.dup(f.fh.fileno())
            if self.prefetch > 0 and len(self.sequence) > 1:
                pool = ThreadPoolExecutor(1, thread_name_prefix='tyre_ros-bag-prefetch')
            for i, (f, chunk) in enumerate(self.sequence):
                if pool is None:
                    records = _fetch(f.fd, f.mf.size, f.mf.path, chunk)
                else:
                    while i + len(ahead) < len(self.sequence):
                        g, c = self.sequence[i + len(ahead)]
                        if ahead and (len(ahead) > self.prefetch
                                      or queued + c.length > PREFETCH_BYTES):
                            break
                        ahead.append((pool.submit(_fetch, g.fd, g.mf.size, g.mf.path, c),
                                      c.length))
                        queued += c.length
                    future, length = ahead.popleft()
                    queued -= length
                    records = future.result()
                msgs = _read_chunk(f.mf, f.fh, chunk, f.table, records)
                del records
                if msgs is not None and msgs.t.size:
                    piece = _piece(msgs, self.plan, f.number, f.order, chunk.start)
                    f.order += piece.n
                    self.read += piece.n
                    self.buffer.append(piece)
                    if self.progress is not None:
                        self.progress(self.read)
                del msgs
                self._release(self.sequence[i + 1][1].start if i + 1 < len(self.sequence)
                              else None)
                yield from self._windows(final=False)
            self._release(None)
            yield from self._windows(final=True)
        finally:
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=True)
            for f in self.files:
                if f.fd >= 0:
                    os.close(f.fd)
                    f.fd = -1

    def _release(self, bound: int | None) -> None:
        """Number the buffered messages with log time < ``bound`` (None: all) and move their
        events to the pending output."""
        segs: list[tuple[_Piece, int, int]] = []
        for piece in self.buffer:
            if bound is None or int(piece.t[-1]) < bound:
                hi = piece.n
            else:
                hi = int(np.searchsorted(piece.t, bound, 'left'))
            if hi > piece.pos:
                segs.append((piece, piece.pos, hi))
        if not segs:
            return
        total = sum(hi - lo for _, lo, hi in segs)
        segs.sort(key=lambda s: s[0].sort_key(s[1]))
        ordered = all(a.sort_key(ahi - 1) < b.sort_key(blo)
                      for (a, _, ahi), (b, blo, _) in zip(segs, segs[1:], strict=False))
        rank: IntArray | None = None
        if not ordered:
            t_all = np.concatenate([p.t[lo:hi] for p, lo, hi in segs])
            f_all = np.concatenate([np.full(hi - lo, p.file) for p, lo, hi in segs])
            o_all = np.concatenate([p.o(lo, hi) for p, lo, hi in segs])
            rank = np.empty(total, dtype=np.int64)
            rank[np.lexsort((o_all, f_all, t_all))] = np.arange(total)
        rows: list[Rows] = []
        others: list[tuple[int, int, int, bytes]] = []
        at = 0                           # the segment's first message in the concatenation
        for piece, lo, hi in segs:
            r0 = piece.row_pos
            if piece.row_msg is None:
                r1 = hi
                local = None
                t_rows = piece.t[lo:hi]
            else:
                r1 = int(np.searchsorted(piece.row_msg, hi, 'left'))
                local = piece.row_msg[r0:r1] - lo
                t_rows = piece.t[piece.row_msg[r0:r1]]
            order: IntArray | int
            if rank is None:
                base = self.base + at
                order = base if local is None else local + base   # int: base, base + 1, ...
            else:
                order = rank[at + (np.arange(r1 - r0) if local is None else local)] \
                    + self.base
            rows.append((order, t_rows, piece.key[r0:r1], piece.value[r0:r1]))
            k = piece.other_pos
            while k < len(piece.other_msg) and piece.other_msg[k] < hi:
                m = piece.other_msg[k] - lo + at
                others.append((self.base + (m if rank is None else int(rank[m])),
                               piece.other_tid[k], int(piece.t[piece.other_msg[k]]),
                               piece.other_data[k]))
                k += 1
            piece.pos, piece.row_pos, piece.other_pos = hi, r1, k
            at += hi - lo
        if rank is not None:
            o, t, key, value = _concat(rows)
            idx = np.lexsort((key, o))
            rows = [(o[idx], t[idx], key[idx], value[idx])]
            others.sort(key=lambda m: m[0])
        self.buffer = [p for p in self.buffer if p.pos < p.n]
        self.base += total
        for r in rows:
            if r[1].size:
                self.rows.append(r)
                self.n_rows += int(r[1].size)
        self.others.extend(others)

    def _windows(self, final: bool) -> Iterator[EventWindow]:
        while self.n_rows >= self.min_events or (final and (self.n_rows or self.others)):
            o, t, key, value = _concat(self.rows)
            if self.n_rows >= self.min_events:
                cut = int(np.searchsorted(o, o[self.min_events - 1], 'right'))
            else:
                cut = self.n_rows
            end = int(o[cut]) if cut < self.n_rows else self.base
            n_others = 0
            while n_others < len(self.others) and self.others[n_others][0] < end:
                n_others += 1
            window_others: dict[str, list[OtherMessage]] = {name: [] for name in
                                                            self.plan.others}
            for order, tid, stamp, data in self.others[:n_others]:
                window_others[self.plan.names[tid]].append((order, stamp, data))
            del self.others[:n_others]
            yield EventWindow(o[:cut], t[:cut], key[:cut], value[:cut], window_others)
            self.rows = [(o[cut:], t[cut:], key[cut:], value[cut:])] if cut < self.n_rows \
                else []
            self.n_rows -= cut


def iter_event_windows(bag: Bag, layout: Any, others: Sequence[str] = (), *,
                       min_events: int = DEFAULT_MIN_EVENTS,
                       progress: Callable[[int], None] | None = None,
                       prefetch: int | None = None) -> Iterator[EventWindow]:
    """The events of ``collect(bag, layout, others)`` window by window, in bag order: every
    window but the last holds at least ``min_events`` events (fewer than ``min_events`` +
    the most keys of one topic: a message's events stay together), concatenated they are
    ``collect``'s ``Events`` (``order``, ``t_ns``, ``key``, ``value``, ``others``; every
    topic of ``others`` has a list in each window). No window for a bag without wanted
    messages. ``progress(n)``: wanted messages read so far, after each chunk.
    ``prefetch``: chunks read and decompressed ahead by a thread (``os.pread`` on a
    duplicate of each file's descriptor; the zstd, CRC and I/O calls release the GIL), so
    that reading goes on while the caller works on a window; None: about a window's chunks
    (at least 2, at most ``PREFETCH_CHUNKS``, and ``PREFETCH_BYTES`` compressed); 0: none,
    each chunk read when it is needed.

    Raises :class:`NotColumnar` here (before any window) when the summary or the layout
    already says the per-message path is needed, and mid-stream for what only a chunk tells
    (see the module); the caller then reads the whole bag with ``collect``'s per-message
    path. Damaged chunks are reported in ``bag.skips`` as ``collect`` reports them."""
    if min_events < 1:
        raise ValueError(f'min_events {min_events}: must be at least 1')
    plan, _, _ = _plan(bag, layout, others)
    return iter(_Stream(bag, plan, min_events, progress, prefetch))


def collect_columnar(bag: Bag, layout: Any, others: Sequence[str] = (),
                     progress: Callable[[int], None] | None = None) -> Any:
    """``inputs.collect`` through :func:`iter_event_windows`: the same ``Events``, or None
    (use the per-message path)."""
    from tyre_ros.replay.inputs import Events
    try:
        plan, keys, constants = _plan(bag, layout, others)
        windows = list(_Stream(bag, plan, 1 << 20, progress))
    except NotColumnar:
        return None
    extra: dict[str, list[OtherMessage]] = {t: [] for t in others}
    for w in windows:
        for topic, messages in w.others.items():
            extra[topic].extend(messages)
    if windows:
        o, t, key, value = (np.concatenate(col) for col in
                            zip(*((w.order, w.t_ns, w.key, w.value) for w in windows),
                                strict=True))
    else:
        o = t = np.zeros(0, dtype=np.int64)
        key = np.zeros(0, dtype=np.int32)
        value = np.zeros(0)
    return Events(o, t, key.astype(np.int32), value.astype(np.float64), keys, constants,
                  extra)
