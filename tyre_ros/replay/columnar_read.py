"""Reading a recording's input series chunk by chunk with numpy (``inputs.collect``'s fast
path): fixed-layout fields (``std_msgs/Float64`` and ``--map`` fields at a fixed offset)
are gathered from whole decompressed MCAP chunks at the offsets of the chunk's Message
Index records, instead of being decoded message by message.

Same result as ``collect``: the same events in the same order (the reader's log-time
order, file order on ties, files merged by time), the same values. Whatever this path does
not handle exactly goes back to the per-message reader:

* a chunk without message indexes, whose indexes do not tile its records, with a message of
  an unknown channel, or that does not parse (corrupt: ``reader._load_chunk`` reads it and
  reports the skip exactly as the per-message path does) is read by ``_load_chunk``;
* the whole bag (``None``): .db3 files, messages outside chunks, a chunk whose messages
  start before its recorded start time (the reader's lazy merge might then order them
  otherwise), a field that is not at a fixed offset, or messages too short for the field or
  of an unknown encapsulation (the per-message path raises its error, with its numbering).
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from tyre_ros.bag import Bag
from tyre_ros.bag import reader as rd
from tyre_ros.bag.cdr import BIG_ENDIAN_KINDS, ENCAPSULATION_HEADER_SIZE, LITTLE_ENDIAN_KINDS
from tyre_ros.bag.cdr import PRIMITIVES, gather_values
from tyre_ros.bag.errors import BagError

IntArray = npt.NDArray[np.int64]

#: one chunk's wanted messages: records buffer, and per message log time, channel, data
#: start and length (in the buffer)
ChunkColumns = tuple[bytes, IntArray, IntArray, IntArray, IntArray]


class NotColumnar(Exception):
    """This bag or chunk needs the per-message path."""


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
    return np.sort(offsets.astype(np.int64))


def _u64_at(buf: npt.NDArray[np.uint8], at: IntArray) -> npt.NDArray[np.uint64]:
    idx = at[:, None] + np.arange(8)
    return np.ascontiguousarray(buf[idx]).view('<u8').reshape(-1)


def _fast_chunk(mf: Any, fh: Any, chunk: Any) -> tuple[bytes, IntArray, IntArray, IntArray,
                                                         IntArray]:
    """(records, log time, channel, data start, data length) of every message of a chunk,
    checked as ``_load_chunk`` checks them; NotColumnar when it cannot tell."""
    where = f'{mf.path}: chunk at offset {chunk.offset}'
    try:
        raw = rd._read_at(fh, mf.size, chunk.offset, chunk.length)
        if raw[0] != rd.OP_CHUNK or rd.RECORD_PREFIX + rd._U64.unpack(raw[1:9])[0] \
                != chunk.length:
            raise NotColumnar('no chunk record')
        records = rd._parse_chunk(memoryview(raw)[rd.RECORD_PREFIX:], where).records
    except (BagError, struct.error):
        raise NotColumnar('corrupt') from None
    offsets = _index_offsets(mf, fh, chunk)
    size = len(records)
    buf = np.frombuffer(records, dtype=np.uint8)
    if offsets.size:
        if int(offsets[-1]) + rd.RECORD_PREFIX + rd.MESSAGE_HEADER > size \
                or bool((np.diff(offsets) <= 0).any()):
            raise NotColumnar('offsets')
        if bool((buf[offsets] != rd.OP_MESSAGE).any()):
            raise NotColumnar('not a message')
        lengths = _u64_at(buf, offsets + 1)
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
    cid_idx = body[:, None] + np.arange(2)
    cid = np.ascontiguousarray(buf[cid_idx]).view('<u2').reshape(-1).astype(np.int64)
    log_time = _u64_at(buf, body + 6)
    if log_time.size and int(log_time.max()) > rd.MAX_TIME_NS:
        raise NotColumnar('log time beyond int64')
    if not set(np.unique(cid).tolist()) <= set(mf.channels):
        raise NotColumnar('orphans')
    start = body + rd.MESSAGE_HEADER
    return records, log_time.astype(np.int64), cid, start, ends - start


def _slow_chunk(mf: Any, fh: Any, chunk: Any) -> tuple[bytes, IntArray, IntArray, IntArray,
                                                         IntArray] | None:
    messages = rd._load_chunk(mf, fh, chunk)
    if messages is None:
        return None
    datas = [m[3] for m in messages]
    lengths = np.fromiter((len(d) for d in datas), dtype=np.int64, count=len(datas))
    starts = np.zeros(len(datas), dtype=np.int64)
    if len(datas) > 1:
        np.cumsum(lengths[:-1], out=starts[1:])
    return (b''.join(datas), np.asarray([m[0] for m in messages], dtype=np.int64),
            np.asarray([m[1] for m in messages], dtype=np.int64), starts, lengths)


def gather(buf: bytes, starts: IntArray, lengths: IntArray, offsets: Sequence[tuple[int, str]]
           ) -> npt.NDArray[np.float64]:
    """``FieldExtractor._gather`` on messages at ``starts`` in ``buf`` (NotColumnar where it
    would raise)."""
    data = np.frombuffer(buf, dtype=np.uint8)
    last_offset, last_type = offsets[-1]
    need = ENCAPSULATION_HEADER_SIZE + last_offset + PRIMITIVES[last_type][0]
    if bool((lengths < need).any()):
        raise NotColumnar('short message')
    kinds = data[starts + 1]
    little = np.isin(kinds, list(LITTLE_ENDIAN_KINDS))
    big = np.isin(kinds, list(BIG_ENDIAN_KINDS))
    if not bool(np.all(little | big)):
        raise NotColumnar('encapsulation')
    return gather_values(data, starts, offsets, big)


def read_columns(bag: Bag, series: dict[str, list[Sequence[tuple[int, str]]]],
                 others: Sequence[str], progress: Callable[[int], None] | None = None
                 ) -> tuple[dict[str, tuple[IntArray, IntArray, list[npt.NDArray[np.float64]]]],
                            dict[str, list[tuple[int, int, bytes]]]] | None:
    """Per series topic: (bag order, log time, [values per field layout]); per ``others``
    topic: [(bag order, log time, CDR)]; the bag order counting the messages of both, as
    ``collect`` counts them. None: use the per-message path."""
    mcaps = bag._mcaps
    if any(not hasattr(fh, 'seek') for _, fh in mcaps):
        return None                                   # .db3
    wanted_names = set(series) | set(others)
    # per file: a list of per-chunk pieces (topic-name indexed)
    keys_t: list[IntArray] = []
    keys_f: list[IntArray] = []
    keys_o: list[IntArray] = []
    topic_of: list[IntArray] = []
    vals: dict[str, list[list[npt.NDArray[np.float64]]]] = {t: [] for t in series}
    other_data: list[tuple[int, bytes]] = []          # (piece-local index, data)
    names = sorted(wanted_names)
    by_layout: dict[tuple[tuple[tuple[int, str], ...], ...], list[str]] = {}
    for topic, layouts in series.items():
        by_layout.setdefault(tuple(tuple(lay) for lay in layouts), []).append(topic)
    groups = [(group, [list(lay) for lay in key]) for key, group in by_layout.items()]
    name_id = {n: i for i, n in enumerate(names)}
    base = 0
    done = 0
    for number, (mf, fh) in enumerate(mcaps):
        lookup = {cid: name_id[ch[0]] for cid, ch in mf.channels.items()
                  if ch[0] in wanted_names}
        if any(item[2] in lookup for item in mf.loose):
            return None
        order = 0
        for chunk in sorted(mf.chunks, key=lambda c: (c.start, c.offset)):
            if chunk.offset in mf.bad_chunks:
                continue
            piece: ChunkColumns | None
            try:
                piece = _fast_chunk(mf, fh, chunk)
            except NotColumnar:
                piece = _slow_chunk(mf, fh, chunk)
            if piece is None:
                continue
            buf, log_time, cid, start, length = piece
            if log_time.size and int(log_time.min()) < chunk.start:
                return None
            table = np.full(max(int(cid.max()) + 1 if cid.size else 1, 1), -1, dtype=np.int64)
            for c, t in lookup.items():
                if c < table.size:
                    table[c] = t
            tid = table[cid]
            keep = np.flatnonzero(tid >= 0)
            tid = tid[keep]
            n = keep.size
            keys_t.append(log_time[keep])
            keys_f.append(np.full(n, number, dtype=np.int64))
            keys_o.append(np.arange(order, order + n, dtype=np.int64))
            topic_of.append(tid)
            order += n
            # one gather per field layout over all the topics that share it (Float64 data)
            for group, group_layouts in groups:
                ids = [name_id[t] for t in group]
                in_group = np.isin(tid, ids) if len(ids) > 1 else tid == ids[0]
                sel = keep[in_group]
                of = tid[in_group]
                try:
                    gathered = [gather(buf, start[sel], length[sel], lay)
                                for lay in group_layouts]
                except NotColumnar:
                    return None
                for topic, t_id in zip(group, ids, strict=True):
                    mine = of == t_id
                    vals[topic].append([g[mine] for g in gathered])
            for j in np.flatnonzero(np.isin(tid, [name_id[t] for t in others if t in name_id])):
                s = int(start[keep[j]])
                other_data.append((base + int(j), buf[s:s + int(length[keep[j]])]))
            base += n
            done += n
            if progress is not None:
                progress(done)
    if not keys_t:
        t_all = f_all = o_all = tid_all = np.zeros(0, dtype=np.int64)
    else:
        t_all, f_all = np.concatenate(keys_t), np.concatenate(keys_f)
        o_all, tid_all = np.concatenate(keys_o), np.concatenate(topic_of)
    rank = np.empty(t_all.size, dtype=np.int64)
    rank[np.lexsort((o_all, f_all, t_all))] = np.arange(t_all.size, dtype=np.int64)
    out: dict[str, tuple[IntArray, IntArray, list[npt.NDArray[np.float64]]]] = {}
    for topic, layouts in series.items():
        sel = tid_all == name_id[topic]
        pieces = vals[topic]
        columns = [np.concatenate([p[k] for p in pieces]) if pieces else np.zeros(0)
                   for k in range(len(layouts))]
        out[topic] = (rank[sel], t_all[sel], columns)
    extra: dict[str, list[tuple[int, int, bytes]]] = {t: [] for t in others}
    for j, data in other_data:
        extra[names[int(tid_all[j])]].append((int(rank[j]), int(t_all[j]), data))
    for topic in extra:
        extra[topic].sort(key=lambda m: m[0])
    return out, extra


def collect_columnar(bag: Bag, layout: Any, others: Sequence[str] = (),
                     progress: Callable[[int], None] | None = None) -> Any:
    """``inputs.collect`` through ``read_columns``: the same ``Events``, or None."""
    from tyre_ros.bag.cdr import FieldExtractor
    from tyre_ros.replay.inputs import events_from_parts, extractor, split_sources
    by_topic, keys, constants, sources = split_sources(layout)
    series: dict[str, list[Sequence[tuple[int, str]]]] = {}
    for topic, indices in by_topic.items():
        layouts: list[Sequence[tuple[int, str]]] = []
        for index in indices:
            ex = extractor(bag, sources[index])
            if not isinstance(ex, FieldExtractor) or ex.fixed_offsets is None:
                return None
            layouts.append(ex.fixed_offsets)
        series[topic] = layouts
    wanted_others = [t for t in others if t in bag.topics and t not in by_topic]
    got = read_columns(bag, series, wanted_others, progress)
    if got is None:
        return None
    columns, extra_found = got
    extra: dict[str, list[tuple[int, int, bytes]]] = {t: [] for t in others}
    extra.update(extra_found)
    parts = []
    for topic, indices in by_topic.items():
        order, times, values_by_layout = columns[topic]
        if not order.size:
            continue
        for j, index in enumerate(indices):
            values = values_by_layout[j]
            if sources[index].scale != 1.0:
                values = values * sources[index].scale
            parts.append((order, times, np.full(values.size, index, dtype=np.int32), values))
    return events_from_parts(parts, keys, constants, extra)
