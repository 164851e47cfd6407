"""Model results -> ROS messages (``WrenchStamped``, ``DiagnosticArray`` patch state).

Messages are created once per wheel and refilled in place (publishing serialises them at
once, so reuse is safe). Every float field is assigned a Python ``float``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped

from tyre_ros.core.conventions import regime_text

_NS = 1_000_000_000


def new_wrench(frame_id: str) -> WrenchStamped:
    """An empty ``WrenchStamped`` with its frame id."""
    msg = WrenchStamped()
    msg.header.frame_id = frame_id
    return msg


def fill_wrench(msg: WrenchStamped, t_ns: int, fx: float, fy: float, fz: float,
                mx: float, my: float, mz: float) -> WrenchStamped:
    """Set stamp (ns of the node clock) and the ISO-W force/torque at the contact point."""
    stamp = msg.header.stamp
    stamp.sec = t_ns // _NS
    stamp.nanosec = t_ns % _NS
    force = msg.wrench.force
    force.x = fx
    force.y = fy
    force.z = fz
    torque = msg.wrench.torque
    torque.x = mx
    torque.y = my
    torque.z = mz
    return msg


def format_value(key: str, value: Any) -> str:
    """A patch value as text: floats round-trip exactly (``repr``), regimes by name."""
    if key == 'regime':
        return regime_text(int(value))
    if isinstance(value, float):
        return repr(value)
    return str(value)


class PatchMessage:
    """The ``<wheel>/patch`` message of one wheel, refilled in place."""

    def __init__(self, name: str, hardware_id: str, frame_id: str) -> None:
        self.msg = DiagnosticArray()
        self.msg.header.frame_id = frame_id
        self.status = DiagnosticStatus(level=DiagnosticStatus.OK, name=name,
                                       hardware_id=hardware_id)
        self.msg.status = [self.status]
        self._keys: tuple[str, ...] = ()
        self._values: list[KeyValue] = []

    def fill(self, t_ns: int, columns: Mapping[str, Any], index: int,
             model: str) -> DiagnosticArray:
        """Set the stamp and one KeyValue per patch column (sample ``index``) plus ``model``."""
        keys = tuple(columns)
        if keys != self._keys:
            self._keys = keys
            self._values = [KeyValue(key=k) for k in keys] + [KeyValue(key='model')]
            self.status.values = self._values
        message = ''
        for kv, key in zip(self._values, keys, strict=False):
            column = columns[key]
            # ``item`` gives a Python scalar: its repr is much cheaper than numpy's
            value = column.item(index) if hasattr(column, 'item') else column[index]
            kv.value = text = format_value(key, value)
            if key == 'regime':
                message = text
        self._values[-1].value = model
        self.status.message = message
        stamp = self.msg.header.stamp
        stamp.sec = t_ns // _NS
        stamp.nanosec = t_ns % _NS
        return self.msg

    def set_frame_id(self, frame_id: str) -> None:
        """Change the header frame id (live ``frame_id_template`` changes)."""
        self.msg.header.frame_id = frame_id
