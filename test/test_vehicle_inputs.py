"""The vehicle front end: CDR decoding against rclpy, the aligner, the base-frame wrench by
hand, per-input timeouts, and a node in this process fed good and bad vehicle messages."""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

pytest.importorskip('rclpy')
pytest.importorskip('nav_msgs.msg')

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import Imu, JointState  # noqa: E402
from test_node_support import PARAMS  # noqa: E402

from tyre_ros.bag.vehicle_msgs import decode_imu, decode_joint_state, decode_odometry  # noqa
from tyre_ros.core.conventions import Status  # noqa: E402
from tyre_ros.core.sync import InputSync  # noqa: E402
from tyre_ros.core.vehicle import Vehicle, wheel_states  # noqa: E402
from tyre_ros.core.vehicle_frames import Wrench, contact_poses, vehicle_wrench  # noqa: E402
from tyre_ros.core.vehicle_sync import VehicleSync  # noqa: E402
from tyre_ros.node.tyre_node import TyreNode  # noqa: E402

CAR = Vehicle()
WHEELS = CAR.wheels
S = 1_000_000_000


# --- decoding ---------------------------------------------------------------------------------

def odom(stamp: int, vx: float, vy: float = 0.0, r: float = 0.0) -> bytes:
    m = Odometry()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp, S)
    m.header.frame_id = 'odom'
    m.child_frame_id = 'base_link'
    m.pose.pose.position.x = 7.0
    m.pose.covariance = [float(i) for i in range(36)]
    m.twist.twist.linear.x = vx
    m.twist.twist.linear.y = vy
    m.twist.twist.linear.z = 99.0
    m.twist.twist.angular.z = r
    return bytes(serialize_message(m))


def joints(stamp: int, names: list[str], position: list[float],
           velocity: list[float]) -> bytes:
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp, S)
    m.name = names
    m.position = position
    m.velocity = velocity
    return bytes(serialize_message(m))


def imu(stamp: int, ax: float, ay: float) -> bytes:
    m = Imu()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp, S)
    m.header.frame_id = 'imu_link'
    m.orientation.w = 1.0
    m.angular_velocity.z = 0.5
    m.linear_acceleration.x = ax
    m.linear_acceleration.y = ay
    m.linear_acceleration.z = 9.8
    return bytes(serialize_message(m))


def test_decoders_agree_with_rclpy() -> None:
    o = decode_odometry(odom(5 * S + 7, 12.5, -0.25, 0.125))
    assert o == (5 * S + 7, 'odom', 'base_link', 12.5, -0.25, 0.125)
    for names, pos, vel in ((['a', 'bcd', 'e'], [0.1, 0.2, 0.3], [1.0, 2.0, 3.0]),
                            (['a', 'b'], [], [4.0, 5.0]), ([], [], []),
                            (['x' * 13, 'y'], [0.5, 0.25], [1.5])):
        raw = joints(3 * S, names, pos, vel)
        j = decode_joint_state(raw)
        ref = deserialize_message(raw, JointState)
        assert j.names == tuple(ref.name) and j.position == tuple(ref.position)
        assert j.velocity == tuple(ref.velocity) and j.effort == ()
    i = decode_imu(imu(2 * S + 1, -3.5, 1.25))
    assert i == (2 * S + 1, 'imu_link', -3.5, 1.25, 9.8)
    # big-endian CDR (another DDS vendor could send it): built by hand
    body = (struct.pack('>iII', 7, 8, 2) + b'a\x00' + b'\x00\x00'
            + struct.pack('>25d', *[0.0] * 25) + struct.pack('>3d', 1.5, -2.5, 9.0))
    assert decode_imu(b'\x00\x00\x00\x00' + body) == (7 * S + 8, 'a', 1.5, -2.5, 9.0)
    with pytest.raises(ValueError, match='truncated'):
        decode_odometry(odom(0, 1.0)[:100])
    with pytest.raises(ValueError):
        decode_joint_state(b'\x00\x01\x00\x00' + b'\xff' * 40)


# --- the aligner ------------------------------------------------------------------------------

def make_sync(policy: str = 'all_inputs', **timeouts: float) -> VehicleSync:
    t = {'odom': 0.5, 'joint_states': 0.5, 'imu': 0.5, **timeouts}
    return VehicleSync(CAR.wheels, CAR.wheel_joints, CAR.steer_joints, policy, t)


ALL_JOINTS = [*CAR.wheel_joints, 'front_left_steer_joint', 'front_right_steer_joint']


def test_all_inputs_computes_once_per_tick_with_the_trigger_stamp() -> None:
    sync = make_sync()
    assert sync.feed_odom(10, 10.0, 0.0, 0.1, 1000) is None     # no joints yet
    # steer joints in one message, spin joints in another, any order
    assert sync.feed_joints(11, ALL_JOINTS[4:][::-1], [0.02, 0.01], [0.0, 0.0], 1001) is None
    got = sync.feed_joints(12, CAR.wheel_joints[::-1], [0.0] * 4, [4.0, 3.0, 2.0, 1.0], 1002)
    assert got is not None
    assert got.stamp_ns == 12 and got.t_ns == 1002
    assert got.wheel_speed == (1.0, 2.0, 3.0, 4.0) and got.steer == (0.01, 0.02, 0.0, 0.0)
    assert (got.vx, got.yaw_rate, got.ax, got.ay) == (10.0, 0.1, 0.0, 0.0)
    # refreshing the joints alone is not a tick: odometry must be refreshed too
    assert sync.feed_joints(13, ALL_JOINTS, [0.0] * 6, [1.0] * 6, 1003) is None
    assert sync.feed_odom(14, 11.0, 0.0, 0.0, 1004) is not None
    assert sync.outputs == 2


def test_missing_joint_leaves_its_wheel_nan_and_is_named() -> None:
    sync = make_sync()
    sync.feed_odom(1, 10.0, 0.0, 0.0, 1)
    names = [j for j in ALL_JOINTS if j != 'rear_left_wheel_joint']
    # waited for during the joint-state timeout after the first joint-state message
    assert sync.feed_joints(2, names, [0.0] * 5, [30.0] * 5, 2) is None
    assert sync.feed_joints(S, names, [0.0] * 5, [30.0] * 5, S) is None  # odometry stale
    got = sync.feed_odom(S + 1, 10.0, 0.0, 0.0, S + 1)
    assert got is not None and got.stamp_ns == S + 1
    assert math.isnan(got.wheel_speed[2]) and got.wheel_speed[3] == 30.0
    assert sync.missing_joints() == ['rear_left_wheel_joint']
    # the absent joint does not block the next tick
    assert sync.feed_joints(S + 2, names, [0.0] * 5, [30.0] * 5, S + 2) is None
    assert sync.feed_odom(S + 3, 10.0, 0.0, 0.0, S + 3) is not None


def test_bad_joint_messages_are_reported_not_used() -> None:
    sync = make_sync()
    sync.feed_odom(1, 10.0, 0.0, 0.0, 1)
    assert sync.feed_joints(2, ['other_joint'], [0.0], [1.0], 2) is None
    assert sync.feed_joints(3, ALL_JOINTS, [0.0] * 6, [1.0] * 6, 3) is not None
    assert sync.feed_odom(4, 10.0, 0.0, 0.0, 4) is None       # joints not refreshed yet
    # velocities that do not match the names are ignored (the positions are used)
    assert sync.feed_joints(5, ALL_JOINTS, [0.0] * 4 + [0.1, 0.1], [2.0] * 5, 5) is None
    assert 'velocity has 5 entries for 6 names' in sync.problems['joint_states']
    got = sync.feed_joints(6, ALL_JOINTS, [0.0, 0.0, 0.0, 0.0, 2.0, 0.0], [3.0] * 6, 6)
    assert got is not None and got.steer[0] == 2.0 and got.wheel_speed == (3.0,) * 4
    assert 'beyond +-90 deg' in sync.problems['front_left_steer_joint']
    assert 'joint_states' not in sync.problems


def test_timeouts_stale_joint_withholds_its_wheel_and_zero_is_never_stale() -> None:
    sync = make_sync(imu=0.0)
    sync.feed_imu(0, 1.0, 2.0, 0)                 # latched: published once
    sync.feed_joints(1, ALL_JOINTS[4:], [0.0, 0.0], [0.0, 0.0], 1)
    assert sync.feed_joints(5 * S, CAR.wheel_joints, [0.0] * 4, [30.0] * 4, 5 * S) is None
    got = sync.feed_odom(5 * S, 10.0, 0.0, 0.0, 5 * S)
    assert got is not None
    assert (got.ax, got.ay) == (1.0, 2.0)                    # 5 s old IMU, never stale
    assert got.active == (False, False, True, True)          # steer joints 5 s old
    assert sorted(sync.stale(5 * S)) == ['front_left_steer_joint', 'front_right_steer_joint']
    sync.set_timeout('imu', 0.5)
    assert sync.feed_joints(6 * S, CAR.wheel_joints, [0.0] * 4, [30.0] * 4, 6 * S) is None
    assert sync.feed_odom(6 * S, 10.0, 0.0, 0.0, 6 * S) is None   # the IMU is stale now
    assert sync.withheld_stale == 1


def test_wheel_topics_latched_input() -> None:
    """``timeout.fz: 0``: a load published once serves every later tick under all_inputs."""
    sync = InputSync(['fl'], 'all_inputs', 0.5)
    sync.set_timeout('fz', 0.0)
    sync.feed('fl', 'fz', 4000.0, 0)
    for k in range(1, 4):
        t = k * 10 * S
        assert sync.feed('fl', 'speed', 10.0, t) is None
        assert sync.feed('fl', 'slip', 0.01, t) is None
        sample = sync.feed('fl', 'alpha', 0.02, t)
        assert sample is not None and sample.fz == 4000.0
        assert sync.freshness('fl', t).fresh
    sync.set_timeout('fz', None)
    assert sync.freshness('fl', 40 * S).stale == ('speed', 'slip', 'alpha', 'fz')


# --- the base-frame wrench ---------------------------------------------------------------------

def test_vehicle_wrench_by_hand() -> None:
    # one wheel at (2, 0.8), unsteered: F = (100, 10, 4000), M = (1, 2, 3)
    w = Wrench(100.0, 10.0, 4000.0, 1.0, 2.0, 3.0)
    got = vehicle_wrench([2.0], [0.8], [0.0], [w])
    # moment about the origin: r x F + M, r = (2, 0.8, 0)
    assert got == pytest.approx((100.0, 10.0, 4000.0, 0.8 * 4000.0 + 1.0,
                                 -2.0 * 4000.0 + 2.0, 2.0 * 10.0 - 0.8 * 100.0 + 3.0),
                                abs=1e-9)
    # steered 90 deg left: the tyre's x is the base's y
    got = vehicle_wrench([2.0], [0.8], [math.pi / 2], [Wrench(100.0, 10.0, 0.0, 0, 0, 0)])
    assert got == pytest.approx((-10.0, 100.0, 0.0, 0.0, 0.0, 2.0 * 100.0 + 0.8 * 10.0),
                                abs=1e-9)
    # four wheels against rotation matrices and cross products
    rng = np.random.default_rng(3)
    wrenches = [Wrench(*rng.normal(0, 1000, 6)) for _ in range(4)]
    steer = [0.1, -0.2, 0.0, 0.05]
    total = np.zeros(6)
    for x, y, d, t in zip(CAR.wheel_x, CAR.wheel_y, steer, wrenches, strict=True):
        rot = np.array([[math.cos(d), -math.sin(d), 0], [math.sin(d), math.cos(d), 0],
                        [0, 0, 1]])
        f, m = rot @ np.array(t[:3]), rot @ np.array(t[3:])
        total += np.concatenate([f, m + np.cross([x, y, 0.0], f)])
    assert np.allclose(vehicle_wrench(CAR.wheel_x, CAR.wheel_y, steer, wrenches), total,
                       rtol=1e-12, atol=1e-9)
    pose = contact_poses([2.0], [0.8], [0.3])[0]
    assert (pose.x, pose.y, pose.z) == (2.0, 0.8, 0.0)
    assert 2 * math.atan2(pose.qz, pose.qw) == pytest.approx(0.3)


def float64_raw(value: float) -> bytes:
    return b'\x00\x01\x00\x00' + struct.pack('<d', value)


TIR = PARAMS.parent / 'tyres' / 'pacejka2012_205_60R15.tir'


# --- a node in this process ---------------------------------------------------------------------

@pytest.fixture
def node() -> Iterator[TyreNode]:
    context = Context()
    rclpy.init(context=context, args=[
        'tyre_node', '--ros-args', '--params-file', str(PARAMS), '-p', 'inputs:=vehicle',
        '-p', 'timeout.imu:=0.0', '-p', 'qos.transient_local:=imu'])
    n = TyreNode(context=context)
    yield n
    n.close()
    n.destroy_node()
    rclpy.try_shutdown(context=context)


class Capture:
    def __init__(self, node: TyreNode) -> None:
        self.out: list[tuple[str, int, bytes]] = []
        self.now = 0
        node._publish_raw = lambda pub, raw, t: self.out.append(  # type: ignore[method-assign]
            (pub.topic_name, t, bytes(raw)))
        node._now_ns = lambda: self.now  # type: ignore[method-assign]
        self.front = node._vehicle
        self.node = node

    def tick(self, stamp: int, vx: float = 15.0, r: float = 0.2, steer: Any = (0.05, 0.04),
             names: list[str] | None = None, velocity: list[float] | None = None,
             raw_odom: bytes | None = None) -> dict[str, Any]:
        self.out.clear()
        self.now = stamp
        names = ALL_JOINTS if names is None else names
        vel = [v / 0.31 for v in (14.9, 15.3, 14.8, 15.1)] + [0.0, 0.0]
        values = dict(zip(ALL_JOINTS, zip([0.0] * 4 + list(steer), vel, strict=True),
                          strict=True))
        pos = [values[n][0] if n in values else 0.0 for n in names]
        velocity = [values[n][1] if n in values else 0.0 for n in names] \
            if velocity is None else velocity
        self.front._on_odom(raw_odom or odom(stamp, vx, 0.0, r))
        self.front._on_joint_states(joints(stamp, names, pos, velocity))
        self.node._flush_patches()
        got: dict[str, Any] = {}
        for topic, t, raw in self.out:
            msg = deserialize_message(raw, DiagnosticArray if topic.endswith('patch')
                                      else WrenchStamped)
            got[topic] = msg
            assert t == stamp
        return got

    def diagnostics(self) -> dict[str, DiagnosticStatus]:
        self.out.clear()
        self.node._report.due_ns = 0     # a report is due now
        self.node._publish_diagnostics()
        (raw,) = [r for topic, _, r in self.out if topic == '/diagnostics']
        msg = deserialize_message(raw, DiagnosticArray)
        return {s.name: s for s in msg.status}


def forces(m: WrenchStamped) -> tuple[float, ...]:
    f, t = m.wrench.force, m.wrench.torque
    return (f.x, f.y, f.z, t.x, t.y, t.z)


def bits(m: WrenchStamped) -> bytes:
    """The six wrench values as their float64 bits (-0.0 differs from 0.0)."""
    return struct.pack('<6d', *forces(m))


def test_node_publishes_every_wheel_and_the_vehicle_wrench(node: TyreNode) -> None:
    cap = Capture(node)
    assert node._vehicle.subscriptions['imu'].qos_profile.durability == \
        DurabilityPolicy.TRANSIENT_LOCAL
    assert node._vehicle.subscriptions['odom'].qos_profile.durability == \
        DurabilityPolicy.VOLATILE
    node._vehicle._on_imu(imu(0, 0.5, 3.0))           # once, long before: timeout.imu 0
    got = cap.tick(100 * S + 5)
    assert set(got) == {f'/{w}/wrench' for w in WHEELS} | {f'/{w}/patch' for w in WHEELS} \
        | {'/vehicle_wrench'}
    states = wheel_states(CAR, vx=15.0, vy=0.0, yaw_rate=0.2,
                          wheel_speed=[v / 0.31 for v in (14.9, 15.3, 14.8, 15.1)],
                          steer=[0.05, 0.04, 0.0, 0.0], ax=0.5, ay=3.0)
    for i, w in enumerate(WHEELS):
        assert got[f'/{w}/wrench'].header.frame_id == f'{w}_contact'
        assert got[f'/{w}/wrench'].wrench.force.z == float(states.fz[i])
        patch = {v.key: v.value for v in got[f'/{w}/patch'].status[0].values}
        assert float(patch['wheel_state.slip']) == float(states.slip[i])
        assert float(patch['wheel_state.alpha']) == float(states.alpha[i])
        assert float(patch['wheel_state.steer']) == [0.05, 0.04, 0.0, 0.0][i]
    # vehicle_wrench: the published tyre wrenches turned into the base frame, by hand
    total = np.zeros(6)
    for w, x, y, d in zip(WHEELS, CAR.wheel_x, CAR.wheel_y, (0.05, 0.04, 0.0, 0.0),
                          strict=True):
        fx, fy, fz, mx, my, mz = forces(got[f'/{w}/wrench'])
        c, s = math.cos(d), math.sin(d)
        bx, by = c * fx - s * fy, s * fx + c * fy
        total += [bx, by, fz, c * mx - s * my + y * fz, s * mx + c * my - x * fz,
                  mz + x * by - y * bx]
    vw = got['/vehicle_wrench']
    assert vw.header.frame_id == 'base_link'
    assert np.allclose(forces(vw), total, rtol=1e-12, atol=1e-9)
    assert vw.wrench.force.z == pytest.approx(CAR.mass * CAR.gravity, rel=1e-12)
    levels = {n: s.level for n, s in cap.diagnostics().items()}
    assert set(levels.values()) == {DiagnosticStatus.OK}, levels


def test_node_bad_vehicle_inputs(node: TyreNode) -> None:
    cap = Capture(node)
    good = cap.tick(1 * S)
    assert len(good) == 9
    # NaN in the twist: every wheel invalid, nothing published, named in diagnostics
    got = cap.tick(2 * S, vx=math.nan)
    assert got == {}
    diag = cap.diagnostics()
    assert 'twist not finite' in diag['/tyre_node: vehicle inputs'].message
    assert all(node._counters[w].invalid.get(Status.NAN_INPUT) == 1 for w in WHEELS)
    # a JointState without the vehicle's joints: nothing computed, nothing broken
    got = cap.tick(3 * S, names=['other_joint'])
    assert got == {}
    # a joint missing for good: its wheel is invalid, the others publish; diagnostic names it
    context = Context()
    rclpy.init(context=context, args=['tyre_node', '--ros-args', '--params-file', str(PARAMS),
                                      '-p', 'inputs:=vehicle'])
    other = TyreNode(context=context)
    try:
        cap2 = Capture(other)
        names = [j for j in ALL_JOINTS if j != 'rear_left_wheel_joint']
        assert cap2.tick(4 * S, names=names) == {}   # waited for during joint timeout
        got = cap2.tick(5 * S, names=names)
        assert set(got) == {'/fl/wrench', '/fr/wrench', '/rr/wrench', '/fl/patch',
                            '/fr/patch', '/rr/patch'}
        diag = cap2.diagnostics()
        assert diag['/tyre_node: rl'].level == DiagnosticStatus.ERROR
        assert 'rear_left_wheel_joint' in diag['/tyre_node: rl'].message
        assert 'rear_left_wheel_joint' in diag['/tyre_node: vehicle inputs'].message
        assert diag['/tyre_node: fl'].level == DiagnosticStatus.OK
    finally:
        other.close()
        other.destroy_node()
        rclpy.try_shutdown(context=context)
    # name and velocity lists of different lengths: velocities ignored, reported
    got = cap.tick(5 * S, velocity=[1.0, 2.0])
    assert 'velocity has 2 entries for 6 names' in \
        cap.diagnostics()['/tyre_node: vehicle inputs'].message
    # steer beyond 90 deg on one wheel: that wheel invalid, the others unaffected
    got = cap.tick(6 * S, steer=(1.7, 0.04))
    assert '/fl/wrench' not in got and '/vehicle_wrench' not in got
    assert {'/fr/wrench', '/rl/wrench', '/rr/wrench'} <= set(got)
    diag = cap.diagnostics()
    assert diag['/tyre_node: fl'].level == DiagnosticStatus.ERROR
    assert 'front_left_steer_joint' in diag['/tyre_node: fl'].message
    assert diag['/tyre_node: rr'].level in (DiagnosticStatus.OK, DiagnosticStatus.WARN)
    # ... bit for bit: fr, rl, rr publish exactly the good tick's wrenches (same inputs)
    for w in ('fr', 'rl', 'rr'):
        assert bits(got[f'/{w}/wrench']) == bits(good[f'/{w}/wrench']), w
    # NaN in one wheel's joint speed: that wheel invalid, the others bit for bit unchanged
    vel = [v / 0.31 for v in (14.9, 15.3, 14.8, 15.1)] + [0.0, 0.0]
    got = cap.tick(6 * S + 1, velocity=[math.nan, *vel[1:]])
    assert '/fl/wrench' not in got and '/vehicle_wrench' not in got
    for w in ('fr', 'rl', 'rr'):
        assert bits(got[f'/{w}/wrench']) == bits(good[f'/{w}/wrench']), w
    assert node._counters['fl'].invalid.get(Status.NAN_INPUT) == 2   # the twist, this one
    # a truncated odometry: ignored with a warning, the node goes on
    got = cap.tick(7 * S, raw_odom=odom(7 * S, 10.0)[:50])
    assert cap.front.decode_errors['odom'] == 1
    got = cap.tick(8 * S)
    assert len(got) == 9


def test_contact_frames_on_tf(node: TyreNode) -> None:
    """The /tf path, with a stand-in for tf2_msgs/TFMessage (not installed here): one
    transform per wheel, child of the base frame, at the contact point, turned by the steer
    angle, stamped like the wrenches."""
    cap = Capture(node)
    sent: list[Any] = []

    class FakeTF:
        def __init__(self) -> None:
            self.transforms: list[Any] = []

    class FakePublisher:
        def publish(self, msg: Any) -> None:
            sent.append(msg)

    front = node._vehicle
    front._tf_class = FakeTF
    front.tf_pub = FakePublisher()
    cap.tick(3 * S + 9, steer=(0.05, -0.04))
    (msg,) = sent
    assert [t.child_frame_id for t in msg.transforms] == [f'{w}_contact' for w in WHEELS]
    for t, x, y, d in zip(msg.transforms, CAR.wheel_x, CAR.wheel_y, (0.05, -0.04, 0.0, 0.0),
                          strict=True):
        assert t.header.frame_id == CAR.base_frame
        assert (t.header.stamp.sec, t.header.stamp.nanosec) == (3, 9)
        tr, q = t.transform.translation, t.transform.rotation
        assert (tr.x, tr.y, tr.z) == (x, y, 0.0)
        assert (q.x, q.y) == (0.0, 0.0)
        assert 2.0 * math.atan2(q.z, q.w) == pytest.approx(d, abs=1e-15)


def test_shipped_vehicle_file_as_a_second_params_file(tmp_path: Any) -> None:
    """``--params-file config/vehicle.yaml`` after the node's params file: ``inputs:
    vehicle`` and every ``vehicle.*`` value come from the file (a copy with one value
    changed, so that the defaults cannot pass for it)."""
    import dataclasses
    from pathlib import Path
    shipped = Path(__file__).resolve().parents[1] / 'config' / 'vehicle.yaml'
    text = shipped.read_text(encoding='utf-8')
    assert text.count('mass: 1500.0') == 1
    copy = tmp_path / 'vehicle.yaml'
    copy.write_text(text.replace('mass: 1500.0', 'mass: 1234.5'), encoding='utf-8')
    context = Context()
    rclpy.init(context=context, args=['tyre_node', '--ros-args', '--params-file', str(PARAMS),
                                      '--params-file', str(copy)])
    node = TyreNode(context=context)
    try:
        assert node.get_parameter('inputs').value == 'vehicle'
        assert node._vehicle is not None
        assert node._vehicle.vehicle == dataclasses.replace(Vehicle(), mass=1234.5)
    finally:
        node.close()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_bad_vehicle_parameter_stops_start_up_naming_the_key() -> None:
    from tyre_ros.core.errors import TyreModelError
    context = Context()
    rclpy.init(context=context, args=['tyre_node', '--ros-args', '--params-file', str(PARAMS),
                                      '-p', 'inputs:=vehicle', '-p', 'vehicle.mass:=-5.0'])
    try:
        with pytest.raises(TyreModelError, match=r'vehicle\.mass'):
            TyreNode(context=context)
    finally:
        rclpy.try_shutdown(context=context)


@pytest.mark.parametrize('policy,dynamics,model', [
    ('timer', 'steady', 'brush'), ('any_input', 'steady', 'magic_formula'),
    ('all_inputs', 'steady', 'brush'), ('all_inputs', 'relaxation', 'brush')])
def test_in_process_recording_replays_bit_for_bit(policy: str, dynamics: str, model: str,
                                                  tmp_path: Any) -> None:
    """A node in this process, recording, fed vehicle messages with jittered receive times,
    a gap longer than the timeouts, a joint missing for a while, a latched IMU, a camber
    published once (fl, ``timeout.camber: 0``) and one published every tick (fr) (timer
    mode: the timer's callback called by the test, and ticks from the input path when a
    period has passed); the replay reproduces every wrench and vehicle wrench."""
    import time

    from tyre_ros.bag import open_bag
    from tyre_ros.replay.compare import compare_with_recorded, recorded_wrenches
    from tyre_ros.replay.vehicle import run_vehicle_replay
    bag_dir = tmp_path / 'rec'
    context = Context()
    rclpy.init(context=context, args=[
        'tyre_node', '--ros-args', '--params-file', str(PARAMS), '-p', 'inputs:=vehicle',
        '-p', f'publish_on:={policy}', '-p', f'record.path:={bag_dir}',
        '-p', 'timeout.imu:=0.0', '-p', 'timeout.joint_states:=0.2',
        '-p', f'dynamics:={dynamics}', '-r', 'odom:=/localization/odom',
        '-p', f'model:={model}', '-p', f'magic_formula.tir_file:={TIR}',
        '-p', 'timeout.camber:=0.0'])
    node = TyreNode(context=context)
    front = node._vehicle
    clock = [time.time_ns() + S]
    node._now_ns = lambda: clock[0]  # type: ignore[method-assign]
    rng = np.random.default_rng(5)
    try:
        front._on_imu(imu(clock[0], -1.0, 2.5))
        cambers = {'fl': [0.02], 'fr': []}
        front._on_camber(0, 'fl/camber', float64_raw(0.02))
        for k in range(300):
            cambers['fr'].append(-0.01 - 0.0001 * k)
            front._on_camber(1, 'fr/camber', float64_raw(cambers['fr'][-1]))
            clock[0] += int(rng.integers(1_000_000, 9_000_000))
            if k == 150:
                clock[0] += 800_000_000          # a gap: everything stale
            stamp = 10 * S + k * 5_000_000
            names = ALL_JOINTS if not 60 <= k < 130 else ALL_JOINTS[1:]
            pos = [0.0] * 4 + [0.03 + 0.001 * (k % 7), 0.02]
            vel = [48.0 + 0.01 * k] * 4 + [0.0, 0.0]
            by_name = dict(zip(ALL_JOINTS, zip(pos, vel, strict=True), strict=True))
            raw_j = joints(stamp, names, [by_name[n][0] for n in names],
                           [by_name[n][1] for n in names])
            raw_o = odom(stamp, 15.0 - 0.01 * k, 0.1, 0.2)
            first, second = (raw_o, raw_j) if k % 3 else (raw_j, raw_o)
            (front._on_odom if first is raw_o else front._on_joint_states)(first)
            clock[0] += int(rng.integers(0, 500_000))
            (front._on_odom if second is raw_o else front._on_joint_states)(second)
            if policy == 'timer' and k % 2:
                clock[0] += 100_000
                node._on_timer()     # the timer's callback; the inputs tick too when due
    finally:
        node.close()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    with open_bag(bag_dir) as bag:
        assert '/localization/odom' in bag.topics      # recorded under its remapped name
        replay = run_vehicle_replay(bag)
        comparison = compare_with_recorded(bag, replay)
        rec_t, rec_v = recorded_wrenches(bag, '/vehicle_wrench')
    assert comparison.identical, comparison.text()
    counts = {c.wheel: c.recorded for c in comparison.wheels}
    assert all(n > 50 for n in counts.values()), comparison.text()
    assert counts['fl'] < counts['fr'], counts          # fl's joint went stale for a while
    assert all(s.values['dynamics'] == dynamics for s in replay.segments)
    assert set(replay.wheels['fl'].inputs['camber'].tolist()) == {0.02}
    assert set(replay.wheels['fr'].inputs['camber'].tolist()) <= set(cambers['fr'])
    assert set(replay.wheels['rl'].inputs['camber'].tolist()) == {0.0}
    assert replay.wrench_t_ns.tolist() == rec_t.tolist() and rec_t.size > 50
    assert np.array_equal(replay.wrench, rec_v)


def test_wheel_topics_latched_load_from_a_transient_local_publisher() -> None:
    """Wheel-topic mode: a load published once, transient local, before the node starts
    (``qos.transient_local: fz``, ``timeout.fz: 0``) serves every later tick."""
    import time

    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile
    from std_msgs.msg import Float64
    ns = '/test_latched_fz'
    a = Context()
    rclpy.init(context=a)
    tester = Node('latcher', context=a, namespace=ns)
    ex_a = SingleThreadedExecutor(context=a)
    ex_a.add_node(tester)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    tester.create_publisher(Float64, 'fl/fz', latched).publish(Float64(data=4321.0))
    pubs = {n: tester.create_publisher(Float64, f'fl/{n}', 10)
            for n in ('speed', 'slip', 'alpha')}
    got: list[WrenchStamped] = []
    tester.create_subscription(WrenchStamped, 'fl/wrench', got.append, 10)
    b = Context()
    rclpy.init(context=b, args=['tyre_node', '--ros-args', '--params-file', str(PARAMS),
                                '-r', f'__ns:={ns}', '-p', 'wheels:=[fl]',
                                '-p', 'qos.transient_local:=fz', '-p', 'timeout.fz:=0.0'])
    node = TyreNode(context=b)
    ex_b = SingleThreadedExecutor(context=b)
    ex_b.add_node(node)

    def spin_until(pred: Any, timeout: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout
        while not pred():
            if time.monotonic() > deadline:
                return False
            ex_a.spin_once(timeout_sec=0.005)
            ex_b.spin_once(timeout_sec=0.005)
        return True
    try:
        sub = node._subscriptions_by_input[('fl', 'fz')]
        assert sub.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
        assert sub.qos_profile.reliability == ReliabilityPolicy.RELIABLE  # else no history
        assert node._subscriptions_by_input[('fl', 'speed')].qos_profile.reliability == \
            ReliabilityPolicy.BEST_EFFORT
        assert spin_until(lambda: all(p.get_subscription_count() for p in pubs.values())
                          and tester.count_publishers(f'{ns}/fl/wrench') > 0), 'discovery'
        assert spin_until(lambda: node.sync.wheels['fl'].received['fz'] == 1), 'latched fz'
        for k in range(3):
            for name, value in (('speed', 10.0 + k), ('slip', 0.02), ('alpha', 0.01)):
                pubs[name].publish(Float64(data=value))
            assert spin_until(lambda k=k: len(got) == k + 1), f'tick {k}'
            assert got[-1].wrench.force.z == 4321.0
        assert node.sync.wheels['fl'].received['fz'] == 1
    finally:
        node.close()
        ex_b.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=b)
        ex_a.shutdown()
        tester.destroy_node()
        rclpy.try_shutdown(context=a)
