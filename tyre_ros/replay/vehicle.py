"""The replay of a vehicle bag: odometry, joint states and IMU through the node's front end.

``run_vehicle_replay`` reads the odometry, joint-state and IMU topics of a bag (named, or
found by type), decodes the recorded bytes with the node's decoders
(``tyre_ros.bag.vehicle_msgs``), feeds them in bag order with their log times as receive
times to the node's aligner (``VehicleSync``), derives the wheel states with the node's
function (``core.vehicle_sync.derive_samples``) and evaluates them as the wheel-topic replay
does (``engine._evaluate``; relaxation segments call by call). Recorded parameter changes
and ``~/reset_dynamics`` calls apply where they happened. The result is a ``Replay`` (so
``write_bag``, ``write_csv`` and ``compare_with_recorded`` work unchanged) with the
``vehicle_wrench`` messages and the derived wheel states for the patches: for a recording
of the node in ``inputs: vehicle`` mode, the very values it published.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from tyre_ros.bag import Bag
from tyre_ros.bag.cdr_write import float64_value
from tyre_ros.bag.errors import BagError
from tyre_ros.bag.vehicle_msgs import (
    IMU,
    JOINT_STATE,
    ODOMETRY,
    decode_imu,
    decode_joint_state,
    decode_odometry,
)
from tyre_ros.core.conventions import Status, wrench_fz
from tyre_ros.core.sync import InputSync, Sample
from tyre_ros.core.vehicle_frames import Wrench, vehicle_wrench
from tyre_ros.core.vehicle_sync import (
    TIMED_INPUTS,
    VEHICLE_INPUTS,
    STATE_KEYS,
    VehicleInput,
    VehicleSync,
    derive_samples,
    effective_timeout,
)
from tyre_ros.replay import engine
from tyre_ros.replay.inputs import Layout

VEHICLE_PREFIX = 'vehicle.'
_TYPES = {'odom': ODOMETRY, 'joint_states': JOINT_STATE, 'imu': IMU}
FLOAT64 = 'std_msgs/msg/Float64'
_SUFFIX = {'odom': 'odom', 'joint_states': 'joint_states', 'imu': 'imu'}


@dataclass(frozen=True)
class VehicleTopics:
    odom: str
    joint_states: str
    imu: str | None


@dataclass
class VehicleReplay(engine.Replay):
    """A ``Replay`` with the vehicle outputs."""

    vehicle: Any = None
    topics: VehicleTopics | None = None
    #: ``vehicle_wrench``: stamps and values [n, 6] (force x y z, torque x y z)
    wrench_t_ns: npt.NDArray[np.int64] = field(
        default_factory=lambda: np.zeros(0, dtype=np.int64))
    wrench: npt.NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 6)))
    #: per wheel: the derived wheel-state columns (STATE_KEYS), one value per computation
    states: dict[str, dict[str, npt.NDArray[np.float64]]] = field(default_factory=dict)


def find_topics(bag: Bag, odom: str | None = None, joint_states: str | None = None,
                imu: str | None = None) -> VehicleTopics:
    """The topics to read: given, or the bag's only topic of the type (several: the one
    named ``.../odom``, ``.../joint_states``, ``.../imu``). No IMU topic: none."""
    chosen: dict[str, str | None] = {}
    for name, given in (('odom', odom), ('joint_states', joint_states), ('imu', imu)):
        msg_type = _TYPES[name]
        if given:
            info = bag.topics.get(given)
            if info is None or info.msg_type != msg_type:
                raise BagError(f'--{name.replace("_", "-")}-topic {given}: the bag has no '
                               f'{msg_type} topic of that name; {msg_type} topics: '
                               f'{_of_type(bag, msg_type) or "none"}', source=str(bag.path))
            chosen[name] = given
            continue
        candidates = _of_type(bag, msg_type)
        if len(candidates) > 1:
            named = [t for t in candidates if t.rsplit('/', 1)[-1] == _SUFFIX[name]]
            candidates = named if len(named) == 1 else candidates
        if len(candidates) == 1:
            chosen[name] = candidates[0]
        elif not candidates and name == 'imu':
            chosen[name] = None
        else:
            what = 'several' if candidates else 'no'
            raise BagError(f'{what} {msg_type} topics in the bag ({", ".join(candidates)}): '
                           f'name one with --{name.replace("_", "-")}-topic', source=str(bag.path))
    odom_topic, joints_topic = chosen['odom'], chosen['joint_states']
    assert odom_topic is not None and joints_topic is not None
    return VehicleTopics(odom_topic, joints_topic, chosen['imu'])


def _of_type(bag: Bag, msg_type: str) -> list[str]:
    return sorted(t for t, info in bag.topics.items() if info.msg_type == msg_type)


def _vehicle(values: Mapping[str, Any], vehicle: Any) -> Any:
    if vehicle is not None:
        return vehicle
    mapping = {k[len(VEHICLE_PREFIX):]: v for k, v in values.items()
               if k.startswith(VEHICLE_PREFIX)}
    if not mapping:
        raise BagError('no vehicle description: the bag has no recorded vehicle.* parameters; '
                       'give --vehicle FILE (e.g. config/vehicle.yaml)')
    from tyre_ros.core.vehicle import vehicle_from_mapping
    return vehicle_from_mapping(mapping, source='recorded vehicle.* parameters',
                                prefix=VEHICLE_PREFIX)


def run_vehicle_replay(bag: Bag, *, vehicle: Any = None, topics: VehicleTopics | None = None,
                       namespace: str | None = None,
                       overrides: Mapping[str, Any] | None = None, use_recorded: bool = True,
                       exact: bool = True, node: str | None = None,
                       progress: Callable[[int], None] | None = None) -> VehicleReplay:
    """Align and evaluate a vehicle recording (module docstring). ``vehicle``: a
    ``Vehicle`` (``--vehicle FILE``), else the recorded ``vehicle.*`` parameters."""
    from tyre_ros.node.ros_params import ModelBuilder
    topics = topics or find_topics(bag)
    overrides = dict(overrides or {})
    notes: list[str] = [f'vehicle inputs: {topics.odom}, {topics.joint_states}, '
                        f'{topics.imu or "no IMU (ax = ay = 0)"}']
    reset_topics = [t for t in bag.topics if t.endswith(engine.RESET_TOPIC_SUFFIX)]
    inputs = {topics.odom: 'odom', topics.joint_states: 'joint_states'}
    if topics.imu:
        inputs[topics.imu] = 'imu'
    # per-wheel camber topics (<ns>/<wheel>/camber, Float64): which are used is known once
    # the namespace and the wheels are
    for name, info in bag.topics.items():
        if name.endswith('/camber') and info.msg_type == FLOAT64 and name not in inputs:
            inputs[name] = 'camber'
    wanted = [*inputs, engine.PARAMETER_EVENTS, *reset_topics]
    stream: list[tuple[int, int, str, bytes]] = []
    others: dict[str, list[tuple[int, int, bytes]]] = {t: [] for t in wanted}
    for n, msg in enumerate(bag.messages(wanted)):
        if msg.topic in inputs:
            kind = inputs[msg.topic]
            stream.append((n, msg.log_time_ns, kind if kind != 'camber' else msg.topic,
                           bytes(msg.data)))
        else:
            others[msg.topic].append((n, msg.log_time_ns, bytes(msg.data)))
        if progress is not None and n % 65536 == 0:
            progress(n)
    node_name, changes = engine.recorded_parameter_changes(
        others[engine.PARAMETER_EVENTS] if use_recorded else [], node)
    if node_name:
        notes.append(f'parameters recorded by {node_name}: {len(changes)} event(s)')
    if namespace is None:   # the recording node's namespace, else the odometry topic's
        namespace = (node_name or topics.odom).rpartition('/')[0]
    reset_topic = f'{node_name or namespace + "/tyre_node"}{engine.RESET_TOPIC_SUFFIX}'
    resets = [o for o, _, _ in others.get(reset_topic, [])]
    values = engine.node_defaults()
    builder = ModelBuilder()
    pending = list(changes)
    if pending and pending[0][0] <= (stream[0][0] if stream else 0):
        values.update(pending.pop(0)[2])   # the snapshot taken when recording started
    values.update(overrides)
    values['inputs'] = 'vehicle'
    car = _vehicle(values, vehicle)
    model = builder.candidate(values, changed=['magic_formula.tir_file'])
    builder.commit()
    segments = [engine.Segment(0, None, dict(values), model)]
    policy = str(values['publish_on'])
    sync = VehicleSync(car.wheels, car.wheel_joints, car.steer_joints, policy=policy,
                       timeouts={n: effective_timeout(values, n) for n in TIMED_INPUTS})
    camber_of = {f'{namespace}/{w}/camber': i for i, w in enumerate(car.wheels)}
    stream = [e for e in stream if e[2] in _TYPES or e[2] in camber_of]
    if any(e[2] in camber_of for e in stream):
        notes.append('camber from ' + ', '.join(sorted({e[2] for e in stream
                                                         if e[2] in camber_of})))
    scratch = InputSync(car.wheels, policy, float(values['input_timeout']))
    ticks = _ticks(policy, bag, namespace, car.wheels, values, stream, notes)

    samples: list[tuple[Sample, int]] = []
    calls: list[int] = []
    reset_marks: list[int] = []
    triggers: list[tuple[VehicleInput, list[Sample]]] = []
    states: dict[str, dict[str, list[float]]] = {
        w: {k: [] for k in STATE_KEYS} for w in car.wheels}
    seg = 0
    p_i = r_i = t_i = 0

    def compute(trigger: VehicleInput) -> None:
        mine, columns, _ = derive_samples(car, trigger)
        if not mine:
            return
        calls.append(len(samples))
        samples.extend((s, seg) for s in mine)
        triggers.append((trigger, mine))
        for i, s in enumerate(mine):
            for key in STATE_KEYS:
                states[s.wheel][key].append(columns[key][i])

    def catch_up(order: int) -> None:
        nonlocal seg, p_i, r_i, t_i
        while True:
            o_p = pending[p_i][0] if p_i < len(pending) else order
            o_r = resets[r_i] if r_i < len(resets) else order
            o_t = ticks[t_i][0] if t_i < len(ticks) else order
            first = min(o_p, o_r, o_t)
            if first >= order:
                return
            if o_p == first:
                seg = engine._apply(pending[p_i], values, overrides, builder, scratch,
                                    segments, notes)
                for name in TIMED_INPUTS:
                    sync.set_timeout(name, effective_timeout(values, name))
                p_i += 1
            elif o_r == first:
                reset_marks.append(len(samples))
                r_i += 1
            else:
                trigger = sync.tick(ticks[t_i][1])
                if trigger is not None:
                    compute(trigger)
                t_i += 1

    bad = dict.fromkeys(VEHICLE_INPUTS, 0)
    for order, t_ns, name, raw in stream:
        catch_up(order)
        try:
            if name == 'odom':
                o = decode_odometry(raw)
                trigger = sync.feed_odom(o.stamp_ns, o.vx, o.vy, o.yaw_rate, t_ns)
            elif name == 'joint_states':
                j = decode_joint_state(raw)
                trigger = sync.feed_joints(j.stamp_ns, j.names, j.position, j.velocity, t_ns)
            elif name in camber_of:
                try:
                    value = float64_value(raw)
                except ValueError:          # as the node: taken as NaN
                    value = float('nan')
                sync.feed_camber(camber_of[name], value, t_ns)
                trigger = None
            else:
                m = decode_imu(raw)
                sync.feed_imu(m.stamp_ns, m.ax, m.ay, t_ns)
                trigger = None
        except ValueError:
            bad[name] += 1
            continue
        if trigger is not None:
            compute(trigger)
    catch_up(1 << 62)
    for name, count in bad.items():
        if count:
            notes.append(f'{count} {name} message(s) did not decode (ignored, as the node does)')
    missing = sync.missing_joints()
    if missing:
        notes.append(f'joints never in {topics.joint_states}: {", ".join(missing)} (their '
                     'wheels are invalid)')
    for problem in sync.problems.values():
        notes.append(f'last problem: {problem}')
    wheels = engine._evaluate(car.wheels, samples, segments, exact)
    if any(g.values.get('dynamics') == 'relaxation' for g in segments):
        engine._evaluate_dynamics(car.wheels, samples, calls, reset_marks, segments, wheels)
    wrench_t, wrench = _vehicle_wrenches(car, wheels, triggers)
    layout = Layout(namespace, tuple(car.wheels), ())
    return VehicleReplay(layout, segments, wheels, policy, bool(node_name), notes,
                         vehicle=car, topics=topics, wrench_t_ns=wrench_t, wrench=wrench,
                         states={w: {k: np.asarray(v, dtype=np.float64) for k, v in c.items()}
                                 for w, c in states.items()})


def _vehicle_wrenches(car: Any, wheels: Mapping[str, engine.WheelReplay],
                      triggers: Sequence[tuple[VehicleInput, list[Sample]]]
                      ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """``vehicle_wrench`` for every computation in which every wheel published a wrench, as
    the node sums them (same floats, same order)."""
    cols = {w: {name: data.column(name).tolist() for name in ('fx', 'fy', 'mx', 'my', 'mz',
                                                                'status')}
            for w, data in wheels.items()}
    fz = {w: data.inputs['fz'].tolist() for w, data in wheels.items()}
    position = dict.fromkeys(wheels, 0)
    stamps: list[int] = []
    rows: list[tuple[float, ...]] = []
    n_wheels = len(car.wheels)
    for trigger, mine in triggers:
        got = {}
        for s in mine:
            i = position[s.wheel]
            position[s.wheel] += 1
            c = cols[s.wheel]
            if c['status'][i] == Status.OK:
                got[s.wheel] = Wrench(c['fx'][i], c['fy'][i], wrench_fz(fz[s.wheel][i]),
                                      c['mx'][i], c['my'][i], c['mz'][i])
        if len(got) == n_wheels:
            stamps.append(trigger.stamp_ns)
            rows.append(tuple(vehicle_wrench(car.wheel_x, car.wheel_y, trigger.steer,
                                             [got[w] for w in car.wheels])))
    return (np.asarray(stamps, dtype=np.int64),
            np.asarray(rows, dtype=np.float64).reshape(-1, 6))


def _ticks(policy: str, bag: Bag, namespace: str, wheels: Sequence[str],
           values: Mapping[str, Any], stream: Sequence[tuple[int, int, str, bytes]],
           notes: list[str]) -> list[tuple[int, int]]:
    """Timer decisions (order, t_ns): the recorded vehicle_wrench / wrench log times (the
    tick times), else a regular grid over the input stream."""
    if policy != 'timer':
        return []
    recorded = [f'{namespace}/vehicle_wrench', *(f'{namespace}/{w}/wrench' for w in wheels)]
    present = [t for t in recorded if t in bag.topics]
    if present:
        times = sorted({m.log_time_ns for m in bag.messages(present)})
        if times:
            notes.append(f'timer ticks taken from {len(times)} recorded output times')
            orders = [o for o, _, _, _ in stream]
            t_in = np.asarray([t for _, t, _, _ in stream], dtype=np.int64)
            positions = np.searchsorted(t_in, np.asarray(times, dtype=np.int64), side='right')
            return [(orders[p - 1] if p else -1, t)
                    for p, t in zip(positions.tolist(), times, strict=True)]
    if not stream:
        return []
    period = int(round(1e9 / float(values['rate_hz'])))
    grid = list(range(stream[0][1] + period, stream[-1][1] + 1, period))
    t_in = np.asarray([t for _, t, _, _ in stream], dtype=np.int64)
    positions = np.searchsorted(t_in, np.asarray(grid, dtype=np.int64), side='right')
    notes.append(f'timer ticks on a {values["rate_hz"]} Hz grid ({len(grid)} ticks)')
    return [(stream[p - 1][0] if p else -1, t)
            for p, t in zip(positions.tolist(), grid, strict=True)]


def wants_vehicle(bag: Bag, args: Any) -> bool:
    """Vehicle replay: asked for (``--vehicle`` or a topic option), or the bag has
    odometry and joint states but no tyre_node wheel inputs (``--map`` means wheel inputs)."""
    if getattr(args, 'vehicle', None) or getattr(args, 'odom_topic', None) or \
            getattr(args, 'joint_states_topic', None) or getattr(args, 'imu_topic', None):
        return True
    if getattr(args, 'maps', None):
        return False
    from tyre_ros.replay.inputs import discover
    wheel_inputs = any(names - {'camber'} for wheels in discover(bag).values()
                       for names in wheels.values())   # camber alone: a vehicle recording
    return not wheel_inputs and bool(_of_type(bag, ODOMETRY)) and bool(
        _of_type(bag, JOINT_STATE))


def load_vehicle_file(path: str) -> Any:
    """A ``Vehicle`` from a YAML file (a ROS params file or a ``vehicle:`` mapping)."""
    try:
        from tyre_ros.config import load_vehicle  # type: ignore[attr-defined]
    except ImportError:
        from tyre_ros.config import read_yaml
        from tyre_ros.core.vehicle import vehicle_from_document
        return vehicle_from_document(read_yaml(path), source=path)
    return load_vehicle(path)


def replay_from_args(bag: Bag, args: Any, overrides: Mapping[str, Any],
                     progress: Callable[[int], None] | None = None) -> VehicleReplay:
    """``tyre-ros replay --vehicle ...``: the CLI options to ``run_vehicle_replay``."""
    car = None
    if getattr(args, 'vehicle', None):
        car = load_vehicle_file(args.vehicle)
    topics = find_topics(bag, args.odom_topic, args.joint_states_topic, args.imu_topic)
    return run_vehicle_replay(bag, vehicle=car, topics=topics, namespace=args.namespace,
                              overrides=overrides,
                              use_recorded=not args.ignore_recorded_params,
                              exact=not args.fast, progress=progress)


def add_vehicle_options(parser: Any) -> None:
    """The vehicle-replay options of ``tyre-ros replay``."""
    group = parser.add_argument_group(
        'vehicle bags (odometry, joint states, IMU; as tyre_node with inputs: vehicle)')
    group.add_argument('--vehicle', metavar='FILE',
                       help='vehicle description YAML (config/vehicle.yaml); default: the '
                            'vehicle.* parameters recorded by the node')
    group.add_argument('--odom-topic', metavar='TOPIC',
                       help='nav_msgs/Odometry topic (default: the one in the bag)')
    group.add_argument('--joint-states-topic', metavar='TOPIC',
                       help='sensor_msgs/JointState topic (default: the one in the bag)')
    group.add_argument('--imu-topic', metavar='TOPIC',
                       help='sensor_msgs/Imu topic (default: the one in the bag, if any)')


@dataclass(frozen=True)
class VehicleWrenchComparison:
    recorded: int
    replayed: int
    identical: int   #: recorded messages with a replayed one of the same stamp and values

    @property
    def same(self) -> bool:
        return self.recorded == self.replayed == self.identical

    def text(self) -> str:
        verdict = 'identical' if self.same else 'differs'
        return (f'vehicle_wrench: recorded {self.recorded}, replayed {self.replayed}, '
                f'identical {self.identical}: {verdict}')


def compare_vehicle_wrench(bag: Bag, replay: engine.Replay) -> VehicleWrenchComparison | None:
    """The replayed ``vehicle_wrench`` against the one recorded in ``bag`` (None when the
    replay is not a vehicle replay or the bag has none)."""
    from tyre_ros.replay.compare import pair_in_order, recorded_wrenches
    if not isinstance(replay, VehicleReplay):
        return None
    topic = f'{replay.layout.namespace}/vehicle_wrench'
    if topic not in bag.topics:
        return None
    stamps, values = recorded_wrenches(bag, topic)
    pairs = pair_in_order(replay.wrench_t_ns.tolist(), stamps.tolist())
    same = sum(int(np.array_equal(replay.wrench[i], values[j])) for i, j in pairs)
    return VehicleWrenchComparison(int(stamps.size), int(replay.wrench_t_ns.size), same)
