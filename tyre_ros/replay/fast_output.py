"""Writing a replay's outputs in bulk: the bytes ``output.write_bag`` writes, built with numpy.

* ``encode_patches``: many ``<wheel>/patch`` messages at once, byte for byte those of the
  node's ``PatchEncoder`` (the values formatted alike: ``repr`` of floats, regimes by name);
  the message layout (strings with 4-byte aligned lengths) is computed on arrays of text
  lengths and the bytes scattered into one buffer.
* ``write_bag``: ``output.write_bag`` with wrenches from ``wrench_stamped_batch`` and
  patches from ``encode_patches``, in the same order (per wheel by stamp, a wrench before
  the patch of its sample), patches as recorded (``patches='all'``), none, or every N-th
  valid sample. They are encoded a window at a time and handed to the writer's
  ``write_many`` (whole chunks, in the caller's thread: nothing queued, nothing dropped).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tyre_ros.bag import BagWriter
from tyre_ros.bag.cdr_write import CDR_LE, SingleStatusEncoder, wrench_stamped_batch
from tyre_ros.core.conventions import Status, regime_text
from tyre_ros.node.messages import PATCH_VALUES_TYPE, patch_values_prefix

WRENCH_TYPE = 'geometry_msgs/msg/WrenchStamped'
PATCH_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
#: messages encoded and written at a time
WINDOW = 65536
_NS = 1_000_000_000
_PADS = (b'', b'\x00', b'\x00\x00', b'\x00\x00\x00')


def _texts(key: str, column: Any, index: npt.NDArray[np.intp]) -> list[str]:
    """``PatchEncoder``'s ``format_value`` of ``column`` at ``index``, for every index."""
    if hasattr(column, 'tolist'):
        array = np.asarray(column)
        values = array[index].tolist()
        if key != 'regime' and array.dtype.kind == 'f':
            return list(map(float.__repr__, values))     # every element a Python float
    else:
        values = [column[int(i)] for i in index]
    if key == 'regime':
        names = {v: regime_text(int(v)) for v in set(values)}
        return [names[v] for v in values]
    return [repr(v) if isinstance(v, float) else str(v) for v in values]


def parse_patches(words: Sequence[str] | str | None) -> int | None:
    """``--patches all|none|every N``: None = as recorded, 0 = none, N = every N-th."""
    if words is None:
        return None
    parts = words.split() if isinstance(words, str) else list(words)
    if parts == ['all']:
        return None
    if parts == ['none']:
        return 0
    if len(parts) == 2 and parts[0] == 'every' and parts[1].isdigit() and int(parts[1]) > 0:
        return int(parts[1])
    raise ValueError(f'--patches {" ".join(parts)!r}: expected all, none or every N (N >= 1)')


class PatchBatchEncoder:
    """``PatchEncoder.encode`` for many samples at once (same bytes)."""

    def __init__(self, name: str, hardware_id: str, frame_id: str) -> None:
        self.name = name
        self.hardware_id = hardware_id
        self.frame_id = frame_id

    def encode(self, t_ns: npt.ArrayLike, columns: Mapping[str, Any],
               index: npt.ArrayLike, model: str) -> list[bytes]:
        """The messages of samples ``index`` of ``columns`` with stamps ``t_ns``."""
        idx = np.asarray(index, dtype=np.intp)
        stamps = np.asarray(t_ns, dtype=np.int64)
        n = idx.size
        keys = (*columns, 'model')
        enc = SingleStatusEncoder(self.name, self.hardware_id, keys, self.frame_id)
        texts = [_texts(k, c, idx) for k, c in columns.items()]
        texts.append([model] * n)
        message = texts[list(columns).index('regime')] if 'regime' in columns else [''] * n
        slots = [message, *texts]
        blobs: list[bytes] = []
        lengths: list[npt.NDArray[np.int64]] = []
        for slot in slots:
            blob = ''.join(slot).encode()
            lens = np.fromiter(map(len, slot), dtype=np.int64, count=n)
            if len(blob) != int(lens.sum()):   # not ASCII: the encoder, one by one
                return self._one_by_one(enc, stamps, slots, n)
            blobs.append(blob)
            lengths.append(lens)
        if not n:
            return []
        # the fixed prefix: encapsulation, stamp, frame id, level 0, name (encoder's pieces)
        frame, r0 = enc._frame
        prefix = CDR_LE + b'\x00' * 8 + frame + b'\x00' + enc._name.chunks[r0]
        r = (r0 + len(enc._name.chunks[r0])) & 3
        lead = _PADS[-r & 3]              # before the message text's length
        # before each later slot's length: choices by the residue after the previous text
        hw, n_values = enc._hardware_id.chunks, enc._n_values
        gaps: list[tuple[bytes, ...]] = []
        first_key = enc._keys[0].chunks[0]
        first_key = first_key + _PADS[-len(first_key) & 3]
        gaps.append(tuple(hw[q] + _PADS[-(q + len(hw[q])) & 3] + n_values + first_key
                          for q in range(4)))
        for key in enc._keys[1:]:
            gaps.append(tuple(key.chunks[q] + _PADS[-(q + len(key.chunks[q])) & 3]
                              for q in range(4)))
        # sizes and offsets: prefix, lead, then per slot [len u32, text, NUL] and a gap
        size = np.full(n, len(prefix) + len(lead), dtype=np.int64)
        data_at: list[npt.NDArray[np.int64]] = []
        gap_at: list[tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]] = []
        for s, lens in enumerate(lengths):
            data_at.append(size.copy())
            size += 4 + lens + 1
            if s < len(gaps):
                residue = (5 + lens) & 3
                gap_len = np.asarray([len(g) for g in gaps[s]], dtype=np.int64)[residue]
                gap_at.append((size.copy(), residue))
                size += gap_len
        ends = np.cumsum(size)
        starts = ends - size
        out = np.zeros(int(ends[-1]), dtype=np.uint8)
        base = np.frombuffer(prefix, dtype=np.uint8)
        out[starts[:, None] + np.arange(base.size)] = base
        stamp = np.zeros((n, 2), dtype='<u4')
        stamp[:, 0] = (stamps // _NS).astype('<i4').view('<u4')
        stamp[:, 1] = (stamps % _NS).astype('<u4')
        out[(starts + 4)[:, None] + np.arange(8)] = stamp.view(np.uint8).reshape(n, 8)
        for s, lens in enumerate(lengths):
            at = starts + data_at[s]
            out[at[:, None] + np.arange(4)] = (lens + 1).astype('<u4').view(np.uint8) \
                .reshape(n, 4)
            total = int(lens.sum())
            if total:
                first = np.cumsum(lens) - lens
                dest = np.repeat(at + 4 - first, lens) + np.arange(total)
                out[dest] = np.frombuffer(blobs[s], dtype=np.uint8)
            if s < len(gaps):
                where, residue = gap_at[s]
                for q in range(4):
                    sel = np.flatnonzero(residue == q)
                    piece = np.frombuffer(gaps[s][q], dtype=np.uint8)
                    if sel.size and piece.size:
                        out[(starts[sel] + where[sel])[:, None] + np.arange(piece.size)] = piece
        raw = out.tobytes()
        return [raw[a:b] for a, b in zip(starts.tolist(), ends.tolist(), strict=True)]

    def _one_by_one(self, enc: SingleStatusEncoder, stamps: npt.NDArray[np.int64],
                    slots: list[list[str]], n: int) -> list[bytes]:
        return [enc.encode(int(stamps[j]), 0, slots[0][j], [s[j] for s in slots[1:]])
                for j in range(n)]


def write_bag(replay: Any, out: str | Path, *, node_name: str = 'tyre_node',
              compression: str = 'zstd', patches: int | None = None,
              window: int = WINDOW) -> dict[str, int]:
    """``output.write_bag`` in bulk (see the module docstring); ``patches``: None = every
    ``patch_decimation``-th as the node, 0 = no patch topic, N = every N-th. Messages are
    encoded and written ``window`` at a time (bounded memory)."""
    from tyre_ros.replay.engine import wrench_values
    from tyre_ros.replay.output import _write_vehicle_wrench
    ns = replay.layout.namespace
    counts: dict[str, int] = {}
    with BagWriter(str(out), compression=compression) as writer:
        _write_vehicle_wrench(replay, writer, counts)
        for wheel, data in replay.wheels.items():
            wrench_topic = f'{ns}/{wheel}/wrench'
            patch_topic = f'{ns}/{wheel}/patch'
            values_topic = f'{ns}/{wheel}/patch_values'  # patch.numeric (the node's setting)
            writer.add_topic(wrench_topic, WRENCH_TYPE)
            present = [wrench_topic]
            if patches != 0 and any(_patch_forms(g.values)[0] for g in replay.segments):
                writer.add_topic(patch_topic, PATCH_TYPE)
                present.append(patch_topic)
            if patches != 0 and any(_patch_forms(g.values)[1] for g in replay.segments):
                writer.add_topic(values_topic, PATCH_VALUES_TYPE)
                present.append(values_topic)
            sources: list[tuple[int, npt.NDArray[np.int64], Callable[..., list[bytes]]]] = []
            patch_count = 0
            for idx, result in sorted(data.results, key=lambda r: int(r[0][0])):
                segment = replay.segments[int(data.segment[idx[0]])]
                values = segment.values
                frame = str(values['frame_id_template']).format(wheel=wheel)
                every = int(values['patch_decimation']) if patches is None else patches
                ok = np.asarray(result.status) == Status.OK
                t = data.t_ns[idx[ok]]
                cols = wrench_values(result, data.inputs['fz'][idx], ok)
                sources.append((0, t, _wrench_encoder(t, frame, cols)))
                if every:
                    states = {k: v[idx] for k, v in
                              getattr(replay, 'states', {}).get(wheel, {}).items()}
                    patch = {k: np.asarray(v)[ok]
                             for k, v in {**states, **result.patch_columns()}.items()}
                    count = patch_count + 1 + np.arange(t.size)
                    chosen = np.flatnonzero(count % every == 0)
                    strings, numeric = _patch_forms(values)
                    if strings:
                        encoder = PatchBatchEncoder(f'{node_name}: {wheel} patch', wheel,
                                                    frame)
                        sources.append((1, t[chosen], _patch_encoder(
                            encoder, t[chosen], patch, chosen, segment.model.kind)))
                    if numeric:
                        sources.append((2, t[chosen], _patch_values_encoder(t[chosen], patch,
                                                                            chosen)))
                patch_count += t.size
            if not sources:
                continue
            t_all = np.concatenate([s[1] for s in sources])
            kind = np.concatenate([np.full(s[1].size, s[0], dtype=np.int64) for s in sources])
            src = np.concatenate([np.full(s[1].size, j, dtype=np.int64)
                                  for j, s in enumerate(sources)])
            local = np.concatenate([np.arange(s[1].size, dtype=np.int64) for s in sources])
            order = np.lexsort((np.arange(t_all.size), kind, t_all))
            topics = (wrench_topic, patch_topic, values_topic)  # by source kind 0, 1, 2
            slot = np.asarray([present.index(t) if t in present else 0 for t in topics])
            for lo in range(0, order.size, window):
                part = order[lo:lo + window]
                raws: list[bytes] = [b''] * part.size
                for j in np.unique(src[part]).tolist():
                    at = np.flatnonzero(src[part] == j)
                    for k, raw in zip(at.tolist(), sources[j][2](local[part][at]),
                                      strict=True):
                        raws[k] = raw
                writer.write_many(tuple(present), slot[kind[part]], raws, t_all[part])
            for topic, n in zip(topics, np.bincount(kind, minlength=3).tolist(), strict=True):
                if n or topic == wrench_topic:
                    counts[topic] = counts.get(topic, 0) + n
    return counts


def _patch_forms(values: Mapping[str, Any]) -> tuple[bool, bool]:
    """(``<wheel>/patch``, ``<wheel>/patch_values``) of a segment's node settings."""
    return bool(values.get('patch.strings', True)), bool(values.get('patch.numeric', False))


def _patch_values_encoder(t: npt.NDArray[np.int64], patch: Mapping[str, Any],
                          chosen: npt.NDArray[np.intp]) -> Callable[..., list[bytes]]:
    """``PatchValuesEncoder.encode`` (the node's bytes) for many samples at once."""
    prefix = patch_values_prefix(tuple(patch))

    def encode(sel: npt.NDArray[np.int64]) -> list[bytes]:
        rows = np.empty((sel.size, len(patch) + 1), dtype='<f8')
        rows[:, 0] = t[sel] * 1e-9
        for j, column in enumerate(patch.values()):
            rows[:, j + 1] = np.asarray(column, dtype=np.float64)[chosen[sel]]
        return [prefix + row.tobytes() for row in rows]
    return encode


def _wrench_encoder(t: npt.NDArray[np.int64], frame: str,
                    cols: Sequence[npt.NDArray[np.float64]]) -> Callable[..., list[bytes]]:
    def encode(sel: npt.NDArray[np.int64]) -> list[bytes]:
        return wrench_stamped_batch(t[sel], frame, [c[sel] for c in cols])
    return encode


def _patch_encoder(encoder: PatchBatchEncoder, t: npt.NDArray[np.int64],
                   patch: Mapping[str, Any], chosen: npt.NDArray[np.intp], kind: str
                   ) -> Callable[..., list[bytes]]:
    def encode(sel: npt.NDArray[np.int64]) -> list[bytes]:
        return encoder.encode(t[sel], patch, chosen[sel], kind)
    return encode
