"""Fast CDR encoding of the messages the replay tool writes, byte-identical to rclpy's
``serialize_message`` (little-endian XCDR1 as ROS 2 uses it; the tests compare the bytes).

``wrench_stamped_batch`` encodes many ``geometry_msgs/msg/WrenchStamped`` of one frame id in
one numpy pass (the layout is fixed once the frame id is: ``wrench_stamped_fields``, also
the tail of whole MCAP records built in place by ``replay.stream_output``);
``SingleStatusEncoder`` encodes the node's patch message (a
``diagnostic_msgs/msg/DiagnosticArray`` with one status and fixed keys) from pre-encoded
pieces.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

#: CDR little-endian encapsulation header
CDR_LE = b'\x00\x01\x00\x00'
_NS = 1_000_000_000


def _pad(offset: int, align: int) -> int:
    return (-offset) % align


class WrenchStampedEncoder:
    """Serialized ``geometry_msgs/msg/WrenchStamped`` of one frame id, one at a time (the
    node's per-message path: ~0.4 us, against ~7 us to fill and serialize a message)."""

    __slots__ = ('_frame', '_stamp', '_values')

    def __init__(self, frame_id: str) -> None:
        frame = frame_id.encode('utf-8') + b'\x00'
        pad = _pad(12 + len(frame), 8)
        self._frame = struct.pack('<I', len(frame)) + frame + b'\x00' * pad
        self._stamp = struct.Struct('<4siI')
        self._values = struct.Struct('<6d')

    def encode(self, t_ns: int, fx: float, fy: float, fz: float, mx: float, my: float,
               mz: float) -> bytes:
        return (self._stamp.pack(CDR_LE, t_ns // _NS, t_ns % _NS) + self._frame
                + self._values.pack(fx, fy, fz, mx, my, mz))


def float64_value(raw: bytes) -> float:
    """The value of a serialized ``std_msgs/msg/Float64`` (either endianness)."""
    if len(raw) < 12:
        raise ValueError(f'a serialized Float64 has 12 bytes, got {len(raw)}')
    return float(struct.unpack_from('<d' if raw[1] & 1 else '>d', raw, 4)[0])


def wrench_stamped_fields(frame_id: str) -> list[tuple[Any, ...]]:
    """The numpy fields of a serialized WrenchStamped of one frame id, packed (no alignment
    padding): ``encap``, ``sec``, ``nanosec``, ``len`` + ``frame`` (the frame id string),
    ``pad``, ``f`` (force x, y, z, torque x, y, z). Fields of other records may come first
    (``tyre_ros.bag.mcap_write.MESSAGE_HEAD_FIELDS``: whole MCAP Message records)."""
    frame = frame_id.encode('utf-8') + b'\x00'
    pad = _pad(12 + len(frame), 8)      # sec, nanosec, string length, string (body offsets)
    return [('encap', 'V4'), ('sec', '<i4'), ('nanosec', '<u4'), ('len', '<u4'),
            ('frame', f'V{len(frame)}'), ('pad', f'V{pad}'), ('f', '<f8', (6,))]


def wrench_stamped_constants(out: npt.NDArray[Any], frame_id: str) -> None:
    """Set the fields of ``out`` (with ``wrench_stamped_fields(frame_id)``) that do not
    change from message to message: encapsulation, frame id, padding."""
    frame = frame_id.encode('utf-8') + b'\x00'
    out['encap'] = np.frombuffer(CDR_LE, dtype='V4')[0]
    out['len'] = len(frame)
    out['frame'] = np.frombuffer(frame, dtype=f'V{len(frame)}')[0]
    if out.dtype['pad'].itemsize:
        out['pad'] = np.zeros((), dtype=out.dtype['pad'])


def wrench_stamped_values(out: npt.NDArray[Any], t_ns: npt.NDArray[np.int64],
                          values: Sequence[npt.ArrayLike]) -> None:
    """Set the stamps (from ``t_ns`` [ns]) and the six values of ``out``."""
    out['sec'] = t_ns // _NS
    out['nanosec'] = t_ns % _NS
    f = out['f']
    for k, column in enumerate(values):
        f[:, k] = np.asarray(column, dtype=np.float64)


def wrench_stamped_batch(t_ns: npt.ArrayLike, frame_id: str,
                         values: Sequence[npt.ArrayLike]) -> list[bytes]:
    """Serialized WrenchStamped messages: stamps [ns], one frame id, and the six columns
    force x, y, z, torque x, y, z."""
    stamps = np.asarray(t_ns, dtype=np.int64)
    dtype = np.dtype(wrench_stamped_fields(frame_id))
    out = np.zeros(stamps.size, dtype=dtype)
    wrench_stamped_constants(out, frame_id)
    wrench_stamped_values(out, stamps, values)
    raw = out.tobytes()
    size = dtype.itemsize
    return [raw[i:i + size] for i in range(0, len(raw), size)]


_PADS = (b'', b'\x00', b'\x00\x00', b'\x00\x00\x00')
_U32 = struct.Struct('<I').pack


class _FixedString:
    """A CDR string whose text never changes, pre-encoded for each alignment residue."""

    __slots__ = ('chunks',)

    def __init__(self, text: str) -> None:
        data = text.encode()
        body = _U32(len(data) + 1) + data + b'\x00'
        self.chunks = tuple(_PADS[-r & 3] + body for r in range(4))  # by offset % 4


class SingleStatusEncoder:
    """A serialized DiagnosticArray with one status whose name, hardware id and keys are
    fixed: the node's ``<wheel>/patch``. The fixed strings are encoded once; a message
    costs the stamp, the message text and the values (4.6 us; a plain field-by-field
    encoder, kept in the tests as the reference, takes 8.1 us for the same bytes)."""

    __slots__ = ('_frame_id', '_frame', '_name', '_hardware_id', '_keys', '_n_values')

    def __init__(self, name: str, hardware_id: str, keys: Sequence[str],
                 frame_id: str = '') -> None:
        self._name = _FixedString(name)
        self._hardware_id = _FixedString(hardware_id)
        self._keys = tuple(_FixedString(k) for k in keys)
        self._n_values = _U32(len(self._keys))
        self.frame_id = frame_id

    @property
    def frame_id(self) -> str:
        return self._frame_id

    @frame_id.setter
    def frame_id(self, value: str) -> None:
        data = value.encode()
        # after the 8-byte stamp: the frame id string, then the status count (uint32)
        off = 12 + len(data) + 1
        self._frame = (_U32(len(data) + 1) + data + b'\x00' + _PADS[-off & 3] + _U32(1),
                       (off + (-off & 3) + 4 + 1) & 3)  # residue after the level byte
        self._frame_id = value

    def encode(self, t_ns: int, level: int, message: str, values: Sequence[str]) -> bytes:
        """``values`` in the order of the keys given at construction."""
        frame, r = self._frame
        out = [CDR_LE, struct.pack('<iI', t_ns // _NS, t_ns % _NS), frame,
               bytes((level & 0xFF,)), self._name.chunks[r]]
        r = (r + len(self._name.chunks[r])) & 3
        data = message.encode()
        out += [_PADS[-r & 3], _U32(len(data) + 1), data, b'\x00']
        r = (r + (-r & 3) + 5 + len(data)) & 3
        chunk = self._hardware_id.chunks[r]
        r = (r + len(chunk)) & 3
        out += [chunk, _PADS[-r & 3], self._n_values]
        r = 0
        for key, text in zip(self._keys, values, strict=True):
            chunk = key.chunks[r]
            data = text.encode()
            # a key chunk ends on its NUL: pad to 4, then the value's length and bytes
            r = (r + len(chunk)) & 3
            out += [chunk, _PADS[-r & 3], _U32(len(data) + 1), data, b'\x00']
            r = (5 + len(data)) & 3
        return b''.join(out)
