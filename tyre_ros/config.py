"""Loading brush parameters from YAML files (a ROS params file or a plain mapping).

This is the file-format adapter around ``tyre_ros.core.params`` (the core itself stays
numpy + standard library): it parses YAML with PyYAML and hands the mapping to the core's
single validator, so a file, ``--set`` overrides and live ROS parameter changes all pass
through the same checks.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

from tyre_ros.core.errors import TyreModelError
from tyre_ros.core.params import BrushParams
from tyre_ros.core.vehicle import Vehicle, vehicle_from_document

#: Where the brush parameters sit inside a ROS params file.
BRUSH_NAMESPACE = 'brush'


def read_yaml(path: str | Path) -> Any:
    """Parse a YAML file; syntax errors become ``TyreModelError`` with file and line."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding='utf-8')
    except OSError as exc:
        raise TyreModelError(f'cannot read file: {exc.strerror}', source=source) from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(exc, 'problem', None) or str(exc)
        column = f' (column {mark.column + 1})' if mark is not None else ''
        raise TyreModelError(f'malformed YAML: {problem}{column}', source=source,
                             line=line) from None


def brush_mapping(document: Any, *, source: str) -> Mapping[str, Any]:
    """Find the brush parameters in a parsed document.

    Accepted layouts: a ROS params file (``<node>: ros__parameters: brush: {...}``, with any
    node name, including ``/**``), ``{brush: {...}}``, or a plain mapping of parameter names.
    """
    if document is None:
        return {}
    if not isinstance(document, Mapping):
        raise TyreModelError(f'expected a mapping at the top level, got '
                             f'{type(document).__name__}', source=source)
    nodes = [v for v in document.values()
             if isinstance(v, Mapping) and 'ros__parameters' in v]
    if nodes:
        if len(nodes) > 1:
            raise TyreModelError('several nodes with ros__parameters; pass a file with one',
                                 source=source)
        document = nodes[0]['ros__parameters'] or {}
        if not isinstance(document, Mapping):
            raise TyreModelError('ros__parameters is not a mapping', source=source)
        return _as_mapping(document.get(BRUSH_NAMESPACE, {}), source)
    if BRUSH_NAMESPACE in document:
        return _as_mapping(document[BRUSH_NAMESPACE], source)
    return document


def _as_mapping(value: Any, source: str) -> Mapping[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise TyreModelError(f'{BRUSH_NAMESPACE} is not a mapping', source=source,
                             key=BRUSH_NAMESPACE)
    return value


def load_brush_params(path: str | Path | None = None, overrides: Iterable[str] = (),
                      *, base: BrushParams | None = None) -> BrushParams:
    """Defaults, then the file (if any), then ``key=value`` overrides, validated once."""
    params = base or BrushParams()
    if path is not None:
        mapping = brush_mapping(read_yaml(path), source=str(path))
        params = BrushParams.from_mapping(mapping, source=str(path), base=params)
    return params.with_overrides(overrides)


def load_vehicle(path: str | Path) -> Vehicle:
    """The validated ``Vehicle`` of a YAML file: a ROS params file
    (``<node>: ros__parameters: vehicle: {...}``, e.g. ``config/vehicle.yaml``),
    ``{vehicle: {...}}`` or flat keys. Errors name the file and the key."""
    return vehicle_from_document(read_yaml(path), source=str(path))
