"""QoS profiles as rosbag2 stores them (``offered_qos_profiles``).

Reads every form rosbag2 has written: a YAML string with integer enums (metadata versions
4..8, MCAP channels of Humble/Iron), a YAML string or a YAML list with string enums
(version 9, Jazzy), and Foxy-era "infinite" durations, which are mapped to
``RMW_DURATION_INFINITE`` exactly as ``rosbag2_storage/qos.cpp`` does. Writes the Jazzy form.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import yaml

from tyre_ros.bag.errors import BagError

#: ``RMW_DURATION_INFINITE`` as rosbag2 serializes it (sec, nsec)
DURATION_INFINITE = (9223372036, 854775807)
#: pre-Galactic "infinite" values that rosbag2 maps to :data:`DURATION_INFINITE`
FOXY_INFINITE_DURATIONS = frozenset({
    (0x7FFFFFFF, 0xFFFFFFFF),  # Fast DDS
    (0x7FFFFFFF, 0x7FFFFFFF),  # RTI Connext
    DURATION_INFINITE,  # Cyclone DDS (rmw_time_from_nsec(INT64_MAX))
})
DURATION_UNSPECIFIED = (0, 0)

#: rmw integer enum values -> names used by metadata version 9 (rmw/qos_string_conversions)
HISTORY_NAMES = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
RELIABILITY_NAMES = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                     4: 'best_available'}
DURABILITY_NAMES = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
                    4: 'best_available'}
LIVELINESS_NAMES = {0: 'system_default', 1: 'automatic', 2: 'manual_by_node',
                    3: 'manual_by_topic', 4: 'unknown', 5: 'best_available'}
_POLICIES = (('history', HISTORY_NAMES), ('reliability', RELIABILITY_NAMES),
             ('durability', DURABILITY_NAMES), ('liveliness', LIVELINESS_NAMES))
_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')


def _normalize_duration(value: Any, where: str) -> tuple[int, int]:
    try:
        sec, nsec = int(value['sec']), int(value['nsec'])
    except (TypeError, KeyError, ValueError) as exc:
        raise BagError(f'QoS duration must be a mapping with sec and nsec, got {value!r}',
                       source=where) from exc
    if (sec, nsec) in FOXY_INFINITE_DURATIONS:
        return DURATION_INFINITE
    return sec, nsec


def _policy_name(value: Any, names: dict[int, str], key: str, where: str) -> str:
    if isinstance(value, bool):
        raise BagError(f'QoS {key} must be an integer or a name, got {value!r}', source=where)
    if isinstance(value, int):
        return names.get(value, 'unknown')
    if isinstance(value, str) and value.lower() in names.values():
        return value.lower()
    raise BagError(f'QoS {key} {value!r} is not one of {sorted(names.values())}', source=where)


@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile (policies by their rmw string names, durations as (sec, nsec))."""

    history: str = 'keep_last'
    depth: int = 10
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline: tuple[int, int] = DURATION_INFINITE
    lifespan: tuple[int, int] = DURATION_INFINITE
    liveliness: str = 'automatic'
    liveliness_lease_duration: tuple[int, int] = DURATION_INFINITE
    avoid_ros_namespace_conventions: bool = False

    @classmethod
    def from_mapping(cls, item: Any, where: str = 'offered_qos_profiles') -> QosProfile:
        if not isinstance(item, dict):
            raise BagError(f'QoS profile must be a mapping, got {item!r}', source=where)
        kwargs: dict[str, Any] = {}
        for key, names in _POLICIES:
            if key in item:
                kwargs[key] = _policy_name(item[key], names, key, where)
        for key in _DURATIONS:
            if key in item:
                kwargs[key] = _normalize_duration(item[key], where)
        if 'depth' in item:
            kwargs['depth'] = int(item['depth'])
        if 'avoid_ros_namespace_conventions' in item:
            kwargs['avoid_ros_namespace_conventions'] = bool(
                item['avoid_ros_namespace_conventions'])
        return cls(**kwargs)

    def summary(self) -> str:
        """Short human form, e.g. ``reliable, volatile, keep_last(10)``."""
        history = f'{self.history}({self.depth})' if self.history == 'keep_last' else self.history
        parts = [self.reliability, self.durability, history]
        for key in _DURATIONS:
            value = getattr(self, key)
            if value not in (DURATION_INFINITE, DURATION_UNSPECIFIED):
                parts.append(f'{key}={value[0] + value[1] * 1e-9:g}s')
        return ', '.join(parts)

    def to_dict(self) -> dict[str, Any]:
        """The version-9 mapping, keys in rosbag2's order."""
        def dur(value: tuple[int, int]) -> dict[str, int]:
            return {'sec': value[0], 'nsec': value[1]}
        return {
            'history': self.history, 'depth': self.depth, 'reliability': self.reliability,
            'durability': self.durability, 'deadline': dur(self.deadline),
            'lifespan': dur(self.lifespan), 'liveliness': self.liveliness,
            'liveliness_lease_duration': dur(self.liveliness_lease_duration),
            'avoid_ros_namespace_conventions': self.avoid_ros_namespace_conventions,
        }


#: what ``ros2 bag record`` typically stores for a default rclpy/rclcpp publisher: history is
#: not discoverable over DDS, so it is recorded as unknown with depth 0
RECORDED_DEFAULT_QOS = QosProfile(history='unknown', depth=0)


def parse_qos_profiles(value: Any, where: str = 'offered_qos_profiles') -> list[QosProfile]:
    """Parse a YAML string or an already-loaded list into profiles ('' or None -> [])."""
    if value is None or value == '':
        return []
    if isinstance(value, str):
        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            raise BagError(f'offered_qos_profiles is not valid YAML: {exc}',
                           source=where) from exc
        if value is None:
            return []
    if not isinstance(value, list):
        raise BagError(f'offered_qos_profiles must be a list, got {type(value).__name__}',
                       source=where)
    return [QosProfile.from_mapping(item, where) for item in value]


def qos_yaml_text(profiles: list[QosProfile]) -> str:
    """The YAML string form (as yaml-cpp ``YAML::Dump`` writes it, no trailing newline)."""
    lines: list[str] = []
    for profile in profiles:
        first = True
        for key, value in profile.to_dict().items():
            lead = '- ' if first else '  '
            first = False
            if isinstance(value, dict):
                lines.append(f'{lead}{key}:')
                lines.extend(f'    {k}: {v}' for k, v in value.items())
            elif isinstance(value, bool):
                lines.append(f'{lead}{key}: {str(value).lower()}')
            else:
                lines.append(f'{lead}{key}: {value}')
    return '\n'.join(lines)


def qos_summary(profiles: list[QosProfile]) -> str:
    """One-line summary of all profiles of a topic ('-' when none was recorded)."""
    if not profiles:
        return '-'
    unique = list(dict.fromkeys(p.summary() for p in profiles))
    text = ' | '.join(unique)
    return f'{len(profiles)} x {text}' if len(profiles) > 1 and len(unique) == 1 else text
