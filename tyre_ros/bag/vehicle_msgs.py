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


class _Cursor:
    """Reads aligned primitives from one CDR body."""

    __slots__ = ('end', 'pos', 'raw', 'what')

    def __init__(self, raw: bytes, endian: str, what: str) -> None:
        self.raw = raw
        self.pos = 0
        self.end = endian
        self.what = what

    def _need(self, offset: int, size: int) -> int:
        start = _HEAD + offset
        if start + size > len(self.raw):
            raise ValueError(f'{self.what} truncated: {len(self.raw)} bytes, field at byte '
                             f'{start} needs {size}')
        return start

    def u32(self) -> int:
        pos = self.pos + (-self.pos % 4)
        start = self._need(pos, 4)
        self.pos = pos + 4
        return int(struct.unpack_from(self.end + 'I', self.raw, start)[0])

    def i32(self) -> int:
        pos = self.pos + (-self.pos % 4)
        start = self._need(pos, 4)
        self.pos = pos + 4
        return int(struct.unpack_from(self.end + 'i', self.raw, start)[0])

    def doubles(self, count: int) -> tuple[float, ...]:
        if not count:
            return ()
        pos = self.pos + (-self.pos % 8)
        start = self._need(pos, 8 * count)
        self.pos = pos + 8 * count
        return struct.unpack_from(f'{self.end}{count}d', self.raw, start)

    def skip_doubles(self, count: int) -> None:
        pos = self.pos + (-self.pos % 8)
        self._need(pos, 8 * count)
        self.pos = pos + 8 * count

    def string(self) -> str:
        length = self.u32()
        start = self._need(self.pos, length)
        self.pos += length
        if length == 0:
            return ''
        return self.raw[start:start + length - 1].decode('utf-8', errors='replace')

    def stamp(self) -> int:
        sec = self.i32()
        nanosec = self.u32()
        return sec * _NS + nanosec

    def sequence_length(self, limit: int, name: str) -> int:
        count = self.u32()
        if count > limit:
            raise ValueError(f'{self.what}: {name} claims {count} elements, more than the '
                             f'{limit} the message can hold')
        return count


def decode_odometry(raw: bytes) -> OdometryData:
    """Stamp, frames and (twist.linear.x, twist.linear.y, twist.angular.z)."""
    c = _Cursor(raw, _endian(raw, 'Odometry'), 'Odometry')
    stamp = c.stamp()
    frame = c.string()
    child = c.string()
    c.skip_doubles(7 + 36)            # pose.pose (position, orientation), pose.covariance
    lx, ly, _lz, _ax, _ay, az = c.doubles(6)
    return OdometryData(stamp, frame, child, lx, ly, az)


def decode_joint_state(raw: bytes) -> JointStateData:
    """Stamp, names and the position, velocity and effort sequences (lengths as sent)."""
    c = _Cursor(raw, _endian(raw, 'JointState'), 'JointState')
    stamp = c.stamp()
    c.string()                         # frame_id
    limit = len(raw)
    names = tuple(c.string() for _ in range(c.sequence_length(limit // 4, 'name')))
    position = c.doubles(c.sequence_length(limit // 8, 'position'))
    velocity = c.doubles(c.sequence_length(limit // 8, 'velocity'))
    effort = c.doubles(c.sequence_length(limit // 8, 'effort'))
    return JointStateData(stamp, names, position, velocity, effort)


def decode_imu(raw: bytes) -> ImuData:
    """Stamp, frame and linear acceleration."""
    c = _Cursor(raw, _endian(raw, 'Imu'), 'Imu')
    stamp = c.stamp()
    frame = c.string()
    c.skip_doubles(4 + 9 + 3 + 9)      # orientation (+cov), angular velocity (+cov)
    ax, ay, az = c.doubles(3)
    return ImuData(stamp, frame, ax, ay, az)
