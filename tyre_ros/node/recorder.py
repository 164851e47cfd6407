"""Recording what ``tyre_node`` saw and said to a rosbag2 MCAP (``record.path``).

Every input as received (receive time as log time), every message published (the same CDR
bytes that went out), and ``/parameter_events`` for the node's own parameters: one event
with every value when recording starts, then one per accepted live change, written at the
moment the new values take effect, so that a replay can apply them at the same place in
the input stream. Writing goes through ``BagWriter``'s background thread and never blocks
the control path (a full queue drops and counts instead).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Final

from rcl_interfaces.msg import ParameterEvent
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

from tyre_ros.bag.qos import QosProfile
from tyre_ros.bag.writer import BagWriter

PARAMETER_EVENTS: Final[str] = '/parameter_events'
PARAMETER_EVENT_TYPE: Final[str] = 'rcl_interfaces/msg/ParameterEvent'
_NS = 1_000_000_000


class BagRecorder:
    """Records through ``BagWriter``: CDR bytes, receive time as log time."""

    def __init__(self, path: str, *, fsync: bool = False) -> None:
        self._writer = BagWriter(path, fsync=fsync)
        self.path = path
        self._writer.add_topic(PARAMETER_EVENTS, PARAMETER_EVENT_TYPE,
                               QosProfile(depth=1000, reliability='reliable'))

    def add_topic(self, topic: str, msg_type: str, qos: QoSProfile) -> None:
        reliability = ('reliable' if qos.reliability == ReliabilityPolicy.RELIABLE
                       else 'best_effort')
        self._writer.add_topic(topic, msg_type, QosProfile(depth=qos.depth,
                                                           reliability=reliability))

    def on_input(self, topic: str, raw: bytes, t_ns: int) -> None:
        """An input as received (serialized)."""
        self._writer.write(topic, raw, t_ns)

    def on_output(self, topic: str, raw: bytes, t_ns: int) -> None:
        """A published message, as the serialized bytes that were published."""
        self._writer.write(topic, raw, t_ns)

    def on_parameters(self, node: str, values: Mapping[str, Any], *, new: bool,
                      t_ns: int) -> None:
        """A ParameterEvent of ``node``: ``new`` for the start-up snapshot, else changes."""
        event = ParameterEvent()
        event.stamp.sec = t_ns // _NS
        event.stamp.nanosec = t_ns % _NS
        event.node = node
        params = [Parameter(name, value=value).to_parameter_msg()
                  for name, value in values.items()]
        if new:
            event.new_parameters = params
        else:
            event.changed_parameters = params
        self._writer.write(PARAMETER_EVENTS, serialize_message(event), t_ns)

    @property
    def dropped(self) -> int:
        return int(self._writer.dropped)

    def close(self) -> None:
        self._writer.close()
