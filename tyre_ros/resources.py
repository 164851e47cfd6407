"""Where the package's shared files are: the installed share directory (colcon, ament
index) or, in a source checkout, the repository."""

from __future__ import annotations

from pathlib import Path

PACKAGE = 'tyre_ros'
_REPO = Path(__file__).resolve().parents[1]


def share_file(relative: str) -> Path:
    """``config/tyre_node.yaml`` etc. from ``share/tyre_ros``, else from the checkout."""
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )
        try:
            candidate = Path(get_package_share_directory(PACKAGE)) / relative
            if candidate.exists():
                return candidate
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    return _REPO / relative
