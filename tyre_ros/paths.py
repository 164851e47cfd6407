"""Where a ``.tir`` property file named by a parameter or an option is (a pure function).

``resolve_tir_path`` accepts, as ROS users write them:

* ``package://<package>/<path>``: under the package's share directory (ament index;
  ``package://tyre_ros/config/tyres/...`` also in a source checkout without an install);
* an absolute path (``~`` is expanded): that file;
* a relative path: next to the params file(s) the node was started with (the last
  ``--params-file`` first, as the last one wins in rcl), then the current directory.

The first candidate that is a file is returned. When none is, the ``TyreModelError`` lists
every place looked at, in order.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Final

from tyre_ros.core.errors import TyreModelError

PACKAGE_SCHEME: Final[str] = 'package://'
_REPO: Final[Path] = Path(__file__).resolve().parents[1]


def _share_directory(package: str) -> Path | None:
    """The share directory of ``package`` in the ament index, or None."""
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(package))
    except (PackageNotFoundError, ValueError):
        return None


def tir_candidates(path: str, params_files: Sequence[str | os.PathLike[str]] = (), *,
                   cwd: str | os.PathLike[str] | None = None,
                   share: Callable[[str], Path | None] = _share_directory
                   ) -> list[Path | str]:
    """Every place ``path`` may be, in the order ``resolve_tir_path`` tries them; a ``str``
    entry is a place that could not be looked at (a package the ament index does not know)."""
    if path.startswith(PACKAGE_SCHEME):
        package, _, rest = path[len(PACKAGE_SCHEME):].partition('/')
        out: list[Path | str] = []
        directory = share(package) if package else None
        if directory is not None:
            out.append(directory / rest)
        else:
            out.append(f'package {package!r} (not in the ament index, AMENT_PREFIX_PATH)')
        if package == 'tyre_ros':  # a source checkout, not installed
            out.append(_REPO / rest)
        return out
    expanded = Path(path).expanduser()
    if expanded.is_absolute():
        return [expanded]
    here = Path.cwd() if cwd is None else Path(cwd)
    out = [(here / p).resolve().parent / expanded for p in reversed(params_files)]
    out.append(here / expanded)
    unique: list[Path | str] = []
    for candidate in out:
        if candidate not in unique:
            unique.append(candidate)
    return unique


def resolve_tir_path(path: str, params_files: Sequence[str | os.PathLike[str]] = (), *,
                     key: str = 'magic_formula.tir_file',
                     cwd: str | os.PathLike[str] | None = None,
                     share: Callable[[str], Path | None] = _share_directory) -> Path:
    """The file ``path`` names (see the module text); ``TyreModelError`` naming ``key``, the
    value and every place looked at when there is none."""
    if not path:
        raise TyreModelError('no .tir file given (empty path)', key=key)
    candidates = tir_candidates(path, params_files, cwd=cwd, share=share)
    for candidate in candidates:
        if isinstance(candidate, Path) and candidate.is_file():
            return candidate
    looked = '; '.join(str(c) for c in candidates)
    raise TyreModelError(f'file {path!r} not found; looked in: {looked}', key=key)
