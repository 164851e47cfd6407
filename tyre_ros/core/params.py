"""The brush-model parameter schema and the frozen, validated ``BrushParams``.

Each parameter is declared once, as a dataclass field whose metadata carries its unit,
range and description (MODEL.md section 3 names). ROS parameter descriptors, YAML loading,
``--set`` overrides, validation and the README table all derive from this declaration.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Final

from .errors import TyreModelError


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, unit, default, allowed range and description."""

    name: str
    unit: str
    default: float
    minimum: float
    maximum: float
    description: str
    min_inclusive: bool = True
    max_inclusive: bool = True

    def range_text(self) -> str:
        """The allowed range in interval notation, e.g. ``(0, 2]``."""
        lo = '[' if self.min_inclusive else '('
        hi = ']' if self.max_inclusive else ')'
        return f'{lo}{self.minimum:g}, {self.maximum:g}{hi}'

    def check(self, value: Any, *, source: str | None = None) -> float:
        """Return ``value`` as a float, or raise ``TyreModelError`` naming what is wrong."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            if isinstance(value, str):
                try:
                    value = float(value)
                except ValueError:
                    raise TyreModelError(
                        f'value {value!r} is not a number (expected {self.unit}, '
                        f'range {self.range_text()})', source=source, key=self.name) from None
            else:
                raise TyreModelError(
                    f'value {value!r} of type {type(value).__name__} is not a number '
                    f'(expected {self.unit}, range {self.range_text()})',
                    source=source, key=self.name)
        number = float(value)
        if not math.isfinite(number):
            raise TyreModelError(f'value {number!r} is not finite', source=source,
                                 key=self.name)
        too_low = number < self.minimum or (not self.min_inclusive and number == self.minimum)
        too_high = number > self.maximum or (not self.max_inclusive and number == self.maximum)
        if too_low or too_high:
            raise TyreModelError(
                f'value {number:g} {self.unit} is outside the allowed range '
                f'{self.range_text()}', source=source, key=self.name)
        return number


def _p(default: float, unit: str, minimum: float, maximum: float, description: str, *,
       min_inclusive: bool = True, max_inclusive: bool = True) -> Any:
    spec = {'unit': unit, 'minimum': minimum, 'maximum': maximum,
            'description': description, 'min_inclusive': min_inclusive,
            'max_inclusive': max_inclusive}
    return field(default=default, metadata={'spec': spec})


@dataclass(frozen=True, kw_only=True)
class BrushParams:
    """Parameters of the Sorniotti-Vigliani anisotropic brush model (MODEL.md sections 2-3).

    Defaults describe a 205/55 R16 passenger-car tyre at a nominal load of 4 kN (see
    docs/brush_model.md for where each number comes from). Construction validates every
    value and raises ``TyreModelError`` naming the key, the value and the range; nothing is
    clamped.
    """

    unloaded_radius: float = _p(
        0.316, 'm', 0.0, 2.0, 'Unloaded radius R0 (rho1 in the paper).', min_inclusive=False)
    vertical_stiffness: float = _p(
        2.5e5, 'N/m', 0.0, 1.0e8, 'Vertical stiffness Cz: deflection = Fz/Cz.',
        min_inclusive=False)
    cpx: float = _p(
        5.0e6, 'N/m^2', 0.0, 1.0e10,
        'Longitudinal tread stiffness per unit contact length Cpx.', min_inclusive=False)
    cpy0: float = _p(
        3.5e6, 'N/m^2', 0.0, 1.0e10,
        'Lateral tread stiffness per unit contact length Cpy0 at the reference load.',
        min_inclusive=False)
    cpy_load_gradient: float = _p(
        -300.0, 'N/m^2/N', -1.0e6, 1.0e6,
        'K1: change of lateral tread stiffness with load, Cpy = Cpy0 + K1 (Fz - Fz1).')
    cpy_reference_load: float = _p(
        4000.0, 'N', 0.0, 1.0e6, 'Fz1: load at which the lateral tread stiffness is Cpy0.')
    mu_x0: float = _p(
        1.0, '-', 0.0, 5.0, 'Longitudinal friction coefficient mu_x0 at the reference load.',
        min_inclusive=False)
    mu_y0: float = _p(
        0.95, '-', 0.0, 5.0, 'Lateral friction coefficient mu_y0 at the reference load.',
        min_inclusive=False)
    mu_speed_decay: float = _p(
        0.01, 's/m', 0.0, 10.0,
        'a_mu: sliding friction falls with sliding speed, mu = mu0 / (1 + a_mu |Vs|).')
    mu_load_gradient: float = _p(
        -1.5e-5, '1/N', -1.0e-2, 1.0e-2,
        'K: change of friction with load, delta_mu = K (Fz - Fz0).')
    mu_reference_load: float = _p(
        4000.0, 'N', 0.0, 1.0e6, 'Fz0: load at which the friction coefficients are mu_x0, mu_y0.')
    carcass_stiffness_x: float = _p(
        4.0e5, 'N/m', 0.0, 1.0e9,
        'Cx: longitudinal carcass stiffness; relaxation length sigma_x = (dFx/dkappa)/Cx, at '
        'least a (dynamics only).', min_inclusive=False)
    carcass_stiffness_y: float = _p(
        1.0e5, 'N/m', 0.0, 1.0e9,
        'Cy: lateral carcass stiffness; relaxation length sigma_y = (-dFy/dtan(alpha))/Cy, at '
        'least a (dynamics only).', min_inclusive=False)

    def __post_init__(self) -> None:
        for spec in BRUSH_SCHEMA:
            object.__setattr__(self, spec.name, spec.check(getattr(self, spec.name)))

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], *, source: str | None = None,
                     base: BrushParams | None = None) -> BrushParams:
        """Build parameters from a mapping of schema names, on top of ``base`` (defaults).

        Unknown keys raise ``TyreModelError`` with the closest known name.
        """
        values = (base or cls()).as_dict()
        for key, value in mapping.items():
            if key not in values:
                raise TyreModelError(
                    f'unknown brush parameter{_suggest(str(key), values)}; known: '
                    f'{", ".join(values)}', source=source, key=str(key))
            values[key] = SCHEMA_BY_NAME[key].check(value, source=source)
        return cls(**values)

    def with_overrides(self, overrides: Iterable[str], *,
                       source: str = '--set') -> BrushParams:
        """Apply ``key=value`` strings (the CLI's ``--set``) through the same validator."""
        return BrushParams.from_mapping(parse_overrides(overrides, source=source),
                                        source=source, base=self)

    def as_dict(self) -> dict[str, float]:
        """The parameters as a plain ``{name: value}`` dict, in schema order."""
        return {spec.name: float(getattr(self, spec.name)) for spec in BRUSH_SCHEMA}


def _suggest(key: str, known: Iterable[str]) -> str:
    close = difflib.get_close_matches(key, list(known), n=1)
    return f' (did you mean {close[0]!r}?)' if close else ''


def parse_overrides(overrides: Iterable[str], *, source: str = '--set') -> dict[str, str]:
    """Split ``key=value`` strings; a malformed one raises ``TyreModelError``."""
    result: dict[str, str] = {}
    for item in overrides:
        key, sep, value = item.partition('=')
        if not sep or not key.strip():
            raise TyreModelError(f'expected key=value, got {item!r}', source=source)
        result[key.strip()] = value.strip()
    return result


def _build_schema() -> tuple[ParamSpec, ...]:
    specs = []
    for f in dataclasses.fields(BrushParams):
        meta = f.metadata['spec']
        default = f.default
        assert isinstance(default, float)
        specs.append(ParamSpec(name=f.name, default=default, **meta))
    return tuple(specs)


#: The brush parameter schema, in declaration order (derived from ``BrushParams``).
BRUSH_SCHEMA: Final[tuple[ParamSpec, ...]] = _build_schema()
SCHEMA_BY_NAME: Final[dict[str, ParamSpec]] = {spec.name: spec for spec in BRUSH_SCHEMA}


def schema_markdown(schema: Iterable[ParamSpec] = BRUSH_SCHEMA) -> str:
    """A Markdown table of the schema, for the README."""
    rows = ['| name | unit | default | range | description |', '|---|---|---|---|---|']
    for spec in schema:
        rows.append(f'| `{spec.name}` | {spec.unit} | {spec.default:g} | '
                    f'{spec.range_text()} | {spec.description} |')
    return '\n'.join(rows)
