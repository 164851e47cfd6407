"""What the command-line tools share: building a model from files and options, checking
output paths before the work, stopping on a signal, and reporting skipped bag data."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO, TypeVar

from tyre_ros.config import load_brush_params
from tyre_ros.core.errors import TyreModelError, TyreRosError
from tyre_ros.core.models import MODEL_KINDS, TyreModel
from tyre_ros.node.stop import StopRequest as StopRequest  # re-exported for the tools

T = TypeVar('T')


def add_model_options(parser: argparse.ArgumentParser) -> None:
    """``--model``, ``--params``, ``--set`` and ``--tir``, the same for every tool."""
    group = parser.add_argument_group('model')
    group.add_argument('--model', choices=MODEL_KINDS, default='brush',
                       help='tyre model (default: %(default)s)')
    group.add_argument('--params', metavar='FILE.yaml',
                       help='brush parameters: a ROS params file (tyre_node: ros__parameters: '
                            'brush: ...) or a plain mapping; defaults otherwise')
    group.add_argument('--set', dest='overrides', metavar='KEY=VALUE', action='append',
                       default=[], help='override one brush parameter (repeatable)')
    group.add_argument('--tir', metavar='FILE.tir',
                       help='property file for --model magic_formula: a path (absolute or '
                            'relative to the current directory) or package://tyre_ros/...')


def add_strict_option(parser: argparse.ArgumentParser) -> None:
    """``--strict``: any skipped (unreadable) part of the bag is an error (exit 1)."""
    parser.add_argument('--strict', action='store_true',
                        help='fail (exit 1) when any part of the bag is unreadable, instead '
                             'of skipping it with a warning')


def guarded_file(path: str | None, load: Callable[[], T]) -> T:
    """``load()``, with the failures of a hostile text file as one-line ``TyreModelError``s
    naming ``path`` (not UTF-8, nested beyond the parser's recursion limit)."""
    try:
        return load()
    except UnicodeDecodeError as exc:
        raise TyreModelError(f'not UTF-8 text (undecodable byte at offset {exc.start}); save '
                             'it as UTF-8', source=path) from None
    except RecursionError:
        raise TyreModelError('nested too deeply to parse', source=path) from None


def build_model(kind: str, params_file: str | None = None, overrides: Sequence[str] = (),
                tir_file: str | None = None) -> TyreModel:
    """A validated ``TyreModel`` from the tools' options; errors name file, key and value."""
    brush = guarded_file(params_file, lambda: load_brush_params(params_file, overrides))
    tyre = None
    if kind == 'magic_formula':
        if not tir_file:
            raise TyreModelError('--model magic_formula needs --tir FILE.tir', key='--tir')
        from tyre_ros.core.tir import load_tir
        from tyre_ros.paths import resolve_tir_path
        tyre = guarded_file(tir_file,
                            lambda: load_tir(resolve_tir_path(tir_file, key='--tir')))
    return TyreModel(kind=kind, brush=brush, tyre=tyre)


def model_from_args(args: argparse.Namespace) -> TyreModel:
    return build_model(args.model, args.params, args.overrides, args.tir)


# -- output paths -------------------------------------------------------------------------
def check_writable_file(path: str | os.PathLike[str], option: str) -> None:
    """Fail now (``TyreRosError`` naming the option and path) when ``path`` cannot be written
    as a file, rather than after the work. An existing file is left as it is; a file this
    check creates is removed again."""
    target = Path(path)
    if target.is_dir():
        raise TyreRosError(f'{option} {path}: is a directory')
    existed = os.path.lexists(target)
    if existed and not target.is_file():
        return  # /dev/stdout, a FIFO: opened when written, not probed (a probe would block)
    try:
        with open(target, 'ab'):
            pass
    except OSError as exc:
        raise TyreRosError(f'{option} {path}: cannot write: {exc.strerror}') from None
    if not existed:
        try:
            target.unlink()
        except OSError:
            pass


def check_writable_dir(path: str | os.PathLike[str], option: str) -> None:
    """Fail now when the output directory ``path`` cannot be created and written (it must not
    exist, or be an empty directory)."""
    target = Path(path)
    if target.exists() and (not target.is_dir() or any(target.iterdir())):
        raise TyreRosError(f'{option} {path}: already exists and is not an empty directory')
    parent = target if target.is_dir() else target.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    probe = parent / f'.tyre_ros_write_test_{os.getpid()}'
    try:
        probe.mkdir()
        probe.rmdir()
    except OSError as exc:
        raise TyreRosError(f'{option} {path}: cannot write in {parent}: {exc.strerror}') from None


# -- reporting skipped bag data -----------------------------------------------------------
def report_skips(bag: Any, tool: str, strict: bool, err: TextIO | None = None) -> int:
    """What ``bag`` skipped, on stderr: one warning line with the totals and one line per
    skipped part; with ``strict`` a single error line instead. Returns the exit status the
    tool should give for it: 1 when ``strict`` and anything was skipped, else 0."""
    err = err or sys.stderr
    summary = bag.skip_summary()
    if not summary:
        return 0
    if strict:
        first = bag.skips[0]
        print(f'tyre-ros {tool}: error: --strict: skipped {summary}; first: {first.text()}',
              file=err)
        return 1
    print(f'tyre-ros {tool}: warning: skipped {summary}', file=err)
    for item in bag.skips:
        print(f'  skipped: {item.text()}', file=err)
    return 0
