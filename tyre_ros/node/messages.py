"""Model results -> serialized ROS messages (``WrenchStamped``, ``DiagnosticArray``).

The node publishes the CDR bytes directly (``Publisher.publish(bytes)``): encoding with
``struct`` costs a fraction of filling a Python message and having rclpy serialize it, and
the recorder stores the very bytes that went out. The encoders live in
``tyre_ros.bag.cdr_write`` (tested against rclpy's serializer).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from tyre_ros.bag.cdr_write import SingleStatusEncoder, WrenchStampedEncoder, float64_value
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
    whose KeyValues are the patch columns plus ``model``, message = the regime).

    The fixed strings (name, hardware id, keys) are encoded once per set of columns, so a
    model switch (other columns) just adds an encoder."""

    def __init__(self, name: str, hardware_id: str, frame_id: str) -> None:
        self.name = name
        self.hardware_id = hardware_id
        self._frame_id = frame_id
        self._encoders: dict[tuple[str, ...], SingleStatusEncoder] = {}

    @property
    def frame_id(self) -> str:
        return self._frame_id

    @frame_id.setter
    def frame_id(self, value: str) -> None:
        self._frame_id = value
        for encoder in self._encoders.values():
            encoder.frame_id = value

    def encode(self, t_ns: int, columns: Mapping[str, Any], index: int, model: str) -> bytes:
        keys = tuple(columns)
        encoder = self._encoders.get(keys)
        if encoder is None:
            encoder = SingleStatusEncoder(self.name, self.hardware_id, (*keys, 'model'),
                                          self._frame_id)
            self._encoders[keys] = encoder
        texts = []
        message = ''
        for key, column in columns.items():
            # ``item`` gives a Python scalar: its repr is much cheaper than numpy's
            value = column.item(index) if hasattr(column, 'item') else column[index]
            text = format_value(key, value)
            if key == 'regime':
                message = text
            texts.append(text)
        texts.append(model)
        return encoder.encode(t_ns, 0, message, texts)
