"""The node's vehicle front end (``inputs: vehicle``): odometry, joint states, IMU in.

Subscribes (relative names, remappable) ``odom`` (``nav_msgs/Odometry``: twist in the base
frame, REP-105), ``joint_states`` (``sensor_msgs/JointState``: wheel spin velocities and steer
positions, found by name in any order and any subset per message) and ``imu``
(``sensor_msgs/Imu``, optional: linear acceleration; without it ax = ay = 0). Messages are
taken raw (CDR), recorded as received and decoded with ``tyre_ros.bag.vehicle_msgs``;
``tyre_ros.core.vehicle_sync.VehicleSync`` decides when to compute (the replay runs the same
decisions), ``tyre_ros.core.vehicle.wheel_states`` derives each wheel's speed, slip, slip
angle and load, and those go through the node's own computation path (``TyreNode._compute``)
as the per-wheel topics do. Wrenches are stamped with the header stamp of the triggering
odometry or joint-state message.

Also published: ``vehicle_wrench`` (``geometry_msgs/WrenchStamped`` in the base frame, the
sum of the tyre forces and their moment about the base origin,
``tyre_ros.core.vehicle_frames``) and, when ``tf2_msgs`` is importable and ``publish_tf`` is
true, each wheel's contact frame on ``/tf`` (child ``<frame_id_template>`` of the base frame,
at the contact point, turned by the steer angle, z up), so that RViz and Foxglove place the
per-wheel arrows. Without tf2_msgs the node says so once at start-up; ``vehicle_wrench``
(in the base frame, which the odometry's TF tree already has) is displayable anyway.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Final

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.qos import QoSProfile
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64

from tyre_ros.bag.vehicle_msgs import (
    IMU,
    JOINT_STATE,
    ODOMETRY,
    decode_imu,
    decode_joint_state,
    decode_odometry,
)
from tyre_ros.core.conventions import status_text, wrench_fz
from tyre_ros.core.vehicle_frames import Wrench, contact_poses, vehicle_wrench
from tyre_ros.core.vehicle_sync import (
    TIMED_INPUTS,
    VEHICLE_INPUTS,
    VehicleInput,
    VehicleSync,
    derive_samples,
    effective_timeout,
)
from tyre_ros.node.diagnostics import (
    ERROR,
    OK,
    STALE,
    WARN,
    WheelCounters,
    hardware_id,
    status_name,
)
from tyre_ros.node.input_options import input_qos
from tyre_ros.node.messages import WrenchStampedEncoder, float64_value

if TYPE_CHECKING:
    from tyre_ros.node.tyre_node import TyreNode

VEHICLE_PREFIX: Final[str] = 'vehicle.'
FLOAT64: Final[str] = 'std_msgs/msg/Float64'
INPUT_TYPES: Final[dict[str, tuple[Any, str]]] = {
    'odom': (Odometry, ODOMETRY), 'joint_states': (JointState, JOINT_STATE), 'imu': (Imu, IMU)}


# --- vehicle.* parameters ---------------------------------------------------------------------

def _spec_text(spec: Any) -> str:
    unit = str(getattr(spec, 'unit', ''))
    rng = spec.range_text() if hasattr(spec, 'range_text') else ''
    text = str(getattr(spec, 'description', '')) or spec.name
    if unit and unit != '-':
        text += f' Unit: {unit}.'
    if rng:
        text += f' Range: {rng}.'
    return text + ' Read-only (inputs: vehicle).'


def declare_vehicle(node: Any) -> dict[str, Any]:
    """Declare ``vehicle.<name>`` for every field of ``VEHICLE_SCHEMA`` (read-only); return
    ``{ros name: value}``. Numbers may be written as integers (dynamic typing; the core
    validator converts them and names a bad one)."""
    from tyre_ros.core.vehicle import VEHICLE_SCHEMA
    values: dict[str, Any] = {}
    for spec in VEHICLE_SCHEMA:
        name = VEHICLE_PREFIX + spec.name
        default: Any = list(spec.default) if isinstance(spec.default, tuple) else spec.default
        descriptor = ParameterDescriptor(name=name, description=_spec_text(spec),
                                         read_only=True)
        if str(getattr(spec, 'kind', '')).startswith('double'):
            descriptor.dynamic_typing = True
        param = node.declare_parameter(name, default, descriptor)
        value = param.value
        values[name] = list(value) if isinstance(value, (list, tuple)) or \
            type(value).__name__ == 'array' else value
    return values


def vehicle_from_values(values: Mapping[str, Any], source: str = 'tyre_node parameters') -> Any:
    """The validated ``Vehicle`` from ``vehicle.*`` parameter values (errors name
    ``vehicle.<key>``)."""
    from tyre_ros.core.vehicle import vehicle_from_mapping
    mapping = {k[len(VEHICLE_PREFIX):]: v for k, v in values.items()
               if k.startswith(VEHICLE_PREFIX)}
    return vehicle_from_mapping(mapping, source=source, prefix=VEHICLE_PREFIX)


def make_sync(vehicle: Any, values: Mapping[str, Any]) -> VehicleSync:
    """The aligner for ``vehicle`` with the node settings (policy, timeouts)."""
    return VehicleSync(vehicle.wheels, vehicle.wheel_joints, vehicle.steer_joints,
                       policy=str(values['publish_on']),
                       timeouts={n: effective_timeout(values, n) for n in TIMED_INPUTS})


# --- one computation, shared with the replay ----------------------------------------------------

def total_wrench(vehicle: Any, steer: Sequence[float],
                 wrenches: Mapping[str, Wrench]) -> Wrench | None:
    """``vehicle_wrench`` from every wheel's published wrench; None unless every wheel has
    one (a partial sum would be a wrong total)."""
    if len(wrenches) != len(vehicle.wheels):
        return None
    return vehicle_wrench(vehicle.wheel_x, vehicle.wheel_y, steer,
                          [wrenches[w] for w in vehicle.wheels])


def kinematics_reason(code: int) -> str:
    """The reason the kinematics rejected a wheel (``wheel_states`` status codes are the
    shared ``Status`` codes)."""
    return f'wheel state: {status_text(code)}'


# --- the node front end ------------------------------------------------------------------------

class VehicleFrontEnd:
    """Subscriptions, decoding, alignment and the vehicle outputs of one ``TyreNode``."""

    def __init__(self, node: TyreNode, values: dict[str, Any]) -> None:
        """Declare ``vehicle.*`` (``values`` gains them) and build the vehicle and aligner;
        ``start`` creates the subscriptions and publishers."""
        self.node = node
        self._values = values
        values.update(declare_vehicle(node))
        self.vehicle = vehicle_from_values(values)
        self.sync = make_sync(self.vehicle, values)
        self.wheels: tuple[str, ...] = tuple(self.vehicle.wheels)
        self.vehicle_published = 0
        self.decode_errors: dict[str, int] = dict.fromkeys(VEHICLE_INPUTS, 0)
        #: the last odometry child_frame_id seen (a mismatch with base_frame is logged)
        self.odom_child_frame = str(self.vehicle.base_frame)
        self.subscriptions: dict[str, Any] = {}
        self.topic_names: dict[str, str] = {}
        self.qos: dict[str, QoSProfile] = {}

    def start(self, base_qos: QoSProfile, output_qos: QoSProfile) -> None:
        node, values = self.node, self._values
        handlers = {'odom': self._on_odom, 'joint_states': self._on_joint_states,
                    'imu': self._on_imu}
        from tyre_ros.node.tyre_node import QOS_OVERRIDES, own_qos  # the QoS overrides
        for name, (msg_class, _) in INPUT_TYPES.items():
            qos = own_qos(input_qos(base_qos, name, values))
            sub = node.create_subscription(msg_class, name, handlers[name], qos, raw=True,
                                           qos_overriding_options=QOS_OVERRIDES)
            self.subscriptions[name] = sub
            self.topic_names[name] = sub.topic_name
            self.qos[name] = qos
        # optional per-wheel camber (Float64, as in wheel-topic mode; 0 until received)
        camber_qos = input_qos(base_qos, 'camber', values)
        for index, wheel in enumerate(self.wheels):
            def on_camber(raw: bytes, index: int = index, key: str = f'{wheel}/camber') -> None:
                self._on_camber(index, key, raw)
            sub = node.create_subscription(Float64, f'{wheel}/camber', on_camber,
                                           own_qos(camber_qos), raw=True,
                                           qos_overriding_options=QOS_OVERRIDES)
            self.subscriptions[f'{wheel}/camber'] = sub
            self.topic_names[f'{wheel}/camber'] = sub.topic_name
            self.qos[f'{wheel}/camber'] = sub.qos_profile
        base = str(self.vehicle.base_frame)
        self.wrench_pub = node.create_publisher(WrenchStamped, 'vehicle_wrench',
                                                own_qos(output_qos),
                                                qos_overriding_options=QOS_OVERRIDES)
        self.wrench_enc = WrenchStampedEncoder(base)
        node._topic_names[self.wrench_pub] = self.wrench_pub.topic_name
        self.tf_pub: Any = None
        self._tf_class: Any = None
        if bool(values.get('publish_tf', True)):
            try:
                from tf2_msgs.msg import TFMessage
            except ImportError:
                node.get_logger().warning(
                    'tf2_msgs is not installed: the contact frames are not published on /tf '
                    f'(<wheel>/wrench stays in its contact frame; vehicle_wrench is in {base})')
            else:
                self._tf_class = TFMessage
                self.tf_pub = node.create_publisher(TFMessage, '/tf', 100)

    def register_recording(self, recorder: Any) -> None:
        for name, (_, type_name) in INPUT_TYPES.items():
            recorder.add_topic(self.topic_names[name], type_name, self.qos[name])
        for wheel in self.wheels:
            key = f'{wheel}/camber'
            recorder.add_topic(self.topic_names[key], FLOAT64, self.qos[key])
        recorder.add_topic(self.wrench_pub.topic_name, 'geometry_msgs/msg/WrenchStamped',
                           self.wrench_pub.qos_profile)

    def set_timeouts(self, values: Mapping[str, Any]) -> None:
        for name in TIMED_INPUTS:
            self.sync.set_timeout(name, effective_timeout(values, name))

    # --- inputs ------------------------------------------------------------------------------

    def _receive(self, name: str, raw: bytes) -> int:
        t_ns = self.node._now_ns()
        recorder = self.node._recorder
        if recorder is not None:
            recorder.on_input(self.topic_names[name], raw, t_ns)
        return t_ns

    def _after_input(self) -> None:
        """As the node's own input path: the ``publish_on: timer`` computation and
        /diagnostics from here when due (timers starve under an input flood)."""
        ticks = getattr(self.node, '_ticks', None)
        if ticks is not None and ticks.from_input(self.node._now_ns()):
            self.node._on_tick()
            return
        report = getattr(self.node, '_report', None)
        if report is not None and time.monotonic_ns() >= report.due_ns:
            self.node._publish_diagnostics()

    def _bad(self, name: str, exc: Exception) -> None:
        self.decode_errors[name] += 1
        self.sync.problems[name] = f'message not decoded: {exc}'
        self.node.get_logger().warning(f'{self.topic_names[name]}: {exc}; message ignored',
                                       throttle_duration_sec=5.0)

    def _on_odom(self, raw: bytes) -> None:
        t_ns = self._receive('odom', raw)
        try:
            m = decode_odometry(raw)
        except ValueError as exc:
            self._bad('odom', exc)
            return
        if m.child_frame_id != self.odom_child_frame:
            self.odom_child_frame = m.child_frame_id
            if m.child_frame_id and m.child_frame_id != self.vehicle.base_frame:
                self.node.get_logger().warning(
                    f'{self.topic_names["odom"]}: child_frame_id {m.child_frame_id!r} is not '
                    f'vehicle.base_frame {self.vehicle.base_frame!r}; the twist is taken as '
                    'given in the base frame')
        trigger = self.sync.feed_odom(m.stamp_ns, m.vx, m.vy, m.yaw_rate, t_ns)
        if trigger is not None:
            self.compute(trigger)
        self._after_input()

    def _on_joint_states(self, raw: bytes) -> None:
        t_ns = self._receive('joint_states', raw)
        try:
            m = decode_joint_state(raw)
        except ValueError as exc:
            self._bad('joint_states', exc)
            return
        trigger = self.sync.feed_joints(m.stamp_ns, m.names, m.position, m.velocity, t_ns)
        if trigger is not None:
            self.compute(trigger)
        self._after_input()

    def _on_imu(self, raw: bytes) -> None:
        t_ns = self._receive('imu', raw)
        try:
            m = decode_imu(raw)
        except ValueError as exc:
            self._bad('imu', exc)
            return
        self.sync.feed_imu(m.stamp_ns, m.ax, m.ay, t_ns)
        self._after_input()

    def _on_camber(self, index: int, key: str, raw: bytes) -> None:
        t_ns = self._receive(key, raw)
        try:
            value = float64_value(raw)
        except ValueError as exc:
            self.node.get_logger().warning(f'{self.topic_names[key]}: {exc}; taken as NaN',
                                           throttle_duration_sec=5.0)
            value = float('nan')
        self.sync.feed_camber(index, value, t_ns)
        self._after_input()

    def on_tick(self) -> None:
        trigger = self.sync.tick(self.node._now_ns())
        if trigger is not None:
            self.compute(trigger)

    # --- computation -------------------------------------------------------------------------

    def compute(self, trigger: VehicleInput) -> None:
        node = self.node
        try:
            samples, columns, rejected = derive_samples(self.vehicle, trigger)
        except Exception as exc:  # the kinematics must never stop the node
            for wheel in self.wheels:
                c = node._counters[wheel]
                c.computed += 1
                c.invalid_total += 1
                c.last_reason = f'kinematics error: {exc}'
            node.get_logger().error(f'wheel states not derived: {exc}',
                                    throttle_duration_sec=5.0)
            return
        for i, code in rejected:
            c = node._counters[self.wheels[i]]
            c.computed += 1
            c.invalid[code] = c.invalid.get(code, 0) + 1
            c.invalid_total += 1
            c.last_reason = kinematics_reason(code)
        if not samples:
            return
        result = node._compute(samples, columns)
        if result is None:
            return
        status = result.status.tolist()
        wrenches = {}
        fx, fy, mz = result.fx.tolist(), result.fy.tolist(), result.mz.tolist()
        mx, my = result.mx.tolist(), result.my.tolist()
        for i, s in enumerate(samples):
            if not status[i]:
                wrenches[s.wheel] = Wrench(fx[i], fy[i], wrench_fz(s.fz), mx[i], my[i], mz[i])
        total = total_wrench(self.vehicle, trigger.steer, wrenches)
        stamp = trigger.stamp_ns
        if total is not None:
            node._publish_raw(self.wrench_pub, self.wrench_enc.encode(stamp, *total), stamp)
            self.vehicle_published += 1
        if self.tf_pub is not None:
            self._publish_tf(stamp, trigger.steer)

    def _publish_tf(self, stamp: int, steer: Sequence[float]) -> None:
        from geometry_msgs.msg import TransformStamped
        msg = self._tf_class()
        base = str(self.vehicle.base_frame)
        for wheel, pose, d in zip(self.wheels, contact_poses(
                self.vehicle.wheel_x, self.vehicle.wheel_y, steer), steer, strict=True):
            if not math.isfinite(d):
                continue
            t = TransformStamped()
            t.header.stamp.sec, t.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            t.header.frame_id = base
            t.child_frame_id = self.node._frame_id(wheel)
            t.transform.translation.x = pose.x
            t.transform.translation.y = pose.y
            t.transform.translation.z = pose.z
            t.transform.rotation.z = pose.qz
            t.transform.rotation.w = pose.qw
            msg.transforms.append(t)
        self.tf_pub.publish(msg)

    # --- diagnostics -------------------------------------------------------------------------

    def statuses(self, t_ns: int, counters: Mapping[str, WheelCounters], model: str,
                 period_s: float) -> list[DiagnosticStatus]:
        """One status per wheel, then one for the vehicle inputs."""
        sync = self.sync
        # may run on another thread than the inputs (the node's report guard): read the
        # mutable problem table once, as a copy
        problems_now = dict(sync.problems)
        stale = sync.stale(t_ns)
        missing = sync.missing_joints()
        never = [n for n in ('odom', 'joint_states') if not sync.received[n]]
        fqn = self.node.get_fully_qualified_name()  # unique across namespaces
        out = []
        for i, wheel in enumerate(self.wheels):
            joints = [j for j in (self.vehicle.wheel_joints[i], self.vehicle.steer_joints[i])
                      if j]
            c = counters[wheel]
            computed = c.computed - c._prev_computed
            invalid = c.invalid_total - c._prev_invalid
            c._prev_computed, c._prev_invalid = c.computed, c.invalid_total
            gone = [j for j in joints if j in missing]
            old = [n for n in (*('odom', 'imu'), *joints) if n in stale]
            problems = [problems_now[j] for j in joints if j in problems_now]
            if never or old:
                level = STALE
                message = '; '.join(
                    ([f'no {", ".join(never)} received'] if never else [])
                    + ([f'stale {", ".join(old)}'] if old else []))
            elif gone:
                level, message = ERROR, f'joint {", ".join(gone)} not in any joint_states'
            elif problems:
                level, message = ERROR, '; '.join(problems)
            elif computed and invalid >= computed:
                level, message = ERROR, f'invalid inputs: {c.last_reason}'
            elif invalid:
                level = WARN
                message = (f'{invalid} of {computed} computations had invalid inputs: '
                           f'{c.last_reason}')
            else:
                level, message = OK, 'ok'
            values = [KeyValue(key='model', value=model),
                      KeyValue(key='joints', value=', '.join(joints)),
                      KeyValue(key='computations', value=str(c.computed)),
                      KeyValue(key='wrenches published', value=str(c.published)),
                      KeyValue(key='invalid inputs', value=str(c.invalid_total)),
                      KeyValue(key='last invalid reason', value=c.last_reason)]
            out.append(DiagnosticStatus(level=level, name=status_name(fqn, wheel),
                                        message=message, hardware_id=hardware_id(fqn, wheel),
                                        values=values))
        level = OK
        parts = []
        if never:
            level, parts = STALE, [f'no {", ".join(never)} received']
        if any(n in stale for n in ('odom', 'imu')):
            level = STALE
            parts.append('stale ' + ', '.join(n for n in ('odom', 'imu') if n in stale))
        if missing:
            level = ERROR if level != STALE else level
            parts.append('missing joint ' + ', '.join(missing))
        for subject in ('odom', 'joint_states', 'imu'):
            if subject in problems_now:
                level = level if level in (STALE, ERROR) else WARN
                parts.append(f'{subject}: {problems_now[subject]}')
        ages = sync.ages(t_ns)
        values = [KeyValue(key=f'received {n}', value=str(sync.received[n]))
                  for n in VEHICLE_INPUTS]
        values += [KeyValue(key=f'age {n} [s]', value=f'{a:.3f}') for n, a in ages.items()]
        values += [KeyValue(key=f'timeout {n} [s]', value=f'{sync.timeouts[n]:g}')
                   for n in VEHICLE_INPUTS]
        values += [KeyValue(key='withheld (stale inputs)', value=str(sync.withheld_stale)),
                   KeyValue(key='vehicle wrenches published',
                            value=str(self.vehicle_published)),
                   KeyValue(key='missing joints', value=', '.join(missing)),
                   KeyValue(key='odom child_frame_id', value=self.odom_child_frame)]
        values += [KeyValue(key=f'undecodable {n}', value=str(c))
                   for n, c in self.decode_errors.items() if c]
        values += [KeyValue(key=f'problem {k}', value=v) for k, v in problems_now.items()]
        values.append(KeyValue(key='base frame', value=str(self.vehicle.base_frame)))
        out.append(DiagnosticStatus(level=level, name=status_name(fqn, 'vehicle inputs'),
                                    message='; '.join(parts) or 'ok',
                                    hardware_id=hardware_id(fqn, 'vehicle inputs'),
                                    values=values))
        return out
