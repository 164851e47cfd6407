"""Model results -> serialized ROS messages (``WrenchStamped``, ``DiagnosticArray``).

The node publishes the CDR bytes directly (``Publisher.publish(bytes)``): encoding with
``struct`` costs a fraction of filling a Python message and having rclpy serialize it, and
the recorder stores the very bytes that went out. The encoders live in
``tyre_ros.bag.cdr_write`` (tested against rclpy's serializer).
"""

from __future__ import annotations

import struct
from collections.abc import Mapping, Sequence
from typing import Any, Final

from tyre_ros.bag.cdr_write import (
    CDR_LE,
    SingleStatusEncoder,
    WrenchStampedEncoder,
    float64_value,
)
from tyre_ros.core.conventions import regime_text

__all__ = ['PATCH_VALUES_TYPE', 'PatchEncoder', 'PatchValuesEncoder', 'WrenchStampedEncoder',
           'float64_value', 'format_value', 'patch_value_fields', 'patch_values_prefix']

#: ``<wheel>/patch_values``: the patch as numbers (``patch.numeric``)
PATCH_VALUES_TYPE: Final[str] = 'std_msgs/msg/Float64MultiArray'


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


def patch_value_fields(columns: Sequence[str]) -> tuple[str, ...]:
    """The fields of ``<wheel>/patch_values``, in ``data`` order: ``stamp`` (the stamp of
    the wrench it belongs to, in s), then the patch columns in the order of ``<wheel>/patch``
    (``regime`` as its code: 0 adhesion ... see ``core.conventions.Regime``); no ``model``
    (a text)."""
    return ('stamp', *columns)


class PatchValuesEncoder:
    """The serialized ``<wheel>/patch_values`` (``std_msgs/Float64MultiArray``) of one wheel.

    Layout, fixed for a set of patch columns (a model switch changes it): one dimension,
    ``label`` = the field names joined by ``,`` (``patch_value_fields``), ``size`` = ``stride``
    = the number of fields, ``data_offset`` 0; ``data[i]`` is field ``i``. Every message
    carries its layout, so a recording or a plot needs nothing else. The constant part is
    encoded once per set of columns; a message costs one ``struct.pack``.
    """

    def __init__(self) -> None:
        self._encoders: dict[tuple[str, ...], tuple[bytes, struct.Struct]] = {}

    def encode(self, t_ns: int, columns: Mapping[str, Any], index: int) -> bytes:
        keys = tuple(columns)
        encoder = self._encoders.get(keys)
        if encoder is None:
            encoder = self._encoders[keys] = _multiarray_prefix(patch_value_fields(keys))
        prefix, packer = encoder
        values = [t_ns * 1e-9]
        for column in columns.values():
            values.append(float(column.item(index) if hasattr(column, 'item')
                                else column[index]))
        return prefix + packer.pack(*values)


def patch_values_prefix(columns: Sequence[str]) -> bytes:
    """The bytes of every ``<wheel>/patch_values`` with these patch columns before its
    doubles (the replay appends the values of many samples to it)."""
    return _multiarray_prefix(patch_value_fields(columns))[0]


def _multiarray_prefix(fields: Sequence[str]) -> tuple[bytes, struct.Struct]:
    """The CDR bytes of a Float64MultiArray up to its doubles, and their packer."""
    label = ','.join(fields).encode()
    n = len(fields)
    body = struct.pack('<II', 1, len(label) + 1) + label + b'\x00'
    body += b'\x00' * (-len(body) & 3)
    body += struct.pack('<IIII', n, n, 0, n)  # size, stride, data_offset, len(data)
    body += b'\x00' * (-len(body) & 7)  # doubles align to 8 (after the encapsulation)
    return CDR_LE + body, struct.Struct(f'<{n}d')
