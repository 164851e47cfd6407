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

import math
import struct
import sys
import threading
from collections.abc import Callable, Mapping, Sequence
from fractions import Fraction
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tyre_ros.bag import BagWriter
from tyre_ros.bag.cdr_write import CDR_LE, wrench_stamped_batch
from tyre_ros.core.conventions import Status
from tyre_ros.node.messages import PATCH_VALUES_TYPE, format_value, patch_values_prefix

WRENCH_TYPE = 'geometry_msgs/msg/WrenchStamped'
PATCH_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
#: messages encoded and written at a time
WINDOW = 65536
_NS = 1_000_000_000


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


# --- ``<wheel>/patch`` in bulk ---------------------------------------------------------------
#
# A patch message is CDR: a string is a uint32 length, the UTF-8 bytes, a NUL and zeros to the
# next multiple of 4 (the next field is a uint32), so all of a message but its last 0-3 bytes
# is 4-byte words from its start. Each message is laid out in a row of words as blocks:
# block 0 = the fixed head (encapsulation, stamp, frame id, level, name) and the message
# text, block s = the fixed words before value s (hardware id and value count, key strings)
# and value s, then the fixed tail (key 'model', the model name); a value's text is written
# zero padded to the widest text of its kind (floats: 24 characters). Every block is then
# copied to its message's byte offset as one numpy void element (a memcpy, whatever the
# alignment), block by block left to right: the zeros a block writes past its text are
# overwritten by the next block, and what a message writes past its end (at most the tail's
# padding and one word) is rewritten last from the next message's head.

_CHUNK = 4096           # messages (and floats a call: numpy temporaries stay heap-recycled)
_FLOAT_WORDS = 7        # 24 characters at most ('-2.2250738585072014e-308'), NUL, padding
_INT_WORDS = 6          # 20 characters at most ('-9223372036854775808'), NUL, padding
_E_RANGE = 290          # |decimal exponent| formatted in numpy; beyond: float.__repr__
_EPS = 1e-11            # decisions this close (in units of the 17th digit) go to repr
_FAST = sys.byteorder == 'little' and sys.float_repr_style == 'short'
_B8, _B24, _B40, _B64 = (np.uint64(b) for b in (8, 24, 40, 64))
_MANTISSA = np.uint64((1 << 52) - 1)
_scratch = threading.local()     # a word buffer kept between calls (fresh pages are slow)


def _le(data: bytes) -> int:
    return int.from_bytes(data, 'little')


def _text_words(texts: Sequence[bytes], width: int = 3
                ) -> tuple[npt.NDArray[np.uint64], npt.NDArray[np.int64]]:
    """Texts of at most 8 * width bytes as width x n little-endian words, and the lengths."""
    raw = b''.join(s.ljust(8 * width, b'\0') for s in texts)
    words = np.frombuffer(raw, dtype='<u8').reshape(-1, width).T.copy()
    return words, np.fromiter(map(len, texts), dtype=np.int64, count=len(texts))


@cache
def _tables() -> dict[str, Any]:
    """The lookup tables of ``_float_texts`` and ``_int_texts`` (exact: Python integers)."""
    t: dict[str, Any] = {}
    p10 = []                      # p10[m + 331]: the smallest double >= 10**m
    for m in range(-331, 332):
        exact = Fraction(10) ** m
        v = math.inf if m > 308 else float(exact)
        if m <= 308 and Fraction(v) < exact:
            v = math.nextafter(v, math.inf)
        p10.append(v)
    t['p10'] = np.asarray(p10)
    t['lo'], t['hi'] = p10[331 - _E_RANGE], p10[332 + _E_RANGE]   # 1e-290 <= |x| < 1e291
    rows = []                     # 10**k = th + tl (double-double), th = thh + thl (26 bits)
    for k in range(-300, 321):    # index k + 300
        exact = Fraction(10) ** k
        hi = float(exact) if k <= 308 else 1.0
        lo = float(exact - Fraction(hi)) if k <= 308 else 0.0
        mant, exp = math.frexp(hi)
        hh = math.ldexp(round(mant * 2 ** 26), exp - 26)
        rows.append((hi, hh, hi - hh, lo))
    t['th'], t['thh'], t['thl'], t['tl'] = (np.asarray(c) for c in zip(*rows, strict=True))
    g = np.arange(10000)
    t['lut4'] = sum(((g // 10 ** (3 - i)) % 10 + 48).astype(np.uint64) << np.uint64(8 * i)
                    for i in range(4))                # 4 ASCII digits, the first in byte 0
    t['tz4'] = sum(((g % d) == 0).astype(np.int64) for d in (10, 100, 1000, 10000))
    # by (the '.' position q, the length n), index 25 q + n: the bytes before q, the '.'
    # (if q < n), the bytes after q (up to n)
    keys = [(q, n) for q in range(25) for n in range(25)]
    for w in range(3):
        def word(b: bytes, w: int = w) -> int:
            return _le(b[8 * w:8 * w + 8])
        t[f'before{w}'] = np.asarray([word(b'\xff' * q + bytes(24)) for q, n in keys],
                                     dtype=np.uint64)
        t[f'dot{w}'] = np.asarray([word(bytes(q) + b'.'[:int(q < n)] + bytes(24))
                                   for q, n in keys], dtype=np.uint64)
        t[f'after{w}'] = np.asarray([word(bytes(q + 1) + b'\xff' * (n - q - 1) + bytes(24))
                                     for q, n in keys], dtype=np.uint64)
    t['prefix'] = np.asarray([_le(b'-' * s + b'0' * u) for s in range(2) for u in range(8)],
                             dtype=np.uint64)         # index 8 * negative + zeros
    suffixes = [f'e{e:+03d}'.encode() for e in range(-400, 401)]     # index E + 400
    t['exp'] = np.asarray([_le(s) for s in suffixes], dtype=np.uint64)
    t['exp_len'] = np.asarray([len(s) for s in suffixes], dtype=np.int64)
    # repr of +-2**e (normal), +-0.0, +-inf: index 2048 * negative + biased exponent
    special = [repr(math.copysign(math.ldexp(1.0, b - 1023) if 0 < b < 2047
                                  else (math.inf if b else 0.0), -1.0 if neg else 1.0))
               .encode() for neg in (0, 1) for b in range(2048)]
    t['pow2'], t['pow2_len'] = _text_words(special)
    t['pow10'] = np.asarray([10 ** i for i in range(20)], dtype=np.uint64)
    return t


def _digit_words(m: npt.NDArray[np.int64]) -> tuple[npt.NDArray[Any], ...]:
    """The 17 decimal digits of ``m`` (< 1e17) as ASCII in 3 little-endian words, and the
    4-digit groups after the first digit."""
    lut = _tables()['lut4']
    d0 = m // 10 ** 16
    r = m - d0 * 10 ** 16
    h = r // 10 ** 8
    lo = r - h * 10 ** 8
    g1 = h // 10000
    g2 = h - g1 * 10000
    g3 = lo // 10000
    g4 = lo - g3 * 10000
    c1, c2, c3, c4 = lut[g1], lut[g2], lut[g3], lut[g4]
    w0 = (d0.astype(np.uint64) + np.uint64(48)) | (c1 << _B8) | (c2 << _B40)
    w1 = (c2 >> _B24) | (c3 << _B8) | (c4 << _B40)
    return w0, w1, c4 >> _B24, g1, g2, g3, g4


def _float_texts(values: npt.NDArray[Any]) -> tuple[npt.NDArray[np.uint64],
                                                   npt.NDArray[np.int64]]:
    """``repr`` of every float: (3 x n words, the ASCII text zero padded, little endian;
    the lengths).

    The digits are the shortest that read back as the value, the nearest to it if several
    (as ``repr``): y = |x| 10**(16 - E) (E the decimal exponent, 1e16 <= y < 1e17) in
    double-double arithmetic (error < 1e-14), then the nearest multiple of 100 (15 digits or
    fewer: the interval of values that round to x is narrower than 23, so at most one lies
    in it), of 10, or of 1 within the half gap y / 2f to the neighbouring doubles (f the
    53-bit significand). A decision within ``_EPS`` of its threshold (a tie),
    |x| outside 1e-290 .. 1e291 and NaN go to ``float.__repr__``; powers of two (a narrower
    gap below), zeros and infinities come from a table of ``repr``."""
    t = _tables()
    x = np.ascontiguousarray(values, dtype=np.float64)
    bits = x.view(np.uint64)
    top = (bits >> np.uint64(52)).astype(np.int64)
    neg = top >> 11
    biased = top & 0x7FF
    a = np.abs(x)
    fast = (a >= t['lo']) & (a < t['hi'])
    pow2 = (bits & _MANTISSA) == 0                 # with +-0 and +-inf
    exact = fast & ~pow2
    odd = not exact.all()
    if odd:                                        # harmless values, replaced at the end
        a[~exact] = 1.5
        biased = np.where(exact, biased, 1023)
    E = ((biased - 1023) * 78913) >> 18            # floor(log10(2) * binary exponent)
    E += a >= t['p10'][E + 332]
    k = 316 - E                                    # 10**(16 - E): index 16 - E + 300
    th = t['th'][k]
    p = a * th                                     # y = p + q (Dekker's product)
    c = a * 134217729.0
    ah = c - (c - a)
    al = a - ah
    thh, thl = t['thh'][k], t['thl'][k]
    q = (((ah * thh - p) + ah * thl + al * thh) + al * thl) + a * t['tl'][k]
    qf = np.floor(q)
    phi = q - qf                                   # y = Y + phi
    Y = p.astype(np.int64) + qf.astype(np.int64)
    delta = p / (2.0 * ((bits & _MANTISSA) | np.uint64(1 << 52)).astype(np.float64))
    y100 = Y // 100
    r100 = Y - y100 * 100
    dl = r100 + phi                                # to the multiple of 100 below
    near = np.minimum(dl, 100.0 - dl)
    ok15 = near < delta - _EPS
    amb = np.abs(near - delta) <= _EPS
    up15 = ok15 & (dl > 50.0)
    r10 = r100 - (r100 // 10) * 10
    dl = r10 + phi
    near = np.minimum(dl, 10.0 - dl)
    ok16 = near < delta - _EPS
    not15 = ~ok15
    use16 = not15 & ok16
    use17 = not15 & ~ok16
    amb |= not15 & ((np.abs(near - delta) <= _EPS) | (np.abs(dl - 5.0) < _EPS)
                    | (use17 & (np.abs(phi - 0.5) < _EPS)))
    M = ((y100 + up15) * 100 * ok15 + use16 * (Y - r10 + 10 * (dl > 5.0))
         + use17 * (Y + (phi > 0.5)))
    carry = M == 10 ** 17
    M -= carry * (9 * 10 ** 16)
    E += carry
    w0, w1, w2, *_ = _digit_words(M)
    ndig = 17 - use16
    few = np.flatnonzero(ok15 | carry)             # trailing zeros to drop
    if few.size:
        *_, g1, g2, g3, g4 = _digit_words(M[few])
        tz4 = t['tz4']
        ndig[few] = 17 - (tz4[g4] + (g4 == 0) * (tz4[g3] + (g3 == 0)
                                                  * (tz4[g2] + (g2 == 0) * tz4[g1])))
    # A: 1 <= |x| < 1e16 digits '.' digits; B: 1e-4 <= |x| < 1 '0.' zeros digits;
    # C: digit '.' digits 'e' exponent ('.' only for two digits or more). The digits after
    # a prefix ('-', and the zeros of B), then a '.' after the first (B: the first '0')
    A = (E >= 0) & (E <= 15)
    B = (E < 0) & (E >= -4)
    u = B * -E
    n = (neg + A * np.maximum(ndig + 1, E + 3) + B * (u + ndig + 1)
         + (~A & ~B) * (ndig + (ndig > 1)))
    at = (neg + 1 + A * E) * 25 + n
    s8 = ((u + neg) * 8).astype(np.uint64)
    t8 = s8 + _B8
    r8, r8b = _B64 - s8, _B64 - t8
    pfx = t['prefix'][neg * 8 + u]
    X = np.empty((3, x.size), dtype=np.uint64)
    X[0] = ((((w0 << s8) | pfx) & t['before0'][at]) | t['dot0'][at]
            | (((w0 << t8) | (pfx << _B8)) & t['after0'][at]))
    X[1] = ((((w1 << s8) | (w0 >> r8)) & t['before1'][at]) | t['dot1'][at]
            | (((w1 << t8) | (w0 >> r8b)) & t['after1'][at]))
    X[2] = ((((w2 << s8) | (w1 >> r8)) & t['before2'][at]) | t['dot2'][at]
            | (((w2 << t8) | (w1 >> r8b)) & t['after2'][at]))
    ce = np.flatnonzero(~A & ~B & exact)
    if ce.size:                                    # the exponent after the digits
        e = E[ce] + 400
        sx = t['exp'][e]
        end = n[ce]
        w = end >> 3
        b = ((end & 7) * 8).astype(np.uint64)
        X[w, ce] |= sx << b
        X[np.minimum(w + 1, 2), ce] |= (sx >> (_B64 - b)) * (w < 2)
        n[ce] = end + t['exp_len'][e]
    fall = np.flatnonzero(amb & exact)
    if odd:
        table = np.flatnonzero(pow2)
        key = top[table]                           # sign and biased exponent
        X[:, table] = t['pow2'][:, key]
        n[table] = t['pow2_len'][key]
        fall = np.concatenate((fall, np.flatnonzero(~fast & ~pow2)))
    if fall.size:
        X[:, fall], n[fall] = _text_words([repr(v).encode() for v in x[fall].tolist()])
    return X, n


def _int_texts(values: npt.NDArray[Any]) -> tuple[npt.NDArray[np.uint64],
                                                 npt.NDArray[np.int64]]:
    """``str`` of every integer (any numpy integer type), as ``_float_texts``."""
    t = _tables()
    count = values.size
    if values.dtype.kind == 'u':
        mag = values.astype(np.uint64)
        neg = np.zeros(count, dtype=np.int64)
    else:
        signed = values.astype(np.int64)
        neg = (signed < 0).astype(np.int64)
        mag = signed.view(np.uint64) * (1 - 2 * neg).view(np.uint64)  # mod 2**64: exact
    top = mag // np.uint64(10 ** 16)
    rest = (mag - top * np.uint64(10 ** 16)).astype(np.int64)
    groups = [top.astype(np.int64)] + [rest // d % 10000 for d in (10 ** 12, 10 ** 8, 10 ** 4, 1)]
    digits = np.stack([t['lut4'][g] for g in groups], axis=1).astype('<u4').view(np.uint8)
    nd = np.maximum(np.searchsorted(t['pow10'], mag, side='right'), 1)
    chars = np.concatenate((digits, np.zeros((count, 1), np.uint8),
                            np.full((count, 1), ord('-'), np.uint8)), axis=1)
    col = np.arange(24)
    src = (20 - nd - neg)[:, None] + col                     # digits after the '-'
    src = np.where(col >= (nd + neg)[:, None], 20, src)      # NUL after them
    src = np.where((col == 0) & (neg[:, None] == 1), 21, src)
    text = np.ascontiguousarray(np.take_along_axis(chars, src, axis=1))
    return text.view('<u8').T.copy(), nd + neg


def _str_words(texts: Sequence[str]) -> tuple[npt.NDArray[np.uint32], npt.NDArray[np.int64]]:
    """Texts (UTF-8) as rows of zero padded little-endian words, room for the NUL; lengths."""
    data = [s.encode() for s in texts]
    lens = np.fromiter(map(len, data), dtype=np.int64, count=len(data))
    width = (int(lens.max(initial=0)) + 4) // 4
    raw = b''.join(d.ljust(4 * width, b'\0') for d in data)
    return np.frombuffer(raw, dtype='<u4').reshape(len(data), width), lens


def _codes(values: npt.NDArray[Any]) -> tuple[npt.NDArray[Any], npt.NDArray[np.intp]]:
    """``np.unique(values, return_inverse=True)``, without sorting for a small range."""
    if values.size and values.dtype.itemsize <= 2:
        v = values.astype(np.intp)
        low = int(v.min())
        present = np.flatnonzero(np.bincount(v - low))
        lut = np.zeros(int(present[-1]) + 1, dtype=np.intp)
        lut[present] = np.arange(present.size)
        return (present + low).astype(values.dtype), lut[v - low]
    codes, inverse = np.unique(values, return_inverse=True)
    return codes, inverse.reshape(-1)


def _cdr_string(text: str) -> bytes:
    """A CDR string at a 4-byte boundary, padded to the next one."""
    data = text.encode()
    return (struct.pack('<I', len(data) + 1) + data + b'\0').ljust((len(data) + 8) // 4 * 4,
                                                                  b'\0')


class _Values:
    """How the values of one column become texts (the node's ``format_value`` of
    ``column.item(i)``): ``texts(rows)`` gives (words, lengths) of the samples ``rows`` of
    the encoded index, words as 3 x n uint64 (floats and integers) or n x width uint32."""

    def __init__(self, key: str, column: Any, index: npt.NDArray[np.intp]) -> None:
        array = column.reshape(-1) if type(column) is np.ndarray and _FAST else None
        kind = array.dtype.kind if array is not None else ''
        self.kind = 'text'
        if array is not None and key != 'regime' and kind in 'fiu' \
                and array.dtype.itemsize <= 8:
            self.kind = 'float' if kind == 'f' else 'int'
            self.values, self.index = array, index    # taken a chunk at a time
            self.width = _FLOAT_WORDS if kind == 'f' else _INT_WORDS
            return
        if array is not None and (kind == 'b' or key == 'regime' and kind in 'iu'):
            codes, inverse = _codes(array[index])     # a few distinct values
            texts = [format_value(key, c) for c in codes.tolist()]
        else:                                         # value by value, as the node
            get = column.item if hasattr(column, 'item') else column.__getitem__
            texts = [format_value(key, get(i)) for i in index.tolist()]
            inverse = np.arange(len(texts))
        self.table, self.lens = _str_words(texts)
        self.inverse = inverse
        self.width = self.table.shape[1]

    def texts(self, rows: slice) -> tuple[npt.NDArray[Any], npt.NDArray[np.int64]]:
        if self.kind == 'float':
            return _float_texts(self.values[self.index[rows]])
        if self.kind == 'int':
            return _int_texts(self.values[self.index[rows]])
        inverse = self.inverse[rows]
        return self.table[inverse], self.lens[inverse]


def _void(buffer: Any, itemsize: int, count: int, offset: int = 0, stride: int = 1
          ) -> npt.NDArray[np.void]:
    """``count`` elements of ``itemsize`` raw bytes of ``buffer`` every ``stride`` bytes."""
    return np.ndarray((count,), dtype=np.dtype((np.void, itemsize)), buffer=buffer,
                      offset=offset, strides=(stride,))


class PatchBatchEncoder:
    """``PatchEncoder.encode`` for many samples at once (the same bytes)."""

    def __init__(self, name: str, hardware_id: str, frame_id: str) -> None:
        self.name = name
        self.hardware_id = hardware_id
        self.frame_id = frame_id

    def encode(self, t_ns: npt.ArrayLike, columns: Mapping[str, Any],
               index: npt.ArrayLike, model: str) -> list[bytes]:
        """The messages of samples ``index`` of ``columns`` with stamps ``t_ns``, one bytes
        object each (``encode_packed`` cut at its lengths)."""
        raw, lengths = self.encode_packed(t_ns, columns, index, model)
        view = memoryview(raw.data)
        ends = np.cumsum(lengths).tolist()
        return [view[a:b].tobytes() for a, b in zip([0, *ends], ends, strict=False)]

    def encode_packed(self, t_ns: npt.ArrayLike, columns: Mapping[str, Any],
                      index: npt.ArrayLike, model: str
                      ) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.int64]]:
        """The same messages back to back in one buffer (a uint8 array: ``bytes(raw)`` or
        ``raw.tobytes()`` copies it), and their lengths (int64): message k is
        ``raw[o[k]:o[k] + lengths[k]]``, ``o`` the exclusive cumulative sum of the lengths.

        Message k is ``PatchEncoder.encode(t_ns[k], columns, index[k], model)``: the values
        as the node formats them (``repr`` of floats, ``str`` of integers, regimes by name;
        other columns value by value with the node's ``format_value``)."""
        idx = np.asarray(index, dtype=np.intp).reshape(-1)
        stamps = np.asarray(t_ns, dtype=np.int64).reshape(-1)
        if stamps.size != idx.size:
            raise ValueError(f'{stamps.size} stamps for {idx.size} samples: expected one '
                             'stamp a sample')
        n = idx.size
        sec = stamps // _NS
        if n and (sec.min() < -2 ** 31 or sec.max() >= 2 ** 31):   # as the node
            bad = int(stamps[(sec < -2 ** 31) | (sec >= 2 ** 31)][0])
            struct.pack('<iI', bad // _NS, bad % _NS)               # raises struct.error
        keys = (*columns, 'model')
        values = [_Values(k, c, idx) for k, c in columns.items()]
        message = values[list(columns).index('regime')] if 'regime' in columns else None
        slots = [message, *values]
        # the fixed words before each slot's value, and the tail
        head = (CDR_LE + bytes(8) + _cdr_string(self.frame_id) + struct.pack('<I', 1)
                + bytes(4) + _cdr_string(self.name))
        count = _cdr_string(self.hardware_id) + struct.pack('<I', len(keys))
        before = [head] + [count + _cdr_string(k) for k in keys[:1] if columns] \
            + [_cdr_string(k) for k in keys[1:-1]]
        tail = (b'' if columns else count) + _cdr_string('model') + _cdr_string(model)
        trim = -(len(model.encode()) + 1) & 3         # the last string's padding: not sent
        fixed = [len(b) // 4 for b in before]
        text_width = [s.width if s is not None else 1 for s in slots]
        width = [f + 1 + w for f, w in zip(fixed, text_width, strict=True)]
        col = np.cumsum([0, *width]).tolist()         # block s: words col[s]:col[s + 1]
        exact = [w > _FLOAT_WORDS for w in text_width]     # long texts: no zeros past them
        bound = 4 * (col[-1] + len(tail) // 4)        # bytes a message takes at most
        out = np.empty(n * bound + bound, dtype=np.uint8)
        lengths = np.empty(n, dtype=np.int64)
        if not n:
            return out[:0], lengths
        rows_buf = getattr(_scratch, 'words', None)
        need = min(n, _CHUNK) * col[-1]
        if rows_buf is None or rows_buf.size < need:
            rows_buf = _scratch.words = np.empty(max(need, _CHUNK * 160), dtype=np.uint32)
        stride = 4 * col[-1]
        buf = rows_buf[:need].reshape(-1, col[-1])
        for s, b in enumerate(before):               # the fixed words (and zero padding)
            buf[:, col[s]:col[s + 1]] = 0
            buf[:, col[s]:col[s] + fixed[s]] = np.frombuffer(b, dtype='<u4')
        srcs = [_void(rows_buf, 4 * w, buf.shape[0], 4 * c0, stride)
                for w, c0 in zip(width, col, strict=False)]
        dsts = [_void(out, 4 * w, out.size - 4 * w + 1) for w in width]
        tail_v = np.frombuffer(tail, dtype=np.dtype((np.void, len(tail))))
        tail_dst = _void(out, len(tail), out.size - len(tail) + 1)
        start = 0
        for lo in range(0, n, _CHUNK):
            rows = slice(lo, min(n, lo + _CHUNK))
            c = rows.stop - lo
            buf[:c, 1] = (sec[rows] & 0xFFFFFFFF).astype(np.uint32)   # the stamp
            buf[:c, 2] = (stamps[rows] - sec[rows] * _NS).astype(np.uint32)
            offsets = []
            at = np.zeros(c, dtype=np.int64)
            for s, slot in enumerate(slots):
                offsets.append(at)
                f = col[s] + fixed[s]
                if slot is None:                      # no regime: the message text ''
                    lens = np.zeros(c, dtype=np.int64)
                    buf[:c, f + 1] = 0
                else:
                    words, lens = slot.texts(rows)
                    if words.dtype == np.uint64:      # floats, integers: 3 x c words
                        for w in range(3):
                            buf[:c, f + 1 + 2 * w:f + 3 + 2 * w] = \
                                words[w].view('<u4').reshape(c, 2)
                    else:
                        buf[:c, f + 1:f + 1 + words.shape[1]] = words
                buf[:c, f] = lens + 1
                at = at + fixed[s] + 1 + (lens + 4) // 4
            size = 4 * at + len(tail) - trim
            lengths[rows] = size
            starts = start + np.cumsum(size) - size
            # how far a message's writes reach past its end: zeros after a text, padding
            reach = max([trim] + [int((4 * (o + w) - size).max())
                                  for o, w, e in zip(offsets, width, exact, strict=True)
                                  if not e])
            spill = -(-reach // 4)
            if spill > fixed[0]:
                raise AssertionError(f'patch blocks reach {spill} words into the next')
            for s, (o, src, dst) in enumerate(zip(offsets, srcs, dsts, strict=True)):
                if exact[s]:                           # by the number of words written
                    used = (offsets[s + 1] if s + 1 < len(offsets) else at) - o
                    for w in np.unique(used).tolist():
                        sel = np.flatnonzero(used == w)
                        _void(out, 4 * w, out.size - 4 * w + 1)[starts[sel] + 4 * o[sel]] = \
                            _void(rows_buf, 4 * w, c, 4 * col[s], stride)[sel]
                else:
                    dst[starts + 4 * o] = src[:c]
            tail_dst[starts + 4 * at] = tail_v
            if spill:                                  # the heads written over
                _void(out, 4 * spill, out.size - 4 * spill + 1)[starts] = \
                    _void(rows_buf, 4 * spill, c, 0, stride)
            start += int(size.sum())
        return out[:start], lengths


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
