"""``TyreNode``: wheel states in, tyre forces out (a thin adapter around the pure core).

Per wheel ``<w>`` (relative to the node namespace):

* subscribes ``<w>/speed``, ``<w>/slip``, ``<w>/alpha``, ``<w>/fz`` and optionally
  ``<w>/camber`` (``std_msgs/Float64``, MODEL.md section 1 units and signs);
* publishes ``<w>/wrench`` (``geometry_msgs/WrenchStamped``, the force the road applies to
  the tyre at the contact point, ISO-W) and ``<w>/patch`` (``diagnostic_msgs/DiagnosticArray``
  with the contact-patch state), plus one status per wheel on ``/diagnostics`` at 1 Hz.

When to compute is decided by ``tyre_ros.core.sync.InputSync`` (the same policy the replay
tool uses); the maths is ``TyreModel.evaluate`` through ``core.dynamics_state.WheelDynamics``
(``dynamics: relaxation``: ``step_transient`` from each wheel's transient state, reset by
the ``~/reset_dynamics`` service, whose calls go out on ``~/dynamics_reset`` for the
replay); parameters and their live validation are in ``ros_params``. Every input enters
through ``_on_input`` and every message leaves through ``_publish``: the recorder
(``record.path``) is plugged in at those two places.

With ``inputs: vehicle`` the per-wheel topics are replaced by ``odom``, ``joint_states`` and
``imu`` (``vehicle_inputs.VehicleFrontEnd``: its own entry points, recorded the same way);
the wheel states it derives go through ``_compute`` like the topic samples, and it adds
``vehicle_wrench``.
"""

from __future__ import annotations

import copy
import sys
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any, Final, Protocol

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.event_handler import QoSRequestedIncompatibleQoSInfo, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.serialization import serialize_message
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSPolicyKind,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.qos_overriding_options import QoSOverridingOptions
from std_msgs.msg import Float64, Float64MultiArray, Header
from std_srvs.srv import Trigger

from tyre_ros.core.conventions import wrench_fz
from tyre_ros.core.dynamics_state import WheelDynamics
from tyre_ros.core.errors import TyreModelError
from tyre_ros.core.models import ModelResult, TyreModel
from tyre_ros.core.sync import ALL_INPUTS, InputSync, Sample, TickSlots
from tyre_ros.node import ros_params
from tyre_ros.node.diagnostics import (
    ReportClock,
    ReportGuard,
    WheelCounters,
    hardware_id,
    status_name,
    wheel_status,
)
from tyre_ros.node.messages import (
    PATCH_VALUES_TYPE,
    PatchEncoder,
    PatchValuesEncoder,
    WrenchStampedEncoder,
    float64_value,
)
from tyre_ros.node.input_options import apply_timeouts, input_qos
from tyre_ros.node.main import params_files

NODE_NAME: Final[str] = 'tyre_node'
DIAGNOSTICS_PERIOD: Final[float] = 1.0  #: s
#: after start-up, how long discovery may take before the node first looks for a namesake;
#: it looks again after twice as long each time, up to every ``DUPLICATE_CHECK_MAX``, so a
#: namesake that is discovered late, or started later, is noticed too (warned about once)
DUPLICATE_CHECK_DELAY: Final[float] = 1.5  #: s
DUPLICATE_CHECK_MAX: Final[float] = 60.0  #: s
#: Output QoS: reliable publishers serve reliable and best-effort subscribers alike.
OUTPUT_QOS: Final[QoSProfile] = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                                           history=HistoryPolicy.KEEP_LAST)
#: The standard ROS QoS overriding of every input and output (not /diagnostics, /tf and
#: ~/dynamics_reset): read-only parameters
#: ``qos_overrides./<topic>.{subscription,publisher}.{history,depth,reliability,durability}``,
#: e.g. ``-p qos_overrides./car1/fl/speed.subscription.reliability:=reliable``. rclpy writes
#: the override into the profile it is given: pass each entity its own copy (``own_qos``).
QOS_OVERRIDES: Final[QoSOverridingOptions] = QoSOverridingOptions([
    QoSPolicyKind.HISTORY, QoSPolicyKind.DEPTH, QoSPolicyKind.RELIABILITY,
    QoSPolicyKind.DURABILITY])


def own_qos(qos: QoSProfile) -> QoSProfile:
    """A copy of ``qos`` for one publisher or subscription (QoS overrides change it)."""
    return copy.copy(qos)


class Recorder(Protocol):
    """What the node calls to record traffic (see ``open_recorder``)."""

    def add_topic(self, topic: str, msg_type: str, qos: QoSProfile) -> None: ...
    def on_input(self, topic: str, raw: bytes, t_ns: int) -> None: ...
    def on_output(self, topic: str, raw: bytes, t_ns: int) -> None: ...
    def on_parameters(self, node: str, values: dict[str, Any], *, new: bool,
                      t_ns: int) -> None: ...
    def status(self, name: str) -> DiagnosticStatus: ...
    def close(self) -> str | None: ...


class TyreNode(Node):
    """Tyre forces for several wheels from their speed, slip, slip angle and load."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        values = ros_params.declare_all(self)
        values = {name: ros_params.parameter_value(self.get_parameter(name))
                  for name in values}
        for name, value in list(values.items()):
            values[name] = ros_params.check_setting(name, value)
        self._values: dict[str, Any] = values
        # a relative .tir path is looked up next to the --params-file(s), then in the cwd
        self._builder = ros_params.ModelBuilder(params_files(
            [*sys.argv, *(kwargs.get('cli_args') or ())]))
        self._model: TyreModel = self._builder.candidate(
            values, changed=('magic_formula.tir_file',))
        self._builder.commit()

        #: ``inputs: vehicle``: odometry/joint states/IMU front end (vehicle_inputs.py)
        self._vehicle: Any = None
        if values['inputs'] == 'vehicle':
            from tyre_ros.node.vehicle_inputs import VehicleFrontEnd
            self._vehicle = VehicleFrontEnd(self, values)
        self._wheels: list[str] = ([str(w) for w in values['wheels']] if self._vehicle is None
                                   else list(self._vehicle.wheels))
        self._sync = InputSync(self._wheels, values['publish_on'], values['input_timeout'])
        apply_timeouts(values, self._sync, None)  # the per-input timeout.* settings
        self._dynamics = WheelDynamics(self._wheels, str(values['dynamics']),
                                       float(values['input_timeout']))
        #: <wheel>/patch (DiagnosticArray of strings) and/or <wheel>/patch_values (numbers)
        self._patch_strings = bool(values['patch.strings'])
        self._patch_numeric = bool(values['patch.numeric'])
        self._patch_every: int = self._patch_period(values)
        self._counters = {w: WheelCounters() for w in self._wheels}
        self._patch_count = dict.fromkeys(self._wheels, 0)
        #: patches decided but not yet published (see ``_flush_patches``)
        self._pending_patches: list[tuple[str, int, Mapping[str, Any], int, str]] = []
        self._recorder: Recorder | None = None
        self._node_clock = self.get_clock()
        self._now_ns: Callable[[], int] = time.time_ns
        self._use_sim_time(bool(self.get_parameter('use_sim_time').value))

        record_path = str(values['record.path'])
        if record_path:
            self._recorder = open_recorder(record_path, self, bool(values['record.fsync']))

        qos = QoSProfile(
            depth=int(values['qos.depth']), history=HistoryPolicy.KEEP_LAST,
            durability=DurabilityPolicy.VOLATILE,
            reliability=(ReliabilityPolicy.RELIABLE if values['qos.reliability'] == 'reliable'
                         else ReliabilityPolicy.BEST_EFFORT))
        self._input_qos = qos
        self._wrench_pub: dict[str, Publisher] = {}
        self._patch_pub: dict[str, Publisher] = {}
        self._wrench_enc: dict[str, WrenchStampedEncoder] = {}
        self._patch_enc: dict[str, PatchEncoder] = {}
        self._patch_values_pub: dict[str, Publisher] = {}
        self._patch_values_enc: dict[str, PatchValuesEncoder] = {}
        self._subscriptions_by_input: dict[tuple[str, str], Any] = {}
        self._topic_names: dict[Any, str] = {}
        for wheel in self._wheels:
            frame = self._frame_id(wheel)
            self._wrench_pub[wheel] = self.create_publisher(
                WrenchStamped, f'{wheel}/wrench', own_qos(OUTPUT_QOS),
                qos_overriding_options=QOS_OVERRIDES)
            if self._patch_strings:
                self._patch_pub[wheel] = self.create_publisher(
                    DiagnosticArray, f'{wheel}/patch', own_qos(OUTPUT_QOS),
                    qos_overriding_options=QOS_OVERRIDES)
            if self._patch_numeric:
                self._patch_values_pub[wheel] = self.create_publisher(
                    Float64MultiArray, f'{wheel}/patch_values', own_qos(OUTPUT_QOS),
                    qos_overriding_options=QOS_OVERRIDES)
                self._patch_values_enc[wheel] = PatchValuesEncoder()
            self._wrench_enc[wheel] = WrenchStampedEncoder(frame)
            self._patch_enc[wheel] = PatchEncoder(
                f'{self.get_name()}: {wheel} patch', wheel, frame)
            for name in ALL_INPUTS if self._vehicle is None else ():
                self._subscribe(wheel, name, input_qos(qos, name, values))
        if self._vehicle is not None:
            self._vehicle.start(qos, OUTPUT_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', OUTPUT_QOS)
        #: one message per ~/reset_dynamics call (stamp = when), recorded for the replay
        self._reset_pub = self.create_publisher(Header, '~/dynamics_reset', OUTPUT_QOS)
        self._reset_srv = self.create_service(Trigger, '~/reset_dynamics',
                                              self._on_reset_dynamics)
        for pub in [*self._wrench_pub.values(), *self._patch_pub.values(),
                    *self._patch_values_pub.values(), self._diag_pub, self._reset_pub]:
            self._topic_names[pub] = pub.topic_name
        if self._recorder is not None:
            self._recorder_topics()
            self._recorder.on_parameters(self.get_fully_qualified_name(), dict(values),
                                         new=True, t_ns=self._now_ns())
        self._diag_msg = DiagnosticArray()
        #: the report schedule; the timer runs 4x faster and reports when one is due, and
        #: ``_on_input`` reports when due too (a flood delays timers: see ReportClock)
        self._report = ReportClock(DIAGNOSTICS_PERIOD)
        self._diag_lock = threading.Lock()  # the executor and the guard thread both report
        self._diag_timer = self.create_timer(DIAGNOSTICS_PERIOD / 4, self._publish_diagnostics)
        self._diag_guard = ReportGuard(self._report, self._publish_diagnostics)
        self._duplicate_timer: Any = self.create_timer(DUPLICATE_CHECK_DELAY,
                                                       self._check_duplicate_name)
        self._tick_timer = None
        #: publish_on: timer: one computation a period, from the timer or, when a flood
        #: holds the timer back, from the input path (see TickSlots)
        self._ticks: TickSlots | None = None
        if values['publish_on'] == 'timer':
            period = 1.0 / float(values['rate_hz'])
            self._ticks = TickSlots(round(period * 1e9), self._now_ns())
            self._tick_timer = self.create_timer(period, self._on_timer)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._warn_unknown_parameters()
        self.get_logger().info(
            f'serving wheels {", ".join(self._wheels)} with the {self._model_text()} model, '
            f'publish_on={values["publish_on"]}, inputs {values["qos.reliability"]} '
            f'depth {values["qos.depth"]}')
        self._diag_guard.start()

    def _warn_unknown_parameters(self) -> None:
        """A warning for every override (``-p``, params file) that names no parameter of
        this node (the node declares its parameters; rclpy ignores other overrides)."""
        from tyre_ros.core.vehicle import VEHICLE_SCHEMA
        from tyre_ros.node.vehicle_inputs import VEHICLE_PREFIX
        known = {*self._parameters, *(VEHICLE_PREFIX + spec.name for spec in VEHICLE_SCHEMA)}
        for text in ros_params.unknown_parameters(self._parameter_overrides, known):
            self.get_logger().warning(text)

    def _use_sim_time(self, sim: bool) -> None:
        """The node's time source, read once per input: the node clock under
        ``use_sim_time``; otherwise ROS time is the system clock (rcl reads CLOCK_REALTIME,
        as ``time.time_ns`` does) and ``time.time_ns`` costs 1/40 of ``Clock.now()``."""
        if sim:
            clock = self._node_clock
            self._now_ns = lambda: clock.now().nanoseconds
        else:
            self._now_ns = time.time_ns

    # --- inputs ---------------------------------------------------------------------------

    def _subscribe(self, wheel: str, name: str, qos: QoSProfile) -> None:
        topic = f'{wheel}/{name}'

        def on_message(raw: bytes) -> None:
            self._on_input(wheel, name, raw)

        def on_incompatible(info: QoSRequestedIncompatibleQoSInfo) -> None:
            self._on_incompatible_qos(wheel, topic, info)

        events = SubscriptionEventCallbacks(incompatible_qos=on_incompatible)
        # raw: the CDR bytes, decoded with struct (rclpy's deserialization costs ~4 us
        # per message) and recorded as received
        sub = self.create_subscription(Float64, topic, on_message, own_qos(qos),
                                       event_callbacks=events, raw=True,
                                       qos_overriding_options=QOS_OVERRIDES)
        self._subscriptions_by_input[(wheel, name)] = sub
        self._topic_names[(wheel, name)] = sub.topic_name  # resolved once, not per message

    def _on_input(self, wheel: str, name: str, raw: bytes) -> None:
        """The single entry point of every input message (serialized Float64)."""
        t_ns = self._now_ns()
        recorder = self._recorder
        if recorder is not None:
            recorder.on_input(self._topic_names[(wheel, name)], raw, t_ns)
        try:
            value = float64_value(raw)
        except ValueError as exc:  # cannot come from a typed DDS topic; never crash on it
            self.get_logger().warning(f'{wheel}/{name}: {exc}; taken as NaN',
                                      throttle_duration_sec=5.0)
            value = float('nan')
        sample = self._sync.feed(wheel, name, value, t_ns)
        if sample is not None:
            self._compute((sample,))  # looks at the report clock itself
        else:
            ticks = self._ticks
            if ticks is not None and ticks.from_input(t_ns):   # the timer waits in a flood
                self._on_tick()
            elif time.monotonic_ns() >= self._report.due_ns:  # timers starve under a flood
                self._publish_diagnostics()

    def _on_timer(self) -> None:
        ticks = self._ticks
        if ticks is not None and ticks.from_timer(self._now_ns()):
            self._on_tick()

    def _on_tick(self) -> None:
        if self._vehicle is not None:
            self._vehicle.on_tick()
            return
        samples = self._sync.tick(self._now_ns())
        if samples:
            self._compute(samples)

    def _on_incompatible_qos(self, wheel: str, topic: str,
                             info: QoSRequestedIncompatibleQoSInfo) -> None:
        self._counters[wheel].incompatible_qos += 1
        self.get_logger().warning(
            f'{topic}: a publisher offers an incompatible QoS (policy id '
            f'{info.last_policy_kind}, {info.total_count} so far); this subscription requests '
            f'{self._values["qos.reliability"]} - set qos.reliability to best_effort to accept '
            'every publisher')

    # --- computation and outputs ------------------------------------------------------------

    def _compute(self, samples: tuple[Sample, ...] | list[Sample],
                 state_columns: Mapping[str, Any] | None = None) -> ModelResult | None:
        """Evaluate, publish the valid wrenches, decide the patches; the result (None if the
        model failed). ``state_columns`` (vehicle mode: the derived wheel states, one value
        per sample) go into the patches in front of the model's columns."""
        model = self._model  # one read: a live swap takes effect at the next computation
        try:
            # steady: model.evaluate; relaxation: step_transient from each wheel's state
            result = self._dynamics.evaluate(model, samples)
        except Exception as exc:  # a model must never stop the node
            for s in samples:
                c = self._counters[s.wheel]
                c.computed += 1
                c.invalid_total += 1
                c.last_reason = f'model error: {exc}'
            self.get_logger().error(f'model evaluation failed: {exc}',
                                    throttle_duration_sec=5.0)
            return None
        status = result.status.tolist()
        fx, fy, mz = result.fx.tolist(), result.fy.tolist(), result.mz.tolist()
        mx, my = result.mx.tolist(), result.my.tolist()
        patch_every = self._patch_every
        patch_columns: Mapping[str, Any] | None = None  # built when a patch is due
        pending = self._pending_patches
        task_posted = bool(pending)  # a non-empty list always has its flush task posted
        for i, s in enumerate(samples):
            wheel = s.wheel
            counters = self._counters[wheel]
            counters.computed += 1
            code = status[i]
            if code:
                counters.count_invalid(code)
                continue
            raw = self._wrench_enc[wheel].encode(s.t_ns, fx[i], fy[i], wrench_fz(s.fz), mx[i],
                                                 my[i], mz[i])
            self._publish_raw(self._wrench_pub[wheel], raw, s.t_ns)
            counters.published += 1
            if patch_every:
                n = self._patch_count[wheel] + 1
                self._patch_count[wheel] = n
                if n % patch_every == 0:
                    if patch_columns is None:
                        patch_columns = result.patch_columns()
                        if state_columns:
                            patch_columns = {**state_columns, **patch_columns}
                    pending.append((wheel, s.t_ns, patch_columns, i, model.kind))
        if pending and not task_posted:
            self._post_flush()
        if time.monotonic_ns() >= self._report.due_ns:  # every computing path (ReportClock)
            self._publish_diagnostics()
        return result

    def _post_flush(self) -> None:
        """Publish the pending patches after the events already queued.

        A wrench is what a controller waits for; a patch (~13 us to format and encode,
        against 0.4 us for a wrench, and a second publish) is for people and plots. The
        EventsExecutor runs a task after the events queued before it, so the inputs of the
        other wheels that arrived during this computation are served, and their wrenches
        published, before these patches. One task serves every patch decided until it
        runs. Without an executor (or if it will not take the task) the patches go out at
        once.
        """
        executor = self.executor
        if executor is not None:
            try:
                executor.create_task(self._flush_patches)
                return
            except Exception as exc:  # a shut-down executor: publish now instead
                self.get_logger().debug(f'patch task not posted ({exc}); publishing now')
        self._flush_patches()

    def _flush_patches(self) -> None:
        """Encode and publish (and record) every pending patch, in the order decided."""
        pending, self._pending_patches = self._pending_patches, []
        strings, numeric = self._patch_strings, self._patch_numeric
        for wheel, t_ns, columns, index, kind in pending:
            if strings:
                try:
                    raw = self._patch_enc[wheel].encode(t_ns, columns, index, kind)
                except Exception as exc:  # never lose the other patches (or the node)
                    self.get_logger().error(f'{wheel}/patch not encoded: {exc}',
                                            throttle_duration_sec=5.0)
                else:
                    self._publish_raw(self._patch_pub[wheel], raw, t_ns)
            if numeric:
                try:
                    raw = self._patch_values_enc[wheel].encode(t_ns, columns, index)
                except Exception as exc:
                    self.get_logger().error(f'{wheel}/patch_values not encoded: {exc}',
                                            throttle_duration_sec=5.0)
                else:
                    self._publish_raw(self._patch_values_pub[wheel], raw, t_ns)

    def _publish_raw(self, publisher: Publisher, raw: bytes, t_ns: int) -> None:
        """The single exit point of every published message: CDR bytes, published and (when
        recording) recorded as they are."""
        publisher.publish(raw)
        recorder = self._recorder
        if recorder is not None:
            recorder.on_output(self._topic_names[publisher], raw, t_ns)

    def _publish_diagnostics(self) -> None:
        """One ``/diagnostics`` array, when a report is due (see ``ReportClock``); from the
        executor, or from ``ReportGuard``'s thread when the executor is late."""
        with self._diag_lock:
            self._publish_diagnostics_now()

    def _publish_diagnostics_now(self) -> None:
        period_s = self._report.take()
        if period_s is None:
            return
        t_ns = self._now_ns()
        model = self._model_text()
        fqn = self.get_fully_qualified_name()
        statuses = []
        if self._vehicle is not None:
            statuses = self._vehicle.statuses(t_ns, self._counters, model, period_s)
        for wheel in self._wheels if self._vehicle is None else ():
            w = self._sync.wheels[wheel]
            statuses.append(wheel_status(
                status_name(fqn, wheel), hardware_id(fqn, wheel), self._counters[wheel],
                self._sync.freshness(wheel, t_ns), w.received, period_s, model,
                w.withheld_stale, extra=self._dynamics.summary(wheel)))
        if self._recorder is not None:
            recording = self._recorder.status(status_name(fqn, 'recording'))
            recording.hardware_id = hardware_id(fqn, 'recording')  # the path is a value
            statuses.append(recording)
        msg = self._diag_msg
        msg.header.stamp.sec = t_ns // 1_000_000_000
        msg.header.stamp.nanosec = t_ns % 1_000_000_000
        msg.status = statuses
        self._publish_raw(self._diag_pub, serialize_message(msg), t_ns)

    def _check_duplicate_name(self) -> None:
        """``DUPLICATE_CHECK_DELAY`` after start-up (discovery has had time), then at doubling
        intervals up to ``DUPLICATE_CHECK_MAX``: warn (once) if another node in the graph
        has this node's fully qualified name. Both would answer
        every input, and parameter services and /diagnostics could not tell them apart."""
        timer = self._duplicate_timer
        if timer is None:
            return
        period_ns = int(timer.timer_period_ns)
        if period_ns < int(DUPLICATE_CHECK_MAX * 1e9):  # look again, half as often
            timer.timer_period_ns = min(2 * period_ns, int(DUPLICATE_CHECK_MAX * 1e9))
        me = (self.get_name(), self.get_namespace())
        try:
            same = sum(1 for n in self.get_node_names_and_namespaces() if tuple(n) == me)
        except Exception as exc:  # a graph query failing must not stop the node
            self.get_logger().debug(f'node graph not checked: {exc}')
            return
        if same > 1:
            self._duplicate_timer = None  # warned once: stop looking
            timer.cancel()
            self.destroy_timer(timer)
            self.get_logger().warning(
                f'{same} nodes are named {self.get_fully_qualified_name()}: another node '
                'with this name is running; both answer every input, and parameter calls '
                'and /diagnostics cannot tell them apart. Give each a namespace or a name '
                '(-r __ns:=/car1 or -r __node:=tyre_node_1).')

    def _on_reset_dynamics(self, request: Trigger.Request,
                           response: Trigger.Response) -> Trigger.Response:
        """``~/reset_dynamics``: every wheel starts from the steady state of its inputs at
        its next computation. Published (and recorded) on ``~/dynamics_reset`` so that a
        replay resets at the same place in the input stream."""
        n = self._dynamics.reset()
        t_ns = self._now_ns()
        msg = Header(frame_id='reset_dynamics')
        msg.stamp.sec = t_ns // 1_000_000_000
        msg.stamp.nanosec = t_ns % 1_000_000_000
        self._publish_raw(self._reset_pub, serialize_message(msg), t_ns)
        response.success = True
        response.message = (f'{n} wheels reset (dynamics={self._dynamics.mode}): each starts '
                            'from the steady state of its inputs at its next computation')
        self.get_logger().info(f'reset_dynamics: {response.message}')
        return response

    # --- parameters -------------------------------------------------------------------------

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate a change by building a whole candidate model; swap it in if valid."""
        values = dict(self._values)
        changed = []
        for param in params:
            value = ros_params.parameter_value(param)
            try:
                if param.type_ == Parameter.Type.NOT_SET:
                    raise TyreModelError('a tyre_node parameter cannot be unset',
                                         key=param.name)
                if param.name.startswith(ros_params.BRUSH_PREFIX):
                    spec = ros_params.BRUSH_SCHEMA_BY_ROS_NAME.get(param.name)
                    if spec is None:
                        raise TyreModelError('unknown brush parameter', key=param.name)
                    value = spec.check(ros_params.as_number(param.name, value))
                else:
                    value = ros_params.check_setting(param.name, value)
            except TyreModelError as exc:
                return self._reject(params, param.name, param.value, exc)
            values[param.name] = value
            changed.append(param.name)
        model = None
        if any(n.startswith(ros_params.BRUSH_PREFIX) or n in ros_params.MODEL_SETTINGS
               for n in changed):
            try:
                model = self._builder.candidate(values, changed)
            except TyreModelError as exc:
                culprit = next((p for p in params if exc.key and p.name.endswith(exc.key)),
                               params[0])
                return self._reject(params, culprit.name, culprit.value, exc)
        # accepted: everything below is plain assignment
        self._values = values
        if model is not None:
            self._builder.commit()
            self._model = model
        if self._recorder is not None:
            self._recorder.on_parameters(
                self.get_fully_qualified_name(), {n: values[n] for n in changed}, new=False,
                t_ns=self._now_ns())
        if 'use_sim_time' in changed:
            self._use_sim_time(bool(values['use_sim_time']))
        if 'input_timeout' in changed:
            self._sync.input_timeout = float(values['input_timeout'])
            self._dynamics.input_timeout = float(values['input_timeout'])
        if 'dynamics' in changed:
            self._dynamics.set_mode(str(values['dynamics']))
        if any(n == 'input_timeout' or n.startswith('timeout.') for n in changed):
            apply_timeouts(values, self._sync, self._vehicle)
        if 'patch_decimation' in changed:
            self._patch_every = self._patch_period(values)
        if 'frame_id_template' in changed:
            for wheel in self._wheels:
                frame = self._frame_id(wheel)
                self._wrench_enc[wheel] = WrenchStampedEncoder(frame)
                self._patch_enc[wheel].frame_id = frame
        self.get_logger().info('parameters set: ' + ', '.join(
            f'{p.name}={p.value!r}' for p in params))
        return SetParametersResult(successful=True)

    def _reject(self, params: list[Parameter], name: str, value: Any,
                exc: Exception) -> SetParametersResult:
        # rclpy has already set the type of a dynamically typed descriptor to the rejected
        # value's type; put back the type of the value that stays
        for param in params:
            if self.has_parameter(param.name):
                descriptor = self.describe_parameter(param.name)
                if descriptor.dynamic_typing:
                    descriptor.type = self.get_parameter(param.name).type_.value
        reason = ros_params.rejection_reason(name, value, exc)
        self.get_logger().warning(reason)
        return SetParametersResult(successful=False, reason=reason)

    # --- helpers ----------------------------------------------------------------------------

    @property
    def model(self) -> TyreModel:
        """The tyre model in use."""
        return self._model

    @property
    def sync(self) -> InputSync:
        """The input-alignment state machine."""
        return self._sync

    def _patch_period(self, values: Mapping[str, Any]) -> int:
        """Every how many computations a wheel's patch goes out (0: never, also when
        neither ``patch.strings`` nor ``patch.numeric`` is on)."""
        if not (self._patch_strings or self._patch_numeric):
            return 0
        return int(values['patch_decimation'])

    def _frame_id(self, wheel: str) -> str:
        return str(self._values['frame_id_template']).format(wheel=wheel)

    def _model_text(self) -> str:
        if self._model.kind == 'magic_formula':
            return f'magic_formula ({self._values["magic_formula.tir_file"]})'
        return self._model.kind

    def _recorder_topics(self) -> None:
        recorder = self._recorder
        assert recorder is not None
        for sub in self._subscriptions_by_input.values():
            recorder.add_topic(sub.topic_name, 'std_msgs/msg/Float64', sub.qos_profile)
        for pub in self._wrench_pub.values():
            recorder.add_topic(pub.topic_name, 'geometry_msgs/msg/WrenchStamped',
                               pub.qos_profile)
        for pub in self._patch_values_pub.values():
            recorder.add_topic(pub.topic_name, PATCH_VALUES_TYPE, pub.qos_profile)
        for pub in [*self._patch_pub.values(), self._diag_pub]:
            recorder.add_topic(pub.topic_name, 'diagnostic_msgs/msg/DiagnosticArray',
                               pub.qos_profile)
        recorder.add_topic(self._reset_pub.topic_name, 'std_msgs/msg/Header', OUTPUT_QOS)
        if self._vehicle is not None:
            self._vehicle.register_recording(recorder)

    def close(self) -> None:
        """Publish the pending patches, then flush and close the recorder (if any)."""
        self._diag_guard.stop()
        pending = len(self._pending_patches)
        try:
            self._flush_patches()
        except Exception as exc:  # e.g. the context is already shut down
            self.get_logger().warning(f'{pending} pending patches not all published at '
                                      f'shutdown: {exc}')
        recorder, self._recorder = self._recorder, None
        if recorder is not None:
            failure = recorder.close()
            if failure:
                self.get_logger().error(f'record.path: {failure}')


def open_recorder(path: str, node: Node, fsync: bool = False) -> Recorder | None:
    """The recorder for ``record.path``; ``None`` (with a warning) when recording is missing."""
    try:
        from tyre_ros.node.recorder import BagRecorder
        return BagRecorder(path, fsync=fsync, log_error=node.get_logger().error)
    except ImportError as exc:
        node.get_logger().warning(
            f'record.path={path!r} ignored: tyre_ros.bag.writer is not available ({exc})')
        return None
