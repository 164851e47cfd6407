"""What the command-line tools share: building a model from files and options."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from tyre_ros.config import load_brush_params
from tyre_ros.core.errors import TyreModelError
from tyre_ros.core.models import MODEL_KINDS, TyreModel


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
                       help='property file for --model magic_formula')


def build_model(kind: str, params_file: str | None = None, overrides: Sequence[str] = (),
                tir_file: str | None = None) -> TyreModel:
    """A validated ``TyreModel`` from the tools' options; errors name file, key and value."""
    brush = load_brush_params(params_file, overrides)
    tyre = None
    if kind == 'magic_formula':
        if not tir_file:
            raise TyreModelError('--model magic_formula needs --tir FILE.tir', key='--tir')
        from tyre_ros.core.tir import load_tir
        tyre = load_tir(tir_file)
    return TyreModel(kind=kind, brush=brush, tyre=tyre)


def model_from_args(args: argparse.Namespace) -> TyreModel:
    return build_model(args.model, args.params, args.overrides, args.tir)
