"""ROS parameters of ``tyre_node``: descriptors from the core schema, and live validation.

Every brush parameter of ``BRUSH_SCHEMA`` is declared as ``brush.<name>`` with a descriptor
built from its ``ParamSpec`` (description with unit and range, ``FloatingPointRange``).
ROS ranges are always inclusive, so an exclusive bound is stated in the description and
enforced by the core validator. The brush parameters use dynamic typing so that a value
written as an integer (``mu_x0: 1``) is accepted; the validator converts it to float and
rejects anything that is not a number.

A live change is checked by building a whole candidate ``TyreModel`` from the current values
plus the change (``ModelBuilder.candidate``); nothing is stored until that succeeds.
"""

from __future__ import annotations

import difflib
import os
import re
import string
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from tyre_ros.core.dynamics_state import DYNAMICS_MODES
from tyre_ros.core.errors import TyreModelError
from tyre_ros.core.models import MODEL_KINDS, TyreModel
from tyre_ros.core.params import BRUSH_SCHEMA, BrushParams, ParamSpec
from tyre_ros.core.sync import POLICIES

BRUSH_PREFIX: Final[str] = 'brush.'
EXECUTORS: Final[tuple[str, ...]] = ('events', 'single_threaded')
RELIABILITIES: Final[tuple[str, ...]] = ('best_effort', 'reliable')
INPUT_MODES: Final[tuple[str, ...]] = ('wheel_topics', 'vehicle')
#: inputs with a ``timeout.<name>`` setting (wheel topics, then the vehicle inputs)
TIMEOUT_INPUT_NAMES: Final[tuple[str, ...]] = (
    'speed', 'slip', 'alpha', 'fz', 'camber', 'odom', 'joint_states', 'imu')


@dataclass(frozen=True)
class Setting:
    """One node setting: name, default, description, and whether it can change live."""

    name: str
    default: Any
    description: str
    read_only: bool = False
    choices: tuple[str, ...] = ()
    int_range: tuple[int, int] | None = None
    float_range: tuple[float, float] | None = None


#: The node settings (everything that is not a ``brush.*`` tyre parameter).
SETTINGS: Final[tuple[Setting, ...]] = (
    Setting('wheels', ['fl', 'fr', 'rl', 'rr'],
            'Wheel names; each gets <wheel>/{speed,slip,alpha,fz,camber} inputs and '
            '<wheel>/{wrench,patch} outputs. Read-only (node structure).', read_only=True),
    Setting('model', 'brush', 'Tyre model: brush | magic_formula. Can change live.',
            choices=MODEL_KINDS),
    Setting('magic_formula.tir_file', '',
            'Path of the .tir property file used by the magic_formula model. Can change '
            'live: the file is loaded and checked first, a bad file is rejected.'),
    Setting('dynamics', 'steady',
            'Tyre dynamics: steady (steady-state forces) | relaxation (first-order '
            'relaxation of the slips over the distance travelled, MODEL.md section 7; a '
            'wheel starts from the steady state of its inputs). Can change live.',
            choices=DYNAMICS_MODES),
    Setting('publish_on', 'all_inputs',
            'When to compute: all_inputs (once every input of a wheel is refreshed), '
            'any_input (on every input), timer (rate_hz, all wheels in one call). Read-only.',
            read_only=True, choices=POLICIES),
    Setting('rate_hz', 100.0, 'Computation rate [Hz] when publish_on is timer. Read-only.',
            read_only=True, float_range=(0.001, 10000.0)),
    Setting('input_timeout', 0.5,
            'Inputs older than this [s] are stale: no force is published from them. '
            'Range (0, 3600], can change live.', float_range=(0.0, 3600.0)),
    Setting('frame_id_template', '{wheel}_contact',
            'Frame id of <wheel>/wrench; {wheel} is replaced by the wheel name. Can change '
            'live.'),
    Setting('patch_decimation', 1,
            'Publish <wheel>/patch every Nth computation of that wheel (0 = never). Can '
            'change live.', int_range=(0, 1000000)),
    Setting('patch.strings', True,
            'Publish <wheel>/patch: the contact-patch state as a DiagnosticArray (values as '
            'text, exact). Read-only.', read_only=True),
    Setting('patch.numeric', False,
            'Publish <wheel>/patch_values: the same patch as a std_msgs/Float64MultiArray '
            '(stamp, then the patch columns; layout.dim[0].label names them, comma-separated) '
            'that Foxglove and PlotJuggler plot directly. Read-only.', read_only=True),
    Setting('qos.reliability', 'best_effort',
            'Reliability of the input subscriptions: best_effort (accepts reliable and '
            'best-effort publishers) | reliable. Read-only.', read_only=True,
            choices=RELIABILITIES),
    Setting('qos.depth', 10, 'History depth of the input subscriptions. Read-only.',
            read_only=True, int_range=(1, 10000)),
    Setting('record.path', '',
            'Directory for an MCAP recording of every input received and every message '
            'published; empty = off. Read-only.', read_only=True),
    Setting('record.fsync', False,
            'fsync the recording after every chunk (survives power loss, not only a killed '
            'process; costs disk time on the writer thread, never on the control path). '
            'Read-only.', read_only=True),
    Setting('executor', 'events',
            'Executor used by the tyre_node executable: events (rclpy.experimental.'
            'EventsExecutor, falls back to single_threaded when unavailable) | '
            'single_threaded. Read-only.', read_only=True, choices=EXECUTORS),
    # --- inputs: the vehicle front end and per-input options (vehicle_inputs.py,
    # input_options.py)
    Setting('inputs', 'wheel_topics',
            'Input mode: wheel_topics (<wheel>/{speed,slip,alpha,fz,camber} Float64 topics) | '
            'vehicle (odom, joint_states, imu and the vehicle.* description; the wheels are '
            'vehicle.wheels). Read-only.', read_only=True, choices=INPUT_MODES),
    Setting('publish_tf', True,
            'inputs: vehicle: publish each wheel contact frame on /tf (child of '
            'vehicle.base_frame, turned by the steer angle) when tf2_msgs is installed. '
            'Read-only.', read_only=True),
    Setting('qos.transient_local', '',
            'Comma-separated inputs subscribed transient-local and reliable, to receive a '
            'latched value (e.g. imu, or fz,camber). Read-only.', read_only=True),
    *(Setting(f'timeout.{name}', -1.0,
              f'Timeout of the {name} input [s]: -1 = input_timeout, 0 = never stale (a '
              'value published once or latched; all_inputs does not wait for it to be '
              'refreshed). Can change live.', float_range=(-1.0, 3600.0))
      for name in TIMEOUT_INPUT_NAMES),
)
BRUSH_SCHEMA_BY_ROS_NAME: Final[dict[str, ParamSpec]] = {
    BRUSH_PREFIX + spec.name: spec for spec in BRUSH_SCHEMA}
SETTINGS_BY_NAME: Final[dict[str, Setting]] = {s.name: s for s in SETTINGS}

#: Settings whose live change rebuilds the tyre model.
MODEL_SETTINGS: Final[frozenset[str]] = frozenset({'model', 'magic_formula.tir_file'})


def brush_descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The descriptor of ``brush.<spec.name>``: unit and range in the text, a ROS range."""
    exclusive = []
    if not spec.min_inclusive:
        exclusive.append(f'{spec.minimum:g} itself is rejected')
    if not spec.max_inclusive:
        exclusive.append(f'{spec.maximum:g} itself is rejected')
    note = f' ({"; ".join(exclusive)})' if exclusive else ''
    return ParameterDescriptor(
        name=BRUSH_PREFIX + spec.name,
        type=ParameterType.PARAMETER_DOUBLE,
        description=f'{spec.description} Unit: {spec.unit}. Range: {spec.range_text()}{note}.',
        additional_constraints=(f'float in {spec.range_text()} {spec.unit}; an integer is '
                                'accepted and converted'),
        dynamic_typing=True,
        floating_point_range=[FloatingPointRange(
            from_value=float(spec.minimum), to_value=float(spec.maximum), step=0.0)],
    )


def setting_descriptor(setting: Setting) -> ParameterDescriptor:
    """The descriptor of a node setting."""
    descriptor = ParameterDescriptor(name=setting.name, description=setting.description,
                                     read_only=setting.read_only)
    if setting.choices:
        descriptor.additional_constraints = 'one of: ' + ', '.join(setting.choices)
    if setting.int_range is not None:
        descriptor.integer_range = [IntegerRange(from_value=setting.int_range[0],
                                                 to_value=setting.int_range[1], step=1)]
    if setting.float_range is not None:
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(setting.float_range[0]), to_value=float(setting.float_range[1]),
            step=0.0)]
    return descriptor


def declare_all(node: Node) -> dict[str, Any]:
    """Declare every parameter on ``node``; return ``{name: value}`` as declared.

    An out-of-range or wrongly typed value in a params file raises
    ``rclpy.exceptions.InvalidParameterValueException`` / ``InvalidParameterTypeException``
    here (start-up errors); an integer for a float setting is converted.
    """
    values: dict[str, Any] = {}
    for spec in BRUSH_SCHEMA:
        name = BRUSH_PREFIX + spec.name
        param = node.declare_parameter(name, float(spec.default), brush_descriptor(spec))
        values[name] = param.value
    for setting in SETTINGS:
        descriptor = setting_descriptor(setting)
        if setting.float_range is not None:
            # dynamic typing so that ``rate_hz: 100`` in YAML does not stop the node
            descriptor.dynamic_typing = True
        param = node.declare_parameter(setting.name, setting.default, descriptor)
        values[setting.name] = param.value
    return values


def unknown_parameters(given: Iterable[str], known: Iterable[str]) -> list[str]:
    """One warning per name in ``given`` (the ``-p``/params-file overrides) that is not in
    ``known`` (the node's parameters), naming the closest known parameter (``difflib``)."""
    known_list = sorted(set(known))
    warnings = []
    for name in sorted(set(given) - set(known_list)):
        close = difflib.get_close_matches(name, known_list, n=1, cutoff=0.6)
        hint = f'; did you mean {close[0]!r}?' if close else ''
        warnings.append(f'unknown parameter {name!r} ignored (not a tyre_node parameter'
                        f'{hint})')
    return warnings


def as_number(name: str, value: Any) -> float:
    """``value`` as a float if it is an int or a float, else ``TyreModelError``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TyreModelError(f'value {value!r} of type {type(value).__name__} is not a '
                             'number', key=name)
    return float(value)


#: bounds of string settings (every string parameter, any name)
MAX_STRING_LENGTH: Final[int] = 4096
MAX_WHEELS: Final[int] = 64
MAX_WHEEL_NAME: Final[int] = 64
MAX_FRAME_ID: Final[int] = 256
PATH_MAX: Final[int] = 4095   #: bytes of a path (Linux PATH_MAX less the NUL)
NAME_MAX: Final[int] = 255    #: bytes of one path component
PATH_SETTINGS: Final[frozenset[str]] = frozenset({'record.path', 'magic_formula.tir_file'})
#: a wheel name prefixes relative topic names: ROS name tokens separated by '/'
_WHEEL_RE = re.compile(r'[A-Za-z_][A-Za-z0-9_]*(?:/[A-Za-z_][A-Za-z0-9_]*)*\Z')
#: what a frame id may contain around {wheel} (tf2 frame ids: no spaces, no leading '/')
_FRAME_TEXT_RE = re.compile(r'[A-Za-z0-9_./-]*\Z')


def _shown(value: str, limit: int = 40) -> str:
    return repr(value) if len(value) <= limit else f'{value[:limit]!r}... ({len(value)} chars)'


def check_strings(name: str, value: Any) -> None:
    """Any string parameter (or string in an array): no NUL, at most MAX_STRING_LENGTH.

    ROS strings are C strings: a NUL would silently cut the value where rcl reads it.
    """
    items = value if isinstance(value, (list, tuple)) else (value,)
    for item in items:
        if not isinstance(item, str):
            continue
        if '\x00' in item:
            raise TyreModelError(f'value {_shown(item)} contains a NUL character (ROS strings '
                                 'end at the first NUL)', key=name)
        if len(item) > MAX_STRING_LENGTH:
            raise TyreModelError(f'value {_shown(item)} is longer than {MAX_STRING_LENGTH} '
                                 'characters', key=name)


def check_path(name: str, value: Any) -> str:
    """A file or directory path: a string the OS can take (PATH_MAX, NAME_MAX per part)."""
    if not isinstance(value, str):
        raise TyreModelError(f'value {value!r} is not a string', key=name)
    raw = os.fsencode(value)
    if len(raw) > PATH_MAX:
        raise TyreModelError(f'value {_shown(value)} is longer than {PATH_MAX} bytes, the '
                             'longest path the OS takes', key=name)
    for part in Path(value).parts:
        size = len(os.fsencode(part))
        if size > NAME_MAX:
            raise TyreModelError(f'value {_shown(value)}: the path component {_shown(part)} '
                                 f'is {size} bytes, more than the {NAME_MAX} a file name may '
                                 'have', key=name)
    return value


def check_wheels(name: str, value: Any) -> list[str]:
    """Wheel names: 1..MAX_WHEELS unique ROS names (they prefix the wheel's topics)."""
    if not isinstance(value, (list, tuple)) or not all(isinstance(w, str) for w in value):
        raise TyreModelError(f'value {value!r} is not a list of strings', key=name)
    wheels = list(value)
    if not wheels or len(wheels) > MAX_WHEELS or len(set(wheels)) != len(wheels):
        raise TyreModelError(f'value {wheels!r} must be 1 to {MAX_WHEELS} unique names',
                             key=name)
    for wheel in wheels:
        if len(wheel) > MAX_WHEEL_NAME or not _WHEEL_RE.match(wheel):
            raise TyreModelError(
                f'wheel name {_shown(wheel)} is not a valid ROS name for <wheel>/speed etc.: '
                'letters, digits and _ (not starting with a digit), tokens separated by /, '
                f'at most {MAX_WHEEL_NAME} characters', key=name)
    return wheels


def check_frame_id_template(name: str, value: Any) -> str:
    """``{wheel}`` (and only that field, without format spec or conversion) in text that
    makes a valid frame id of at most MAX_FRAME_ID characters for any valid wheel name."""
    if not isinstance(value, str):
        raise TyreModelError(f'value {value!r} is not a string', key=name)
    limit = MAX_FRAME_ID - MAX_WHEEL_NAME + len('{wheel}')
    if len(value) > limit:
        raise TyreModelError(f'value {_shown(value)} is longer than {limit} characters (frame '
                             f'ids are at most {MAX_FRAME_ID})', key=name)
    try:
        parts = list(string.Formatter().parse(value))
    except ValueError as exc:
        raise TyreModelError(f'value {_shown(value)} is not a template ({exc})',
                             key=name) from None
    fields = [(field, spec, conv) for _, field, spec, conv in parts if field is not None]
    if not fields:
        raise TyreModelError(f'value {_shown(value)} does not contain {{wheel}}: every wheel '
                             'would get the same frame', key=name)
    for field, spec, conv in fields:
        if field != 'wheel' or spec or conv:
            text = '{' + field + (f'!{conv}' if conv else '') + (f':{spec}' if spec else '') + '}'
            raise TyreModelError(f'value {_shown(value)}: only {{wheel}} may be replaced, '
                                 f'not {_shown(text)}', key=name)
    literal = ''.join(text for text, *_ in parts)
    if value.startswith('/') or not _FRAME_TEXT_RE.match(literal):
        raise TyreModelError(f'value {_shown(value)} does not make a valid frame id: around '
                             '{wheel} only letters, digits, _ . - / and no leading /',
                             key=name)
    return value


def check_setting(name: str, value: Any) -> Any:
    """Validate a node-setting value; return it normalised or raise ``TyreModelError``.

    Every parameter goes through here (start-up and live changes alike): a name must not be
    empty, strings are bounded and NUL-free (``check_strings``), node settings are checked
    against their ``Setting``.
    """
    if not name:
        raise TyreModelError('a parameter name must not be empty', key="''")
    check_strings(name, value)
    setting = SETTINGS_BY_NAME.get(name)
    if setting is None:
        return value
    if name in PATH_SETTINGS:
        return check_path(name, value)
    if name.startswith('timeout.'):
        number = as_number(name, value)
        if not (number == -1.0 or 0.0 <= number <= 3600.0):
            raise TyreModelError(f'value {number:g} is neither -1 (use input_timeout) nor in '
                                 '[0, 3600] (0 = never stale)', key=name)
        return number
    if setting.choices and value not in setting.choices:
        raise TyreModelError(f'value {value!r} is not one of {", ".join(setting.choices)}',
                             key=name)
    if setting.float_range is not None:
        number = as_number(name, value)
        lo, hi = setting.float_range
        if not lo < number <= hi:
            raise TyreModelError(f'value {number:g} is outside the allowed range ({lo:g}, '
                                 f'{hi:g}]', key=name)
        return number
    if setting.int_range is not None:
        lo_i, hi_i = setting.int_range
        if isinstance(value, bool) or not isinstance(value, int) or not lo_i <= value <= hi_i:
            raise TyreModelError(f'value {value!r} is not an integer in [{lo_i}, {hi_i}]',
                                 key=name)
        return value
    if name == 'frame_id_template':
        return check_frame_id_template(name, value)
    if name == 'wheels':
        return check_wheels(name, value)
    if name == 'qos.transient_local':
        if not isinstance(value, str):
            raise TyreModelError(f'value {value!r} is not a string', key=name)
        unknown = [n.strip() for n in value.split(',')
                   if n.strip() and n.strip() not in TIMEOUT_INPUT_NAMES]
        if unknown:
            raise TyreModelError(f'value {value!r}: {", ".join(map(repr, unknown))} not an '
                                 f'input; inputs: {", ".join(TIMEOUT_INPUT_NAMES)}', key=name)
    return value


def load_tyre_file(path: str, params_files: Sequence[str] = ()) -> Any:
    """Load a .tir property file with the core loader (imported lazily); ``path`` may be
    ``package://...``, absolute, or relative to a params file or the current directory
    (``tyre_ros.paths.resolve_tir_path``; the error lists every place looked at)."""
    try:
        from tyre_ros.core.tir import load_tir
    except ImportError as exc:  # being written in parallel; report instead of crashing
        raise TyreModelError(f'the .tir loader is not available ({exc})',
                             key='magic_formula.tir_file') from None
    from tyre_ros.paths import resolve_tir_path
    found = resolve_tir_path(path, params_files)
    try:
        return load_tir(found)
    except TyreModelError:
        raise
    except Exception as exc:  # the loader's own error types: report, do not crash
        raise TyreModelError(f'cannot load {path!r}: {exc}',
                             key='magic_formula.tir_file') from None


class ModelBuilder:
    """Builds ``TyreModel`` candidates from parameter values; caches the loaded .tir file."""

    def __init__(self, params_files: Sequence[str] = ()) -> None:
        #: the params files a relative .tir path is looked up next to (then the cwd)
        self.params_files = tuple(params_files)
        self._tyre_path: str | None = None
        self._tyre: Any = None
        self._pending: tuple[str, Any] | None = None

    def candidate(self, values: Mapping[str, Any], changed: Iterable[str] = ()) -> TyreModel:
        """A validated model from ``values``; raises ``TyreModelError`` naming the problem.

        ``changed`` names the parameters being changed: a changed ``magic_formula.tir_file``
        is (re)loaded even while the brush model is in use, so a bad file is rejected at once.
        Call ``commit`` when the candidate is accepted.
        """
        brush = BrushParams.from_mapping(
            {name[len(BRUSH_PREFIX):]: as_number(name, value)
             for name, value in values.items() if name.startswith(BRUSH_PREFIX)},
            source='brush')
        kind = check_setting('model', values['model'])
        path = str(values['magic_formula.tir_file'])
        tyre = None
        self._pending = None
        if path and ('magic_formula.tir_file' in set(changed) or (
                kind == 'magic_formula' and path != self._tyre_path)):
            tyre = load_tyre_file(path, self.params_files)
            self._pending = (path, tyre)
        elif path and path == self._tyre_path:
            tyre = self._tyre
        return TyreModel(kind=kind, brush=brush, tyre=tyre if kind == 'magic_formula' else None)

    def commit(self) -> None:
        """Remember the .tir file loaded for the accepted candidate."""
        if self._pending is not None:
            self._tyre_path, self._tyre = self._pending
            self._pending = None


def parameter_value(param: Parameter) -> Any:
    """The Python value of an rclpy parameter (arrays as lists)."""
    value = param.value
    if isinstance(value, (tuple,)) or type(value).__name__ == 'array':
        return list(value)
    return value


def rejection_reason(name: str, value: Any, exc: Exception) -> str:
    """``<parameter> = <value> rejected: <constraint>`` for a ``SetParametersResult``."""
    detail = getattr(exc, 'reason', None) or str(exc)
    key = getattr(exc, 'key', None)
    where = f' ({key})' if key and not name.endswith(str(key)) else ''
    return f'{name} = {value!r} rejected{where}: {detail}'
