"""Recording what ``tyre_node`` saw and said to a rosbag2 MCAP (``record.path``).

Every input as received (receive time as log time), every message published (the same CDR
bytes that went out), and ``/parameter_events`` for the node's own parameters: one event
with every value when recording starts, then one per accepted live change, written at the
moment the new values take effect, so that a replay can apply them at the same place in
the input stream. Writing goes through ``BagWriter``'s background thread and never blocks
the control path (a full queue drops and counts instead).

A disk that fails under the recording (full, EIO, the directory removed) stops the
recording, never the node: ``BagWriter`` finishes the file at its last complete chunk, the
node keeps computing and publishing, the failure is logged once as an error and
``/diagnostics`` carries it in the status ``<node>: recording`` (level ERROR, with the path
and the reason) until the node stops. Recording does not resume when space comes back:
restart the node (with a new ``record.path``) to record again.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, Final

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterEvent
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

from tyre_ros.bag.errors import BagError
from tyre_ros.bag.qos import QosProfile
from tyre_ros.bag.writer import BagWriter

PARAMETER_EVENTS: Final[str] = '/parameter_events'
PARAMETER_EVENT_TYPE: Final[str] = 'rcl_interfaces/msg/ParameterEvent'
_NS = 1_000_000_000


class BagRecorder:
    """Records through ``BagWriter``: CDR bytes, receive time as log time."""

    def __init__(self, path: str, *, fsync: bool = False,
                 log_error: Callable[[str], object] | None = None,
                 writer: BagWriter | None = None) -> None:
        self._writer = writer if writer is not None else BagWriter(path, fsync=fsync)
        self.path = path
        self._log_error = log_error
        self._failure_logged = False
        self._prev_dropped = 0
        self._prev_lost = 0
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
        """Messages dropped because the writer's queue was full (a disk too slow)."""
        return int(self._writer.dropped)

    @property
    def error(self) -> str | None:
        """Why the recording stopped, or None while it records."""
        return self._writer.error

    def status(self, name: str) -> DiagnosticStatus:
        """The ``/diagnostics`` status of the recording (logs a failure once, as an error).

        ERROR once the recording has stopped, WARN for a period in which messages were
        dropped (queue full), OK otherwise. Advances the per-period counters.
        """
        w = self._writer
        error, dropped, lost = w.error, int(w.dropped), w.lost
        new_dropped, self._prev_dropped = dropped - self._prev_dropped, dropped
        new_lost, self._prev_lost = lost - self._prev_lost, lost
        if error is not None:
            level = DiagnosticStatus.ERROR
            message = f'recording stopped: {error} ({self.path})'
            if not self._failure_logged and self._log_error is not None:
                self._failure_logged = True
                self._log_error(f'record.path={self.path!r}: {message}; the node keeps '
                                'computing and publishing, messages are no longer recorded')
        elif new_dropped:
            level = DiagnosticStatus.WARN
            message = f'{new_dropped} messages dropped (disk too slow, writer queue full)'
        else:
            level, message = DiagnosticStatus.OK, f'recording to {self.path}'
        values = [KeyValue(key='path', value=self.path),
                  KeyValue(key='file', value=str(w.file_path)),
                  KeyValue(key='state', value='stopped' if error is not None else 'recording'),
                  KeyValue(key='reason', value=error or ''),
                  KeyValue(key='messages written', value=str(w.written)),
                  KeyValue(key='dropped (queue full)', value=str(dropped)),
                  KeyValue(key='not recorded (after the failure)', value=str(lost)),
                  KeyValue(key='not recorded this period', value=str(new_dropped + new_lost))]
        return DiagnosticStatus(level=level, name=name, message=message,
                                hardware_id=self.path, values=values)

    def close(self) -> str | None:
        """Finish the recording; never raises. Returns the failure (one line), if any."""
        try:
            self._writer.close()
        except (BagError, OSError) as exc:
            return str(exc).replace('\n', ' ')
        return None
