"""The vehicle description and the wheel kinematics: body motion in, per-wheel states out.

``Vehicle`` is the frozen, validated description (MODEL.md section 8): mass, CG, wheel
positions, effective rolling radii, the JointState names of the spin and steer joints and
the front axle's share of the roll stiffness. Each field is declared once, with its kind,
unit, default, range and description; ``VEHICLE_SCHEMA`` (ROS parameters ``vehicle.<name>``,
YAML loading, the docs table) derives from that declaration. The defaults describe the
mid-size car of ``config/vehicle.yaml``.

``wheel_states`` turns the body twist (REP-103 base axes: x forward, y left, z up), the
wheel spin speeds, the road-wheel steer angles and the body accelerations into what the
tyre models take (ISO-W wheel axes, MODEL.md section 1): ``vx``, ``slip``, ``alpha`` and
``fz`` per wheel, with a per-wheel ``status``. One numpy code path serves a single sample
(the node) and millions (the replay); each element is computed by the same sequence of
operations either way, so the two agree bit for bit (a test holds them to it).

Kinematics of wheel i at (x_i, y_i), steer delta_i, yaw rate r:

* wheel-centre velocity in the base frame: ``v_xi = vx - r y_i``, ``v_yi = vy + r x_i``;
* in the wheel frame: ``Vx = cos(d) v_xi + sin(d) v_yi``, ``Vy = -sin(d) v_xi + cos(d) v_yi``;
* ``slip = (omega R_e - Vx) / D`` and ``alpha = atan(Vy / D)``, where the denominator is
  ``D = |Vx|`` for ``|Vx| >= v_min`` and ``D = (Vx^2 + v_min^2) / (2 v_min)`` below it
  (``v_min`` = ``min_speed``): equal in value and slope at ``|Vx| = v_min``, never below
  ``v_min / 2``, so slip and slip angle are finite and continuous down to standstill.

Loads, quasi-static, on a rigid body: the resultant of gravity and the d'Alembert force
``-m a`` at the CG meets the road at the centre of pressure
``p = (cg_x - ax h / g, cg_y - ay h / g)``; the loads are ``m g w_i`` with weights
``w_i >= 0`` that sum to 1 and whose centroid ``sum w_i (x_i, y_i)`` is ``p``. That is the
static lever rule plus the longitudinal transfer ``m ax h / L`` and the lateral transfer
``m ay h``. For a car (two axles of two wheels) the one remaining freedom is fixed by
``roll_stiffness_front_share``: the front axle takes that share of ``m ay h``. A wheel whose
weight would be negative is airborne (load 0) and the others carry the vehicle with the same
three equilibrium equations (a car on three wheels is statically determinate); if even that
fails the vehicle is tipping over (``p`` outside the support polygon): the loads are those
of the nearest point of the polygon and ``tipping`` is set. The loads always sum to ``m g``.
``docs/vehicle.md`` has the derivation, the supported layouts and the limits.

YAML files are read by the adapter ``tyre_ros.config.load_vehicle`` (the core does not
import yaml); it hands the parsed document to ``vehicle_from_document``.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Final, NamedTuple

import numpy as np
import numpy.typing as npt

from .conventions import Status, status_text
from .errors import TyreModelError
from .params import ParamSpec

FloatArray = npt.NDArray[np.float64]
ArrayLike = npt.ArrayLike

#: Prefix of the vehicle parameters on the node (``vehicle.mass`` ...).
VEHICLE_PREFIX: Final[str] = 'vehicle.'
#: The kinds of value a vehicle parameter can hold (they map onto ROS parameter types).
PARAM_KINDS: Final[tuple[str, ...]] = ('string', 'double', 'string_array', 'double_array')
#: Wheels whose x differ by at most this much [m] are on one axle.
AXLE_TOLERANCE: Final[float] = 0.01
#: The largest number of wheels a vehicle may have.
MAX_WHEELS: Final[int] = 32
#: A steer angle must be strictly smaller than this in magnitude [rad] (90 deg).
STEER_LIMIT: Final[float] = 0.5 * math.pi
#: Standard gravity [m/s^2] (the default of ``Vehicle.gravity``).
STANDARD_GRAVITY: Final[float] = 9.80665
#: Samples per chunk of a large vectorised call (4 wheels: 8192 values per temporary).
CHUNK_ROWS: Final[int] = 2048
#: Load weights above -WEIGHT_EPS are rounding, not a lifted wheel.
WEIGHT_EPS: Final[float] = 1e-12
#: Centre-of-pressure residual [m] above which the loads cannot balance the moments.
TIPPING_EPS: Final[float] = 1e-9

_NAME_RE: Final = re.compile(r'[A-Za-z_][A-Za-z0-9_]*\Z')


@dataclass(frozen=True)
class VehicleParam:
    """One vehicle parameter: name, kind, unit, default, allowed range and description.

    ``kind`` is one of ``PARAM_KINDS``; the range applies to a ``double`` and to every
    element of a ``double_array``. The ROS parameter is ``vehicle.<name>`` (``ros_name``).
    """

    name: str
    kind: str
    unit: str
    default: str | float | tuple[str, ...] | tuple[float, ...]
    description: str
    minimum: float = -math.inf
    maximum: float = math.inf
    min_inclusive: bool = True
    max_inclusive: bool = True

    @property
    def ros_name(self) -> str:
        """The node's parameter name, ``vehicle.<name>``."""
        return VEHICLE_PREFIX + self.name

    @property
    def is_array(self) -> bool:
        return self.kind.endswith('_array')

    def range_text(self) -> str:
        """The allowed range in interval notation, or ``''`` for strings."""
        if self.kind.startswith('string'):
            return ''
        return self._spec(self.name).range_text()

    def default_text(self) -> str:
        """The default as a short text (for the docs table)."""
        value = self.default
        if isinstance(value, tuple):
            return '[' + ', '.join(f'{v:g}' if isinstance(v, float) else repr(v)
                                   for v in value) + ']'
        return f'{value:g}' if isinstance(value, float) else repr(value)

    def _spec(self, key: str) -> ParamSpec:
        return ParamSpec(name=key, unit=self.unit, default=0.0, minimum=self.minimum,
                         maximum=self.maximum, description=self.description,
                         min_inclusive=self.min_inclusive, max_inclusive=self.max_inclusive)

    def check(self, value: Any, *, source: str | None = None,
              prefix: str = '') -> str | float | tuple[str, ...] | tuple[float, ...]:
        """``value`` converted to this parameter's kind, or ``TyreModelError`` naming the key
        (``prefix + name``, with ``[i]`` for an array element), the value and the rule."""
        key = prefix + self.name
        if self.kind == 'string':
            if not isinstance(value, str):
                raise TyreModelError(f'value {value!r} of type {type(value).__name__} is not '
                                     'a string', source=source, key=key)
            return value
        if self.kind == 'double':
            return self._spec(key).check(value, source=source)
        if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, '__iter__') or (
                isinstance(value, np.ndarray) and value.ndim != 1):
            raise TyreModelError(f'value {value!r} is not a list (expected a list of '
                                 f'{self.kind.split("_")[0]}s)', source=source, key=key)
        value = value.tolist() if isinstance(value, np.ndarray) else list(value)
        if self.kind == 'string_array':
            for i, item in enumerate(value):
                if not isinstance(item, str):
                    raise TyreModelError(f'value {item!r} of type {type(item).__name__} is '
                                         'not a string', source=source, key=f'{key}[{i}]')
            return tuple(value)
        return tuple(self._spec(f'{key}[{i}]').check(item, source=source)
                     for i, item in enumerate(value))


def _v(kind: str, unit: str, default: Any, description: str, *,
       minimum: float = -math.inf, maximum: float = math.inf, min_inclusive: bool = True,
       max_inclusive: bool = True) -> Any:
    spec = {'kind': kind, 'unit': unit, 'description': description, 'minimum': minimum,
            'maximum': maximum, 'min_inclusive': min_inclusive, 'max_inclusive': max_inclusive}
    return field(default=default, metadata={'spec': spec})


class _Layout:
    """Derived, per-vehicle constants of the load computation (built once, cached)."""

    def __init__(self, vehicle: Vehicle) -> None:
        n = len(vehicle.wheels)
        self.n = n
        self.x = np.array(vehicle.wheel_x, dtype=np.float64)
        self.y = np.array(vehicle.wheel_y, dtype=np.float64)
        self.radius = np.array(vehicle.wheel_radius, dtype=np.float64)
        self.axles = _group_axles(vehicle.wheel_x)
        self.collinear = _collinear(self.x, self.y)
        far = int(np.argmax((self.x - self.x[0]) ** 2 + (self.y - self.y[0]) ** 2))
        dx, dy = self.x[far] - self.x[0], self.y[far] - self.y[0]
        norm = math.hypot(dx, dy)
        self.line = (float(self.x[0]), float(self.y[0]), float(dx / norm), float(dy / norm))
        self.h_over_g = vehicle.cg_height / vehicle.gravity
        self.weight = vehicle.mass * vehicle.gravity
        self._solvers: dict[int, tuple[FloatArray, FloatArray, FloatArray]] = {}
        self.full_mask = (1 << n) - 1
        self.car = len(self.axles) == 2 and all(len(a) == 2 for a in self.axles)
        if self.car:
            self.nominal = self._car_nominal(vehicle)
        else:
            self.nominal = self.solver(self.full_mask)

    def _car_nominal(self, vehicle: Vehicle) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Two axles of two wheels: sum w = 1, centroid = p, and the front axle's roll moment
        about the CG line, sum_front (y_i - cg_y) w_i = share (p_y - cg_y)."""
        front = np.zeros(self.n)
        front[list(self.axles[0])] = 1.0
        share, cg_y = vehicle.roll_stiffness_front_share, vehicle.cg_y
        matrix = np.vstack([np.ones(self.n), self.x, self.y, front * (self.y - cg_y)])
        inverse = np.linalg.inv(matrix)
        c0 = inverse @ np.array([1.0, 0.0, 0.0, -share * cg_y])
        cx = inverse @ np.array([0.0, 1.0, 0.0, 0.0])
        cy = inverse @ np.array([0.0, 0.0, 1.0, share])
        return c0, cx, cy

    def solver(self, mask: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Weights on the wheels of ``mask`` (bit i = wheel i carries load), affine in p:
        ``w = c0 + cx p_x + cy p_y``. They sum to 1; their centroid is p or, if p is not in
        the affine hull of those wheels, its projection; among several such weights, the
        smallest (a rigid body on equal springs). Inactive wheels get exactly 0."""
        cached = self._solvers.get(mask)
        if cached is not None:
            return cached
        n = self.n
        active = np.array([(mask >> i) & 1 for i in range(n)], dtype=np.float64)
        c0, cx, cy = np.zeros(n), np.zeros(n), np.zeros(n)
        if int(active.sum()) == 1:
            c0[int(np.argmax(active))] = 1.0
        else:
            # KKT system of: minimise |Q w - p|^2 subject to sum(w) = 1, w_i = 0 if inactive
            xa, ya = self.x * active, self.y * active
            kkt = np.zeros((n + 1, n + 1))
            kkt[:n, :n] = 2.0 * (np.outer(xa, xa) + np.outer(ya, ya))
            kkt[:n, :n] += np.diag(1.0 - active)
            kkt[:n, n] = active
            kkt[n, :n] = active
            inverse = np.linalg.pinv(kkt, rcond=1e-10)
            c0 = inverse[:n, n] * active
            cx = (inverse[:n, :n] @ (2.0 * xa)) * active
            cy = (inverse[:n, :n] @ (2.0 * ya)) * active
        result = (c0, cx, cy)
        self._solvers[mask] = result
        return result


def _group_axles(wheel_x: Sequence[float]) -> tuple[tuple[int, ...], ...]:
    """Wheel indices per axle, front (largest x) first; an axle is a run of wheels whose
    consecutive x (sorted) differ by at most ``AXLE_TOLERANCE``."""
    order = sorted(range(len(wheel_x)), key=lambda i: -wheel_x[i])
    axles: list[list[int]] = []
    for i in order:
        if axles and wheel_x[axles[-1][-1]] - wheel_x[i] <= AXLE_TOLERANCE:
            axles[-1].append(i)
        else:
            axles.append([i])
    return tuple(tuple(sorted(a)) for a in axles)


def _collinear(x: FloatArray, y: FloatArray) -> bool:
    """True when every wheel lies on one straight line (a single-track layout)."""
    dx, dy = x - x[0], y - y[0]
    far = int(np.argmax(dx * dx + dy * dy))
    cross = dx[far] * dy - dy[far] * dx
    scale = dx[far] ** 2 + dy[far] ** 2
    return bool(np.all(np.abs(cross) <= 1e-9 * scale))


def _hull(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Convex hull, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted(set(points))

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    upper: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


@dataclass(frozen=True)
class Vehicle:
    """A vehicle as the kinematics need it (MODEL.md section 8); see ``docs/vehicle.md``.

    Positions are in the base frame (REP-103: x forward, y left, z up), whose origin is on
    the road plane (like Autoware's ``base_link``, the rear-axle centre on the ground), so
    ``cg_height`` is the CG height above the road. Parallel arrays describe the wheels, in
    the order of ``wheels``. Construction validates the whole description and raises
    ``TyreModelError`` naming the key; nothing is clamped. The defaults are the mid-size car
    of ``config/vehicle.yaml``.
    """

    base_frame: str = _v(
        'string', '-', 'base_link',
        'Frame of the odometry twist and of the wheel positions (REP-105 base frame; its '
        'origin on the road plane).')
    mass: float = _v('double', 'kg', 1500.0, 'Vehicle mass m, as driven (with occupants).',
                     minimum=0.0, maximum=1.0e6, min_inclusive=False)
    cg_x: float = _v('double', 'm', 1.58,
                     'Centre of gravity, x in the base frame (must lie inside the wheelbase).',
                     minimum=-100.0, maximum=100.0)
    cg_y: float = _v('double', 'm', 0.0,
                     'Centre of gravity, y in the base frame (must lie inside the track).',
                     minimum=-100.0, maximum=100.0)
    cg_height: float = _v('double', 'm', 0.55,
                          'Height h of the centre of gravity above the road.',
                          minimum=0.0, maximum=100.0)
    wheels: tuple[str, ...] = _v(
        'string_array', '-', ('fl', 'fr', 'rl', 'rr'),
        'Wheel names (unique; letters, digits, _), the order of every per-wheel array.')
    wheel_x: tuple[float, ...] = _v(
        'double_array', 'm', (2.637, 2.637, 0.0, 0.0),
        'Wheel centres, x in the base frame; wheels with equal x (within 0.01 m) form an '
        'axle.', minimum=-100.0, maximum=100.0)
    wheel_y: tuple[float, ...] = _v(
        'double_array', 'm', (0.775, -0.775, 0.775, -0.775),
        'Wheel centres, y in the base frame (left > 0).', minimum=-100.0, maximum=100.0)
    wheel_radius: tuple[float, ...] = _v(
        'double_array', 'm', (0.31, 0.31, 0.31, 0.31),
        'Effective rolling radius R_e of each wheel: ground speed per unit spin speed.',
        minimum=0.0, maximum=5.0, min_inclusive=False)
    wheel_joints: tuple[str, ...] = _v(
        'string_array', '-',
        ('front_left_wheel_joint', 'front_right_wheel_joint', 'rear_left_wheel_joint',
         'rear_right_wheel_joint'),
        'JointState names of the wheel spin joints (velocity in rad/s, positive rolling '
        'forward).')
    steer_joints: tuple[str, ...] = _v(
        'string_array', '-', ('front_left_steer_joint', 'front_right_steer_joint', '', ''),
        "JointState names of the road-wheel steer joints (position in rad, positive turns "
        "the wheel to the left); '' for an unsteered wheel.")
    roll_stiffness_front_share: float = _v(
        'double', '-', 0.6,
        "Front axle's share of the lateral load transfer m ay h (two-axle, four-wheel "
        'layouts; other layouts are statically determinate or use equal springs).',
        minimum=0.0, maximum=1.0)
    min_speed: float = _v(
        'double', 'm/s', 1.0,
        'v_min of the low-speed rule: below it the slip denominator abs(Vx) becomes '
        '(Vx^2 + v_min^2)/(2 v_min).', minimum=0.0, maximum=10.0, min_inclusive=False)
    gravity: float = _v('double', 'm/s^2', STANDARD_GRAVITY, 'Gravitational acceleration g.',
                        minimum=0.0, maximum=100.0, min_inclusive=False)
    #: Derived constants of the load computation, set per instance in ``__post_init__``
    #: (not a dataclass field: not compared, hashed, printed or returned by ``asdict``).
    _layout: ClassVar[_Layout]

    def __post_init__(self) -> None:
        for spec in VEHICLE_SCHEMA:
            object.__setattr__(self, spec.name, spec.check(getattr(self, spec.name)))
        self._validate()
        object.__setattr__(self, '_layout', _Layout(self))

    def _validate(self) -> None:
        n = len(self.wheels)
        if n == 0:
            raise TyreModelError('the wheel list is empty', key='wheels')
        if n > MAX_WHEELS:
            raise TyreModelError(f'{n} wheels; at most {MAX_WHEELS} are supported',
                                 key='wheels')
        seen: dict[str, int] = {}
        for i, name in enumerate(self.wheels):
            if not _NAME_RE.match(name):
                raise TyreModelError(
                    f'wheel name {name!r} is not a ROS name token (letters, digits and _, '
                    'not starting with a digit)', key=f'wheels[{i}]')
            if name in seen:
                raise TyreModelError(f'duplicate wheel name {name!r} (also wheels[{seen[name]}])',
                                     key=f'wheels[{i}]')
            seen[name] = i
        for key in ('wheel_x', 'wheel_y', 'wheel_radius', 'wheel_joints', 'steer_joints'):
            length = len(getattr(self, key))
            if length != n:
                raise TyreModelError(
                    f'{length} values for {n} wheels ({", ".join(self.wheels)}); every '
                    'per-wheel array has one value per wheel', key=key)
        if not self.base_frame.strip():
            raise TyreModelError('the base frame name is empty', key='base_frame')
        joints: dict[str, str] = {}
        for i, joint in enumerate(self.wheel_joints):
            if not joint.strip():
                raise TyreModelError(f'wheel {self.wheels[i]!r} has no spin joint name',
                                     key=f'wheel_joints[{i}]')
            if joint in joints:
                raise TyreModelError(f'joint {joint!r} is also the spin joint of wheel '
                                     f'{joints[joint]!r}', key=f'wheel_joints[{i}]')
            joints[joint] = self.wheels[i]
        for i, joint in enumerate(self.steer_joints):
            if joint in joints:
                raise TyreModelError(f'steer joint {joint!r} is the spin joint of wheel '
                                     f'{joints[joint]!r}', key=f'steer_joints[{i}]')
        positions: dict[tuple[float, float], str] = {}
        for i, pos in enumerate(zip(self.wheel_x, self.wheel_y, strict=True)):
            if pos in positions:
                raise TyreModelError(f'wheels {positions[pos]!r} and {self.wheels[i]!r} are '
                                     f'at the same position {pos}', key=f'wheel_y[{i}]')
            positions[pos] = self.wheels[i]
        axles = _group_axles(self.wheel_x)
        if len(axles) < 2:
            raise TyreModelError(
                f'all wheels are on one axle (x = {self.wheel_x[0]:g} m): the loads need at '
                'least two axles', key='wheel_x')
        for axle in axles:
            ys = [self.wheel_y[i] for i in axle]
            if len(set(ys)) != len(ys):
                names = ', '.join(self.wheels[i] for i in axle)
                raise TyreModelError(f'wheels {names} on one axle share a y position',
                                     key='wheel_y')
        lo, hi = min(self.wheel_x), max(self.wheel_x)
        if not lo < self.cg_x < hi:
            raise TyreModelError(
                f'value {self.cg_x:g} m is outside the wheelbase ({lo:g}, {hi:g}) m '
                '(wheel_x): the static loads would not all be positive', key='cg_x')
        x = np.array(self.wheel_x)
        y = np.array(self.wheel_y)
        if not _collinear(x, y):
            hull = _hull(list(zip(self.wheel_x, self.wheel_y, strict=True)))
            inside = all(
                (b[0] - a[0]) * (self.cg_y - a[1]) - (b[1] - a[1]) * (self.cg_x - a[0]) > 0
                for a, b in zip(hull, hull[1:] + hull[:1], strict=True))
            if not inside:
                raise TyreModelError(
                    f'the CG ({self.cg_x:g}, {self.cg_y:g}) m is outside the track: not inside '
                    'the polygon of the wheel centres (wheel_x, wheel_y)', key='cg_y')

    # --- derived quantities -------------------------------------------------------------

    @property
    def n_wheels(self) -> int:
        return len(self.wheels)

    @property
    def axles(self) -> tuple[tuple[int, ...], ...]:
        """Wheel indices per axle, front (largest x) first."""
        return self._layout.axles

    @property
    def wheelbase(self) -> float:
        """Distance from the rearmost to the frontmost wheel centre [m]."""
        return max(self.wheel_x) - min(self.wheel_x)

    def track(self, axle: int) -> float:
        """Distance between the outermost wheels of an axle (0 = front) [m]."""
        ys = [self.wheel_y[i] for i in self.axles[axle]]
        return max(ys) - min(ys)

    @property
    def steered(self) -> tuple[bool, ...]:
        """Per wheel: has a steer joint."""
        return tuple(bool(j) for j in self.steer_joints)

    def wheel_index(self, name: str) -> int:
        """Index of a wheel by name (``KeyError`` naming the known wheels)."""
        try:
            return self.wheels.index(name)
        except ValueError:
            raise KeyError(f'no wheel {name!r}; wheels: {", ".join(self.wheels)}') from None

    def static_loads(self) -> FloatArray:
        """Loads at rest on level ground [N], per wheel."""
        return wheel_states(self, vx=0.0, vy=0.0, yaw_rate=0.0, wheel_speed=0.0,
                            steer=0.0).fz

    def as_dict(self) -> dict[str, Any]:
        """``{name: value}`` in schema order, arrays as lists (YAML and ROS friendly)."""
        out: dict[str, Any] = {}
        for spec in VEHICLE_SCHEMA:
            value = getattr(self, spec.name)
            out[spec.name] = list(value) if isinstance(value, tuple) else value
        return out


def _build_schema() -> tuple[VehicleParam, ...]:
    specs = []
    for f in dataclasses.fields(Vehicle):
        if 'spec' not in f.metadata:
            continue
        default = f.default
        assert isinstance(default, (str, float, tuple))
        specs.append(VehicleParam(name=f.name, default=default, **f.metadata['spec']))
    return tuple(specs)


#: The vehicle parameter schema, in declaration order (derived from ``Vehicle``).
VEHICLE_SCHEMA: Final[tuple[VehicleParam, ...]] = _build_schema()
VEHICLE_SCHEMA_BY_NAME: Final[dict[str, VehicleParam]] = {s.name: s for s in VEHICLE_SCHEMA}


def vehicle_from_mapping(values: Mapping[str, Any], *, source: str | None = None,
                         prefix: str = '', base: Vehicle | None = None) -> Vehicle:
    """A validated ``Vehicle`` from ``{name: value}`` on top of ``base`` (the defaults).

    Unknown keys raise ``TyreModelError`` with the closest known name. Errors name
    ``source`` (a file) and ``prefix + key`` (e.g. ``vehicle.mass`` for the node).
    """
    merged: dict[str, Any] = dict((base or Vehicle()).as_dict())
    for key, value in values.items():
        name = str(key)
        spec = VEHICLE_SCHEMA_BY_NAME.get(name)
        if spec is None:
            raise TyreModelError(
                f'unknown vehicle parameter{_suggest(name, VEHICLE_SCHEMA_BY_NAME)}; known: '
                f'{", ".join(VEHICLE_SCHEMA_BY_NAME)}', source=source, key=prefix + name)
        merged[name] = spec.check(value, source=source, prefix=prefix)
    try:
        return Vehicle(**merged)
    except TyreModelError as exc:
        raise TyreModelError(exc.reason, source=source,
                             key=prefix + exc.key if exc.key else None) from None


def vehicle_from_document(document: Any, *, source: str | None = None) -> Vehicle:
    """A ``Vehicle`` from a parsed YAML document (see ``tyre_ros.config.load_vehicle``).

    Accepted layouts: a ROS params file, ``<node>: ros__parameters: vehicle: {...}`` (any
    node name, e.g. ``/**/tyre_node``; dotted ``vehicle.mass`` keys too; other parameters
    are ignored), ``{vehicle: {...}}``, or a flat mapping of the schema's names.
    """
    if document is None:
        return Vehicle()
    if not isinstance(document, Mapping):
        raise TyreModelError(f'expected a mapping at the top level, got '
                             f'{type(document).__name__}', source=source)
    nodes = {str(k): v for k, v in document.items()
             if isinstance(v, Mapping) and 'ros__parameters' in v}
    if nodes:
        found = {}
        for node, content in nodes.items():
            params = content['ros__parameters'] or {}
            if not isinstance(params, Mapping):
                raise TyreModelError('ros__parameters is not a mapping', source=source,
                                     key=f'{node}.ros__parameters')
            mapping = _vehicle_section(params, source)
            if mapping is not None:
                found[node] = mapping
        if len(found) > 1:
            raise TyreModelError(f'several nodes have vehicle parameters ({", ".join(found)}); '
                                 'pass a file with one', source=source)
        if not found:
            raise TyreModelError('no vehicle parameters under ros__parameters',
                                 source=source, key='vehicle')
        return vehicle_from_mapping(next(iter(found.values())), source=source,
                                    prefix=VEHICLE_PREFIX)
    section = _vehicle_section(document, source)
    if section is not None:
        return vehicle_from_mapping(section, source=source, prefix=VEHICLE_PREFIX)
    return vehicle_from_mapping(document, source=source)


def _vehicle_section(params: Mapping[str, Any], source: str | None) -> dict[str, Any] | None:
    """The ``vehicle`` parameters of a ``ros__parameters`` mapping (nested and/or dotted)."""
    mapping: dict[str, Any] = {}
    present = False
    nested = params.get('vehicle')
    if nested is not None or 'vehicle' in params:
        present = True
        if nested is not None and not isinstance(nested, Mapping):
            raise TyreModelError('vehicle is not a mapping', source=source, key='vehicle')
        mapping.update({str(k): v for k, v in (nested or {}).items()})
    for key, value in params.items():
        if str(key).startswith(VEHICLE_PREFIX):
            present = True
            mapping[str(key)[len(VEHICLE_PREFIX):]] = value
    return mapping if present else None


def _suggest(key: str, known: Mapping[str, Any]) -> str:
    close = difflib.get_close_matches(key, list(known), n=1)
    return f' (did you mean {close[0]!r}?)' if close else ''


def vehicle_markdown() -> str:
    """A Markdown table of ``VEHICLE_SCHEMA`` (for the docs)."""
    rows = ['| parameter | kind | unit | default | range | description |',
            '|---|---|---|---|---|---|']
    for spec in VEHICLE_SCHEMA:
        rows.append(f'| `{spec.ros_name}` | {spec.kind} | {spec.unit} | '
                    f'{spec.default_text()} | {spec.range_text()} | {spec.description} |')
    return '\n'.join(rows)


# --- kinematics ------------------------------------------------------------------------


class WheelStates(NamedTuple):
    """Per-wheel states of ``wheel_states``, each of shape ``(..., n_wheels)``.

    ``vx`` [m/s], ``slip`` [-], ``alpha`` [rad], ``fz`` [N] in the ISO-W wheel frame, as
    the models take them (MODEL.md section 1); ``status`` holds ``Status`` codes (0 = ok).
    A wheel with a non-zero status has NaN in every float output (``steer`` excepted: it is
    the input as given). Extras: ``vy`` (wheel-frame lateral speed [m/s]), ``vr`` (spin
    speed times rolling radius [m/s]), ``steer`` [rad], ``tipping`` (True where the loads
    cannot balance the moments: the vehicle is tipping over, see ``docs/vehicle.md``).
    """

    vx: FloatArray
    slip: FloatArray
    alpha: FloatArray
    fz: FloatArray
    status: npt.NDArray[np.uint8]
    vy: FloatArray
    vr: FloatArray
    steer: FloatArray
    tipping: npt.NDArray[np.bool_]

    def columns(self) -> dict[str, npt.NDArray[np.generic]]:
        """Every output as ``{name: array}``, in declaration order."""
        return dict(zip(self._fields, self, strict=True))

    def reasons(self) -> list[str]:
        """One human-readable status per element (flattened), e.g. ``'ok'``."""
        return [status_text(int(code)) for code in self.status.ravel()]


#: The status of a wheel whose steer angle is at or beyond +-90 deg.
STEER_STATUS: Final[Status] = Status.STEER_OUT_OF_RANGE


def _body(value: ArrayLike, key: str) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 1:
        return arr[:, np.newaxis]
    if arr.ndim == 0 or (arr.ndim == 2 and arr.shape[1] == 1):
        return arr
    raise TyreModelError(f'shape {arr.shape}: expected a scalar or one value per sample, '
                         'shape (n,) or (n, 1)', key=key)


def _per_wheel(value: ArrayLike, key: str, n: int, wheels: Sequence[str]) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim > 0 and arr.shape[-1] != n:
        raise TyreModelError(f'{arr.shape[-1]} values per sample for {n} wheels '
                             f'({", ".join(wheels)}); expected shape ({n},) or (samples, {n})',
                             key=key)
    if arr.ndim > 2:
        raise TyreModelError(f'shape {arr.shape}: expected ({n},) or (samples, {n})', key=key)
    return arr


def wheel_states(vehicle: Vehicle, *, vx: ArrayLike, vy: ArrayLike, yaw_rate: ArrayLike,
                 wheel_speed: ArrayLike, steer: ArrayLike, ax: ArrayLike = 0.0,
                 ay: ArrayLike = 0.0) -> WheelStates:
    """Wheel states from the body motion (MODEL.md section 8; equations in the module doc).

    ``vx``, ``vy`` [m/s] and ``yaw_rate`` [rad/s]: the body twist in the base frame
    (REP-103); ``ax``, ``ay`` [m/s^2]: body accelerations (quasi-static load transfer; IMU
    specific force without gravity). Each is a scalar or one value per sample, shape
    ``(n,)`` or ``(n, 1)``. ``wheel_speed`` [rad/s] (spin speed, positive rolling forward)
    and ``steer`` [rad] (positive to the left) are per wheel, shape ``(n_wheels,)`` or
    ``(n, n_wheels)``, or scalars. The result has shape ``(n_wheels,)`` or
    ``(n, n_wheels)``.

    Never raises for bad samples: a NaN (infinite) body input gives ``NAN_INPUT``
    (``INF_INPUT``) on every wheel of that sample; a NaN or infinite wheel speed or steer
    angle, or ``|steer| >= 90 deg`` (``STEER_STATUS``), affects that wheel only. Wrong
    array shapes (a programming error, not a bad sample) raise ``TyreModelError``.
    """
    lay = vehicle._layout
    n = lay.n
    bvx, bvy, br = _body(vx, 'vx'), _body(vy, 'vy'), _body(yaw_rate, 'yaw_rate')
    bax, bay = _body(ax, 'ax'), _body(ay, 'ay')
    omega = _per_wheel(wheel_speed, 'wheel_speed', n, vehicle.wheels)
    delta = _per_wheel(steer, 'steer', n, vehicle.wheels)
    body = (bvx, bvy, br, bax, bay)
    shape: tuple[int, ...] = (n,)
    if omega.shape != shape or delta.shape != shape or any(b.ndim for b in body):
        shapes = {'vx': bvx.shape, 'vy': bvy.shape, 'yaw_rate': br.shape, 'ax': bax.shape,
                  'ay': bay.shape, 'wheel_speed': omega.shape, 'steer': delta.shape}
        try:
            shape = np.broadcast_shapes(*shapes.values(), shape)
        except ValueError:
            raise TyreModelError('the inputs have different numbers of samples: ' + ', '.join(
                f'{k} {v}' for k, v in shapes.items())) from None
    steer_out = delta.copy() if delta.shape == shape else np.array(np.broadcast_to(delta, shape))
    rows = shape[0] if len(shape) == 2 else 0
    if rows <= CHUNK_ROWS:
        out = _compute(vehicle, shape, body, omega, delta)
    else:  # many samples: chunks of rows keep the temporaries in cache (same bits)
        out = (*(np.empty(shape) for _ in range(6)), np.empty(shape, dtype=bool),
               np.empty(shape, dtype=np.uint8))
        for start in range(0, rows, CHUNK_ROWS):
            stop = min(start + CHUNK_ROWS, rows)
            part = _compute(vehicle, (stop - start, shape[1]),
                            tuple(_rows(b, start, stop, rows) for b in body),
                            _rows(omega, start, stop, rows), _rows(delta, start, stop, rows))
            for whole, piece in zip(out, part, strict=True):
                whole[start:stop] = piece
    wvx, slip, alpha, fz, wvy, vr, tipping, status = out
    return WheelStates(vx=wvx, slip=slip, alpha=alpha, fz=fz, status=status, vy=wvy, vr=vr,
                       steer=steer_out, tipping=tipping)


def _rows(arr: FloatArray, start: int, stop: int, rows: int) -> FloatArray:
    """Rows ``start:stop`` of an input that has one row per sample; others as they are."""
    return arr[start:stop] if arr.ndim == 2 and arr.shape[0] == rows else arr


def _compute(vehicle: Vehicle, shape: tuple[int, ...], body: Sequence[FloatArray],
             omega: FloatArray, delta: FloatArray) -> tuple[Any, ...]:
    """(vx, slip, alpha, fz, vy, vr, tipping, status) of ``shape``."""
    clean = (bool((np.abs(delta) < STEER_LIMIT).all())      # False for NaN and inf too
             and bool(np.isfinite(omega).all()) and all(_finite(b) for b in body))
    if clean:  # the usual case: no errstate, no per-element status work
        return (*_kinematics(vehicle, shape, body, omega, delta),
                np.zeros(shape, dtype=np.uint8))
    with np.errstate(all='ignore'):
        out = _kinematics(vehicle, shape, body, omega, delta)
    status = _status(shape, body, omega, delta)
    bad = status != Status.OK
    for arr in out[:6]:
        arr[bad] = np.nan
    return (*out, status)


def _finite(arr: FloatArray) -> bool:
    return math.isfinite(float(arr)) if arr.ndim == 0 else bool(np.isfinite(arr).all())


def _full(arr: FloatArray, shape: tuple[int, ...]) -> FloatArray:
    """``arr`` (a fresh result) as a writable array of ``shape``."""
    return arr if arr.shape == shape else np.array(np.broadcast_to(arr, shape))


def _kinematics(vehicle: Vehicle, shape: tuple[int, ...], body: Sequence[FloatArray],
                omega: FloatArray, delta: FloatArray) -> tuple[Any, ...]:
    """(vx, slip, alpha, fz, vy, vr, tipping), fresh arrays of ``shape``; the one sequence
    of element-wise operations for every call (node and replay agree bit for bit)."""
    lay = vehicle._layout
    bvx, bvy, br, bax, bay = body
    vmin = vehicle.min_speed
    vmin2, half_inv = vmin * vmin, 0.5 / vmin
    vxi: FloatArray = bvx - br * lay.y
    vyi: FloatArray = bvy + br * lay.x
    cos_d: FloatArray = np.cos(np.ascontiguousarray(delta))
    sin_d: FloatArray = np.sin(np.ascontiguousarray(delta))
    wvx = _full(cos_d * vxi + sin_d * vyi, shape)
    wvy = _full(cos_d * vyi - sin_d * vxi, shape)
    vr = _full(np.multiply(omega, lay.radius), shape)
    avx = np.abs(wvx)
    denom = np.where(avx >= vmin, avx, (wvx * wvx + vmin2) * half_inv)
    slip = (vr - wvx) / denom
    alpha = np.arctan(wvy / denom)
    px = vehicle.cg_x - bax * lay.h_over_g
    py = vehicle.cg_y - bay * lay.h_over_g
    fz, tipping = _loads(lay, px, py, shape)
    return wvx, slip, alpha, fz, wvy, vr, tipping


def _status(shape: tuple[int, ...], body: Sequence[FloatArray], omega: FloatArray,
            delta: FloatArray) -> npt.NDArray[np.uint8]:
    """Status codes; later rules win: steer range < wheel inf < wheel NaN < body inf <
    body NaN (a body input concerns every wheel of its sample)."""
    code = np.where(np.abs(delta) < STEER_LIMIT, np.uint8(0), np.uint8(STEER_STATUS))
    code = np.where(np.isinf(omega) | np.isinf(delta), np.uint8(Status.INF_INPUT), code)
    code = np.where(np.isnan(omega) | np.isnan(delta), np.uint8(Status.NAN_INPUT), code)
    if all(b.ndim == 0 for b in body):  # the node's call: five floats
        values = [float(b) for b in body]
        if any(math.isnan(v) for v in values):
            code = np.full_like(code, Status.NAN_INPUT)
        elif any(math.isinf(v) for v in values):
            code = np.full_like(code, Status.INF_INPUT)
    else:
        bvx, bvy, br, bax, bay = body
        body_inf = np.isinf(bvx) | np.isinf(bvy) | np.isinf(br) | np.isinf(bax) | np.isinf(bay)
        body_nan = np.isnan(bvx) | np.isnan(bvy) | np.isnan(br) | np.isnan(bax) | np.isnan(bay)
        code = np.where(body_inf, np.uint8(Status.INF_INPUT), code)
        code = np.where(body_nan, np.uint8(Status.NAN_INPUT), code)
    status = np.empty(shape, dtype=np.uint8)
    status[...] = code
    return status


def _loads(lay: _Layout, px: FloatArray, py: FloatArray,
           shape: tuple[int, ...]) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """Loads [N] and the tipping flag, both of ``shape``."""
    if lay.collinear:  # single track: the centre of pressure projected onto the wheel line
        ox, oy, dx, dy = lay.line
        t = (px - ox) * dx + (py - oy) * dy
        px, py = ox + t * dx, oy + t * dy
    c0, cx, cy = lay.nominal
    weights = _full(c0 + cx * px + cy * py, shape)
    tipping = np.zeros(shape, dtype=bool)
    if weights.ndim == 1 and px.ndim == 0 and py.ndim == 0:  # one sample (the node)
        if min(weights.tolist()) < -WEIGHT_EPS and math.isfinite(float(px)) and \
                math.isfinite(float(py)):
            lifted, tip = _active_set(lay, weights[np.newaxis, :], px.reshape(1),
                                      py.reshape(1))
            weights, tipping[:] = lifted[0], tip[0]
    elif (weights < -WEIGHT_EPS).any():  # NaN compares False: a NaN sample is never lifted
        n = lay.n
        flat_w = weights.reshape(-1, n)
        pxs = np.broadcast_to(px, shape[:-1] + (1,)).reshape(-1)
        pys = np.broadcast_to(py, shape[:-1] + (1,)).reshape(-1)
        sel = (flat_w < -WEIGHT_EPS).any(axis=1) & np.isfinite(pxs) & np.isfinite(pys)
        sub_w, sub_tip = _active_set(lay, flat_w[sel], pxs[sel], pys[sel])
        flat_w[sel] = sub_w
        tipping.reshape(-1, n)[sel] = sub_tip[:, np.newaxis]
    np.maximum(weights, 0.0, out=weights)
    return weights * lay.weight, tipping


def _active_set(lay: _Layout, weights: FloatArray, px: FloatArray,
                py: FloatArray) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """Lift the most negative wheel and re-solve on the others, until no weight is negative.

    ``weights`` (m, n) are the nominal weights of the m samples that need it. One sample
    (the node's call) takes a loop over wheels with the same element-wise operations."""
    m, n = weights.shape
    if m == 1:
        row, mask = weights[0], lay.full_mask
        x0, y0 = px[0], py[0]
        for _ in range(n - 1):
            values = row.tolist()
            if min(values) >= -WEIGHT_EPS:
                break
            worst = min((i for i in range(n) if mask >> i & 1), key=values.__getitem__)
            mask &= ~(1 << worst)
            c0, cx, cy = lay.solver(mask)
            row = c0 + cx * x0 + cy * y0
        weights = row[np.newaxis, :]
    else:
        active = np.ones((m, n), dtype=bool)
        bits = np.left_shift(np.int64(1), np.arange(n, dtype=np.int64))
        for _ in range(n - 1):
            negative = np.any(weights < -WEIGHT_EPS, axis=1)
            if not negative.any():
                break
            rows = np.flatnonzero(negative)
            worst_j = np.argmin(np.where(active[rows], weights[rows], np.inf), axis=1)
            active[rows, worst_j] = False
            masks, index = np.unique((active[rows] * bits).sum(axis=1), return_inverse=True)
            tables = [lay.solver(int(k)) for k in masks]
            c0 = np.array([t[0] for t in tables])[index]
            cx = np.array([t[1] for t in tables])[index]
            cy = np.array([t[2] for t in tables])[index]
            weights[rows] = c0 + cx * px[rows, np.newaxis] + cy * py[rows, np.newaxis]
    np.maximum(weights, 0.0, out=weights)
    rx, ry = -px, -py          # centroid minus p, summed in wheel order (either path)
    for i in range(n):
        rx = rx + weights[:, i] * lay.x[i]
        ry = ry + weights[:, i] * lay.y[i]
    return weights, np.hypot(rx, ry) > TIPPING_EPS
