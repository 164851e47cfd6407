"""Decoding the vehicle-stack messages from CDR bytes, without rclpy.

``nav_msgs/msg/Odometry``, ``sensor_msgs/msg/JointState`` and ``sensor_msgs/msg/Imu`` as
ROS 2 serializes them (XCDR1, either endianness; alignment relative to the first byte after
the 4-byte encapsulation header). The node decodes the bytes it receives (``raw=True``
subscriptions) and the replay decodes the bytes it recorded with these same functions, so
both see the same float64 values. A malformed message raises ``ValueError`` naming what is
wrong; the numbers themselves are not checked here (NaN stays NaN).
"""

from __future__ import annotations

import struct
from typing import NamedTuple

_HEAD = 4  #: encapsulation header size
_NS = 1_000_000_000

ODOMETRY = 'nav_msgs/msg/Odometry'
JOINT_STATE = 'sensor_msgs/msg/JointState'
IMU = 'sensor_msgs/msg/Imu'


class OdometryData(NamedTuple):
    """What the node takes from an Odometry: the stamp and the body twist (REP-105: the
    twist is in ``child_frame_id``, the base frame)."""

    stamp_ns: int
    frame_id: str
    child_frame_id: str
    vx: float
    vy: float
    yaw_rate: float


class JointStateData(NamedTuple):
    stamp_ns: int
    names: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


class ImuData(NamedTuple):
    stamp_ns: int
    frame_id: str
    ax: float
    ay: float
    az: float


def _endian(raw: bytes, what: str) -> str:
    if len(raw) < _HEAD + 12:
        raise ValueError(f'a serialized {what} has at least {_HEAD + 12} bytes, got {len(raw)}')
    kind = raw[1]
    if kind in (0x01, 0x03):
        return '<'
    if kind in (0x00, 0x02):
        return '>'
    raise ValueError(f'{what}: unknown CDR encapsulation 0x{raw[0]:02x}{raw[1]:02x}')


def _string_at(raw: bytes, end: str, pos: int, what: str) -> tuple[str, int]:
    """(text, position after it) of the CDR string whose length field is at body offset
    ``pos`` (already 4-aligned)."""
    start = _HEAD + pos
    if start + 4 > len(raw):
        raise ValueError(f'{what} truncated: {len(raw)} bytes, string at byte {start}')
    (length,) = struct.unpack_from(end + 'I', raw, start)
    stop = start + 4 + length
    if stop > len(raw):
        raise ValueError(f'{what} truncated: {len(raw)} bytes, a string of {length} bytes '
                         f'at byte {start}')
    text = raw[start + 4:stop - 1].decode('utf-8', errors='replace') if length else ''
    return text, pos + 4 + length


def decode_odometry(raw: bytes) -> OdometryData:
    """Stamp, frames and (twist.linear.x, twist.linear.y, twist.angular.z)."""
    end = _endian(raw, 'Odometry')
    sec, nanosec = struct.unpack_from(end + 'iI', raw, _HEAD)
    frame, pos = _string_at(raw, end, 8, 'Odometry')
    child, pos = _string_at(raw, end, pos + (-pos % 4), 'Odometry')
    # pose.pose (position, orientation: 7 doubles) and pose.covariance (36), then the twist
    pos += -pos % 8
    start = _HEAD + pos + 43 * 8
    if start + 48 > len(raw):
        raise ValueError(f'Odometry truncated: {len(raw)} bytes, twist at byte {start} '
                         'needs 48')
    lx, ly, _lz, _ax, _ay, az = struct.unpack_from(end + '6d', raw, start)
    return OdometryData(sec * _NS + nanosec, frame, child, lx, ly, az)


def _doubles_at(raw: bytes, end: str, pos: int, what: str,
                name: str) -> tuple[tuple[float, ...], int]:
    """(values, position after them) of the float64 sequence whose length is at ``pos``."""
    pos += -pos % 4
    start = _HEAD + pos
    if start + 4 > len(raw):
        raise ValueError(f'{what} truncated: {len(raw)} bytes, {name} at byte {start}')
    (count,) = struct.unpack_from(end + 'I', raw, start)
    pos += 4
    if not count:
        return (), pos
    pos += -pos % 8
    start = _HEAD + pos
    if start + 8 * count > len(raw):
        raise ValueError(f'{what} truncated or corrupt: {name} claims {count} values, '
                         f'{len(raw)} bytes in all')
    return struct.unpack_from(f'{end}{count}d', raw, start), pos + 8 * count


def decode_joint_state(raw: bytes) -> JointStateData:
    """Stamp, names and the position, velocity and effort sequences (lengths as sent)."""
    what = 'JointState'
    end = _endian(raw, what)
    sec, nanosec = struct.unpack_from(end + 'iI', raw, _HEAD)
    _, pos = _string_at(raw, end, 8, what)             # frame_id
    pos += -pos % 4
    if _HEAD + pos + 4 > len(raw):
        raise ValueError(f'{what} truncated: {len(raw)} bytes, name at byte {_HEAD + pos}')
    (count,) = struct.unpack_from(end + 'I', raw, _HEAD + pos)
    if count > len(raw) // 4:
        raise ValueError(f'{what}: name claims {count} elements, more than the message can '
                         'hold')
    pos += 4
    names = []
    for _ in range(count):
        pos += -pos % 4
        text, pos = _string_at(raw, end, pos, what)
        names.append(text)
    position, pos = _doubles_at(raw, end, pos, what, 'position')
    velocity, pos = _doubles_at(raw, end, pos, what, 'velocity')
    effort, pos = _doubles_at(raw, end, pos, what, 'effort')
    return JointStateData(sec * _NS + nanosec, tuple(names), position, velocity, effort)


def decode_imu(raw: bytes) -> ImuData:
    """Stamp, frame and linear acceleration."""
    end = _endian(raw, 'Imu')
    sec, nanosec = struct.unpack_from(end + 'iI', raw, _HEAD)
    frame, pos = _string_at(raw, end, 8, 'Imu')
    pos += -pos % 8
    start = _HEAD + pos + (4 + 9 + 3 + 9) * 8   # orientation, angular velocity (+ cov.)
    if start + 24 > len(raw):
        raise ValueError(f'Imu truncated: {len(raw)} bytes, linear_acceleration at byte '
                         f'{start} needs 24')
    ax, ay, az = struct.unpack_from(end + '3d', raw, start)
    return ImuData(sec * _NS + nanosec, frame, ax, ay, az)
