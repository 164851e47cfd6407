"""Model results -> serialized ROS messages (``WrenchStamped``, ``DiagnosticArray``).

The node publishes the CDR bytes directly (``Publisher.publish(bytes)``): encoding with
``struct`` costs a fraction of filling a Python message and having rclpy serialize it, and
the recorder stores the very bytes that went out. The encoders live in
``tyre_ros.bag.cdr_write`` (tested against rclpy's serializer).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from tyre_ros.bag.cdr_write import WrenchStampedEncoder, diagnostic_array, float64_value
from tyre_ros.core.conventions import regime_text

__all__ = ['PatchEncoder', 'WrenchStampedEncoder', 'float64_value', 'format_value']


def format_value(key: str, value: Any) -> str:
    """A patch value as text: floats round-trip exactly (``repr``), regimes by name."""
    if key == 'regime':
        return regime_text(int(value))
    if isinstance(value, float):
        return repr(value)
    return str(value)


class PatchEncoder:
    """The serialized ``<wheel>/patch`` message of one wheel (DiagnosticArray, one status
    whose KeyValues are the patch columns plus ``model``, message = the regime)."""

    def __init__(self, name: str, hardware_id: str, frame_id: str) -> None:
        self.name = name
        self.hardware_id = hardware_id
        self.frame_id = frame_id

    def encode(self, t_ns: int, columns: Mapping[str, Any], index: int, model: str) -> bytes:
        values = []
        message = ''
        for key, column in columns.items():
            # ``item`` gives a Python scalar: its repr is much cheaper than numpy's
            value = column.item(index) if hasattr(column, 'item') else column[index]
            text = format_value(key, value)
            if key == 'regime':
                message = text
            values.append((key, text))
        values.append(('model', model))
        return diagnostic_array(t_ns, self.frame_id,
                                [(0, self.name, message, self.hardware_id, values)])
