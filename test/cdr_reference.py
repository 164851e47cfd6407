"""A plain field-by-field CDR encoder of ``diagnostic_msgs/msg/DiagnosticArray``: the
reference that ``tyre_ros.bag.cdr_write.SingleStatusEncoder`` must match byte for byte
(rclpy's serializer leaves padding bytes uninitialised, so it cannot be compared bytewise;
this reference is checked against it field by field)."""

from __future__ import annotations

import struct
from collections.abc import Sequence

CDR_LE = b'\x00\x01\x00\x00'
_NS = 1_000_000_000
_PADS = (b'', b'\x00', b'\x00\x00', b'\x00\x00\x00')
_U32 = struct.Struct('<I').pack


def _strings(out: list[bytes], off: int, texts: Sequence[bytes]) -> int:
    """Append CDR strings (uint32 length incl. NUL, bytes, NUL) at body offset ``off``."""
    for data in texts:
        pad = -off & 3
        out.append(_PADS[pad])
        out.append(_U32(len(data) + 1))
        out.append(data)
        out.append(b'\x00')
        off += pad + 5 + len(data)
    return off


def diagnostic_array(t_ns: int, frame_id: str,
                     statuses: Sequence[tuple[int, str, str, str, Sequence[tuple[str, str]]]]
                     ) -> bytes:
    """A serialized DiagnosticArray; each status is (level, name, message, hardware_id,
    [(key, value), ...])."""
    out = [CDR_LE, struct.pack('<iI', t_ns // _NS, t_ns % _NS)]
    off = _strings(out, 8, [frame_id.encode()])
    pad = -off & 3
    out += [_PADS[pad], _U32(len(statuses))]
    off += pad + 4
    for level, name, message, hardware_id, values in statuses:
        out.append(bytes((level & 0xFF,)))
        off = _strings(out, off + 1, [name.encode(), message.encode(), hardware_id.encode()])
        pad = -off & 3
        out += [_PADS[pad], _U32(len(values))]
        off += pad + 4
        off = _strings(out, off, [x.encode() for kv in values for x in kv])
    return b''.join(out)
