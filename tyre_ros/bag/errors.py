"""Errors raised by the bag layer."""

from __future__ import annotations

from tyre_ros.core.errors import TyreRosError


class BagError(TyreRosError):
    """A bag (directory, .mcap, .db3 or metadata.yaml) that cannot be read or written.

    The message names the file, what is wrong and where (byte offset or record).
    """
