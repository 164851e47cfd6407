"""Per-input options of both input modes: timeouts (``timeout.<input>``) and transient-local
subscriptions (``qos.transient_local``), for inputs that are slow, published once or
latched (a constant load, a fixed camber, a latched IMU).

``timeout.<input>`` is -1 (the default: use ``input_timeout``), 0 (never stale; with
``publish_on: all_inputs`` the input need not be refreshed once received) or a timeout in
seconds. Inputs: ``speed``, ``slip``, ``alpha``, ``fz``, ``camber`` (``inputs:
wheel_topics``) and ``odom``, ``joint_states``, ``imu`` (``inputs: vehicle``).
``qos.transient_local`` lists, comma-separated, the inputs subscribed with transient-local
durability (and reliable: DDS delivers kept samples to reliable readers only), so that a
value latched before the node started is received.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Final

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from tyre_ros.core.sync import ALL_INPUTS, InputSync
from tyre_ros.core.vehicle_sync import VEHICLE_INPUTS, effective_timeout

TIMEOUT_PREFIX: Final[str] = 'timeout.'
#: every input name that has a ``timeout.<name>`` setting
TIMEOUT_INPUTS: Final[tuple[str, ...]] = ALL_INPUTS + VEHICLE_INPUTS

__all__ = ['TIMEOUT_INPUTS', 'apply_timeouts', 'effective_timeout', 'input_qos',
           'transient_local_inputs']


def transient_local_inputs(values: Mapping[str, Any]) -> set[str]:
    """The input names listed in ``qos.transient_local`` (comma-separated)."""
    return {n.strip() for n in str(values.get('qos.transient_local', '')).split(',')
            if n.strip()}


def input_qos(base: QoSProfile, name: str, values: Mapping[str, Any]) -> QoSProfile:
    """The subscription QoS of input ``name``: ``base``, or, when listed in
    ``qos.transient_local``, transient local *and reliable*: DDS hands the samples a
    publisher kept to late-joining reliable readers only (a best-effort transient-local
    reader gets nothing), and latched publishers are reliable."""
    if name not in transient_local_inputs(values):
        return base
    return QoSProfile(depth=base.depth, history=base.history,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def apply_timeouts(values: Mapping[str, Any], sync: InputSync, vehicle: Any = None) -> None:
    """Set the per-input timeouts of the wheel-topic aligner (and of the vehicle front end,
    if any) from the settings."""
    sync.set_timeouts(values)
    if vehicle is not None:
        vehicle.set_timeouts(values)
