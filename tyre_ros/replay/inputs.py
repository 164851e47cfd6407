"""Which bag series feed which wheel input: discovery of tyre_node topics and ``--map``.

``--map`` sources: ``TOPIC[:field.path][*SCALE]`` or ``NUMBER``. A field path indexes arrays
by position (``position[1]``) or, in a ``sensor_msgs/JointState``, by joint name
(``velocity[fl_wheel_joint]``: the element at that name's place in the message's ``name``
list, NaN in a message without it); ``*SCALE`` multiplies every value
(``speed=/joint_states:velocity[fl_wheel_joint]*0.31``: wheel spin times rolling radius).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from tyre_ros.bag import Bag, FieldExtractor
from tyre_ros.bag.errors import BagError
from tyre_ros.bag.vehicle_msgs import JOINT_STATE, decode_joint_state
from tyre_ros.core.conventions import PLAUSIBLE_RANGES, implausible
from tyre_ros.core.sync import ALL_INPUTS, REQUIRED_INPUTS

FLOAT64 = 'std_msgs/msg/Float64'
#: ``array[name]`` with a name that is not a number: a JointState element by joint name
_NAMED_INDEX = re.compile(
    r'^(?P<array>position|velocity|effort)\[(?P<joint>[^\]]*[^\]0-9][^\]]*)\]$')
_WHEEL_TOPIC = re.compile(r'^(?P<ns>.*)/(?P<wheel>[^/]+)/(?P<input>speed|slip|alpha|fz|camber)$')


@dataclass(frozen=True)
class Source:
    """Where one input of one wheel comes from: a topic's numeric field, or a constant."""

    wheel: str
    name: str
    topic: str = ''
    field: str = 'data'
    constant: float | None = None
    scale: float = 1.0
    mapped: bool = False  #: given by ``--map`` (not a tyre_node topic found in the bag)

    def describe(self) -> str:
        if self.constant is not None:
            return f'{self.wheel}.{self.name} = {self.constant:g}'
        factor = f'*{self.scale:g}' if self.scale != 1.0 else ''
        return f'{self.wheel}.{self.name} <- {self.topic}:{self.field}{factor}'


@dataclass(frozen=True)
class Layout:
    """The namespace (topic prefix) and wheels of a recording, and every input's source."""

    namespace: str
    wheels: tuple[str, ...]
    sources: tuple[Source, ...]


def discover(bag: Bag) -> dict[str, dict[str, set[str]]]:
    """``{namespace: {wheel: {inputs}}}`` of Float64 topics named like tyre_node's inputs."""
    found: dict[str, dict[str, set[str]]] = {}
    for name, info in bag.topics.items():
        m = _WHEEL_TOPIC.match(name)
        if m and info.msg_type == FLOAT64:
            found.setdefault(m['ns'], {}).setdefault(m['wheel'], set()).add(m['input'])
    return found


def _parse_map(item: str) -> tuple[str | None, str, str, str, float | None, float]:
    """``[WHEEL.]NAME=TOPIC[:field.path][*SCALE]`` or ``[WHEEL.]NAME=NUMBER``."""
    key, sep, value = item.partition('=')
    if not sep or not key or not value:
        raise BagError(f'--map {item!r}: expected NAME=TOPIC[:field.path] or NAME=NUMBER')
    wheel, dot, name = key.rpartition('.')
    if name not in ALL_INPUTS:
        raise BagError(f'--map {item!r}: input {name!r} is not one of {", ".join(ALL_INPUTS)}')
    try:
        constant = float(value)
    except ValueError:
        constant = None
    if constant is not None:
        if not math.isfinite(constant):
            raise BagError(f'--map {item!r}: constant {value!r} is not finite')
        return (wheel if dot else None), name, '', '', constant, 1.0
    scale = 1.0
    head, star, factor = value.rpartition('*')
    if star:
        try:
            scale = float(factor)
        except ValueError:
            raise BagError(f'--map {item!r}: scale {factor!r} after "*" is not a number') \
                from None
        if not math.isfinite(scale):
            raise BagError(f'--map {item!r}: scale {factor!r} is not finite')
        value = head
    topic, colon, path = value.partition(':')
    return (wheel if dot else None), name, topic, (path if colon else 'data'), None, scale


def resolve(bag: Bag, maps: Sequence[str] = (), wheels: Sequence[str] | None = None,
            namespace: str | None = None) -> Layout:
    """Every input's source; a missing topic or field raises ``BagError`` listing what the
    bag holds."""
    parsed = [_parse_map(m) for m in maps]
    found = discover(bag)
    if namespace is None:
        namespace = max(found, key=lambda ns: sum(len(v) for v in found[ns].values()),
                        default='')
    known = found.get(namespace, {})
    if wheels:
        chosen = tuple(wheels)
    elif known:
        chosen = tuple(sorted(known))
    elif parsed:
        chosen = tuple(sorted({w for w, *_ in parsed if w})) or ('wheel',)
    else:
        raise BagError(f'no tyre_node wheel inputs (<ns>/<wheel>/speed, ... of type {FLOAT64}) '
                       f'in the bag; map them with --map NAME=TOPIC[:field.path] or '
                       f'NAME=NUMBER. The bag holds: {_listing(bag)}', source=str(bag.path))
    sources: list[Source] = []
    for wheel in chosen:
        for name in ALL_INPUTS:
            mapped = [p for p in parsed if p[1] == name and p[0] in (None, wheel)]
            mapped.sort(key=lambda p: p[0] is None)  # a per-wheel map wins over a global one
            if mapped:
                _, _, topic, path, constant, scale = mapped[0]
                source = Source(wheel, name, topic, path, constant, scale, mapped=True)
            else:
                topic = f'{namespace}/{wheel}/{name}'
                if topic not in bag.topics:
                    if name in REQUIRED_INPUTS:
                        raise BagError(f'no source for {wheel}.{name}: the bag has no topic '
                                       f'{topic}; give --map {name}=TOPIC[:field] or '
                                       f'{name}=NUMBER. The bag holds: {_listing(bag)}',
                                       source=str(bag.path))
                    continue  # optional (camber): 0 rad
                source = Source(wheel, name, topic)
            if source.constant is None:
                _check_field(bag, source)
            sources.append(source)
    return Layout(namespace, chosen, tuple(sources))


def plausibility_warnings(layout: Layout,
                          series: Mapping[tuple[str, str], npt.ArrayLike]) -> list[str]:
    """One warning per ``--map``ped input whose values (``series[(wheel, input)]``, as
    scaled) leave the input's plausible range (``core.conventions.PLAUSIBLE_RANGES``),
    naming the topic and field, the range and what the values were."""
    out = []
    for source in layout.sources:
        values = series.get((source.wheel, source.name))
        if not source.mapped or values is None:
            continue
        found = implausible(source.name, values)
        if found is None:
            continue
        out.append(plausibility_warning(source, *found))
    return out


def plausibility_warning(source: Source, outside: int, finite: int, lo: float,
                         hi: float) -> str:
    """The warning for a mapped input with ``outside`` of its ``finite`` values outside the
    plausible range, ``lo`` .. ``hi`` the values' range (the streamed replay's too)."""
    low, high, unit = PLAUSIBLE_RANGES[source.name]
    return (f'--map {source.describe()}: {outside} of {finite} values outside the '
            f'plausible {source.name} range [{low:g}, {high:g}] {unit} (min {lo:g}, '
            f'max {hi:g}); is this the right topic, field and scale?')


def _check_field(bag: Bag, source: Source) -> None:
    info = bag.topics.get(source.topic)
    if info is None:
        raise BagError(f'{source.describe()}: no topic {source.topic} in the bag; it holds: '
                       f'{_listing(bag)}', source=str(bag.path))
    extractor(bag, source)  # raises BagError naming the numeric fields


def extractor(bag: Bag, source: Source) -> FieldExtractor | JointElementExtractor:
    info = bag.topics[source.topic]
    named = _NAMED_INDEX.match(source.field)
    if named:
        return JointElementExtractor(info.msg_type, named['array'], named['joint'],
                                     source=source.describe())
    return FieldExtractor(info.msg_type, info.schema_text, source.field)


class JointElementExtractor:
    """One joint's ``position``, ``velocity`` or ``effort`` from ``sensor_msgs/JointState``
    messages, found by name in each message (NaN where the joint is absent or the array
    does not match the names)."""

    def __init__(self, msg_type: str, array: str, joint: str, source: str = '') -> None:
        if msg_type != JOINT_STATE:
            raise BagError(f'{source}: a joint-name index ({array}[{joint}]) needs a '
                           f'{JOINT_STATE} topic, not {msg_type}', key=f'{array}[{joint}]')
        self.array = array
        self.joint = joint

    def extract_many(self, messages: Sequence[bytes]) -> npt.NDArray[np.float64]:
        out = np.full(len(messages), np.nan)
        for k, raw in enumerate(messages):
            try:
                msg = decode_joint_state(raw)
            except ValueError:
                continue
            values: tuple[float, ...] = getattr(msg, self.array)
            if self.joint in msg.names and len(values) == len(msg.names):
                out[k] = values[msg.names.index(self.joint)]
        return out


def _listing(bag: Bag) -> str:
    return '; '.join(f'{t.name} ({t.msg_type}, {t.message_count})'
                     for t in sorted(bag.topics.values(), key=lambda t: t.name)) or 'nothing'


@dataclass(frozen=True)
class Events:
    """All input events of a recording in receive order, and other messages wanted.

    ``order`` is each event's position in the bag's message order (log time, then file
    order), so that inputs, recorded parameter changes and timer outputs interleave exactly
    as the node saw them.
    """

    order: npt.NDArray[np.int64]
    t_ns: npt.NDArray[np.int64]
    key: npt.NDArray[np.int32]      #: index into ``keys``
    value: npt.NDArray[np.float64]
    keys: tuple[tuple[str, str], ...]  #: (wheel, input) per key index
    constants: tuple[tuple[str, str, float], ...]
    others: dict[str, list[tuple[int, int, bytes]]]  #: topic -> (order, log time, CDR)


Part = tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int32],
             npt.NDArray[np.float64]]  #: bag order, log times, source index, values


def split_sources(layout: Layout) -> tuple[dict[str, list[int]], list[tuple[str, str]],
                                           list[tuple[str, str, float]], list[Source]]:
    """The layout's sources read from topics (by topic: their indices into the keys, the
    ``(wheel, input)`` keys and the sources) and its constants ``(wheel, input, value)``."""
    by_topic: dict[str, list[int]] = {}
    keys: list[tuple[str, str]] = []
    constants: list[tuple[str, str, float]] = []
    sources: list[Source] = []
    for source in layout.sources:
        if source.constant is None:
            by_topic.setdefault(source.topic, []).append(len(keys))
            keys.append((source.wheel, source.name))
            sources.append(source)
        else:
            constants.append((source.wheel, source.name, source.constant))
    return by_topic, keys, constants, sources


def events_from_parts(parts: Sequence[Part], keys: Sequence[tuple[str, str]],
                      constants: Sequence[tuple[str, str, float]],
                      extra: dict[str, list[tuple[int, int, bytes]]]) -> Events:
    """The ``Events`` of the read series ``parts`` (one a source), in bag order."""
    if parts:
        o, t, k, v = (np.concatenate(col) for col in zip(*parts, strict=True))
        idx = np.lexsort((k, o))  # bag order; a topic mapped twice keeps map order
        o, t, k, v = o[idx], t[idx], k[idx], v[idx]
    else:
        o = t = np.zeros(0, dtype=np.int64)
        k = np.zeros(0, dtype=np.int32)
        v = np.zeros(0)
    return Events(o, t, k.astype(np.int32), v.astype(np.float64), tuple(keys),
                  tuple(constants), extra)


def collect(bag: Bag, layout: Layout, others: Sequence[str] = (),
            progress: Callable[[int], None] | None = None) -> Events:
    """Read every input series, and the ``others`` topics, in one pass over the bag."""
    from tyre_ros.replay.columnar_read import collect_columnar
    fast = collect_columnar(bag, layout, others, progress)  # whole chunks with numpy
    if fast is not None:
        return fast  # type: ignore[no-any-return]
    by_topic, keys, constants, sources = split_sources(layout)
    wanted_others = [t for t in others if t in bag.topics and t not in by_topic]
    data: dict[str, list[bytes]] = {t: [] for t in by_topic}
    times: dict[str, list[int]] = {t: [] for t in by_topic}
    order: dict[str, list[int]] = {t: [] for t in by_topic}
    extra: dict[str, list[tuple[int, int, bytes]]] = {t: [] for t in others}
    for n, msg in enumerate(bag.messages([*by_topic, *wanted_others])):
        if msg.topic in data:
            data[msg.topic].append(bytes(msg.data))
            times[msg.topic].append(msg.log_time_ns)
            order[msg.topic].append(n)
        else:
            extra[msg.topic].append((n, msg.log_time_ns, bytes(msg.data)))
        if progress is not None and n % 65536 == 0:
            progress(n)
    parts: list[Part] = []
    for topic, indices in by_topic.items():
        if not data[topic]:
            continue
        for index in indices:
            values = extractor(bag, sources[index]).extract_many(data[topic])
            if sources[index].scale != 1.0:
                values = values * sources[index].scale
            parts.append((np.asarray(order[topic], dtype=np.int64),
                          np.asarray(times[topic], dtype=np.int64),
                          np.full(len(values), index, dtype=np.int32), values))
    return events_from_parts(parts, keys, constants, extra)
