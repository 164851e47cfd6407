"""A vehicle bag through the live node (``inputs: vehicle``, recording) and through the
replay: the same wrenches and vehicle wrenches, bit for bit.

The bag is written with the rosbags library (``vehicle_bag``: odometry, joint states and
IMU of the default car on a constant-radius turn, then braking). A tester publishes its
recorded bytes to a real tyre_node process tick by tick (waiting for each tick's outputs);
SIGINT closes the node's recording. Then: the replay of the recording (vehicle from the
recorded ``vehicle.*`` parameters) reproduces every recorded wrench, patch and vehicle
wrench; the replay of the rosbags bag itself (``--vehicle``) gives what the node published
live (the stamps are the bag's header stamps); ``tyre-ros replay --compare`` agrees.
Also: ``--map`` with a JointState element by joint name and a scale.
"""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip('rclpy')
pytest.importorskip('nav_msgs.msg')

import rclpy  # noqa: E402
import yaml  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from sensor_msgs.msg import Imu, JointState  # noqa: E402
from test_node_support import RELIABLE, REPO, NodeProcess, drive_and_stop, stamp_ns  # noqa: E402
from vehicle_bag import T0, write_bag  # noqa: E402

from tyre_ros.bag import open_bag  # noqa: E402
from tyre_ros.core.vehicle import Vehicle, wheel_states  # noqa: E402
from tyre_ros.replay.compare import compare_with_recorded, recorded_wrenches  # noqa: E402
from tyre_ros.replay.inputs import collect, resolve  # noqa: E402
from tyre_ros.replay.output import write_bag as write_replay_bag  # noqa: E402
from tyre_ros.replay.vehicle import find_topics, run_vehicle_replay  # noqa: E402

NS = '/test_vehicle_rec'
#: stamps of the bad-input phase after the bag (bag: T0 .. T0 + 1.99 s)
BAD = {name: T0 + 3_000_000_000 + i * 10_000_000
       for i, name in enumerate(('nan', 'steer', 'lengths', 'good', 'lengths2', 'final'))}
WHEELS = ('fl', 'fr', 'rl', 'rr')
TOPICS = {'/imu': Imu, '/odom': Odometry, '/joint_states': JointState}


@dataclasses.dataclass
class Live:
    source: Path                      #: the rosbags bag
    recording: Path                   #: the node's recording
    wrenches: dict[str, dict[int, tuple[float, ...]]]   #: wheel -> stamp -> values
    vehicle: dict[int, tuple[float, ...]]
    patches: dict[str, dict[int, dict[str, str]]]
    stderr: str


def values_of(msg: WrenchStamped) -> tuple[float, ...]:
    f, m = msg.wrench.force, msg.wrench.torque
    return (f.x, f.y, f.z, m.x, m.y, m.z)


class VehicleTester:
    """Publishes recorded vehicle messages (raw bytes) and collects the node's outputs."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node('vehicle_tester', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.pubs = {t: self.node.create_publisher(c, f'{NS}{t}', RELIABLE)
                     for t, c in TOPICS.items()}
        self.wrenches: dict[str, dict[int, tuple[float, ...]]] = defaultdict(dict)
        self.vehicle: dict[int, tuple[float, ...]] = {}
        self.patches: dict[str, dict[int, dict[str, str]]] = defaultdict(dict)
        self.diagnostics: list[DiagnosticArray] = []
        self.diag_sub = self.node.create_subscription(DiagnosticArray, '/diagnostics',
                                                      self.diagnostics.append, RELIABLE)
        self.subs = [self.node.create_subscription(
            WrenchStamped, f'{NS}/vehicle_wrench',
            lambda m: self.vehicle.__setitem__(stamp_ns(m), values_of(m)), RELIABLE)]
        for w in WHEELS:
            self.subs.append(self.node.create_subscription(
                WrenchStamped, f'{NS}/{w}/wrench',
                lambda m, w=w: self.wrenches[w].__setitem__(stamp_ns(m), values_of(m)),
                RELIABLE))
            self.subs.append(self.node.create_subscription(
                DiagnosticArray, f'{NS}/{w}/patch',
                lambda m, w=w: self.patches[w].__setitem__(
                    stamp_ns(m), {v.key: v.value for v in m.status[0].values}), RELIABLE))

    def spin_until(self, predicate: Any, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def drive(t: VehicleTester, bag_path: Path) -> None:
    """Discovery, one warm-up tick (stamped 1 s before the bag) until answered, then the
    bag's ticks one by one, each waited for."""
    assert t.spin_until(lambda: all(p.get_subscription_count() > 0 for p in t.pubs.values())
                        and all(s.get_publisher_count() > 0 for s in t.subs), 30.0), \
        'discovery of tyre_node did not complete'
    with open_bag(bag_path) as bag:
        messages = [(m.topic, bytes(m.data)) for m in bag.messages()]
    ticks = [messages[i:i + 3] for i in range(0, len(messages), 3)]
    warm = [(topic, _restamped(topic, raw, T0 - 1_000_000_000)) for topic, raw in ticks[0]]
    deadline = time.monotonic() + 30.0
    while (T0 - 1_000_000_000) not in t.vehicle:
        assert time.monotonic() < deadline, 'no answer to the warm-up tick'
        for topic, raw in warm:
            t.pubs[topic].publish(raw)
        t.spin_until(lambda: (T0 - 1_000_000_000) in t.vehicle, 0.5)
    t.spin_until(lambda: False, 0.3)   # a resent warm-up message arrives before the test's
    for k, tick in enumerate(ticks):
        for topic, raw in tick:
            t.pubs[topic].publish(raw)
        stamp = T0 + k * 10_000_000
        assert t.spin_until(lambda s=stamp: s in t.vehicle and all(
            s in t.patches[w] and s in t.wrenches[w] for w in WHEELS), 20.0), f'tick {k}'
    bad_inputs(t, ticks[-1])


def bad_inputs(t: VehicleTester, last: list[tuple[str, bytes]]) -> None:
    """After the bag: a NaN twist, a steer angle beyond 90 deg on fl, velocity and name
    lists of different lengths, a JointState without the vehicle's joints, then a good
    tick; every answer is waited for (outputs of one topic arrive in order)."""
    odom = deserialize_message(dict(last)['/odom'], Odometry)
    js = deserialize_message(dict(last)['/joint_states'], JointState)
    imu = deserialize_message(dict(last)['/imu'], Imu)   # sent too: a stale IMU withholds
    steer_fl = list(js.name).index(Vehicle().steer_joints[0])

    def send(stamp: int, vx: float, names: list[str], position: list[float],
             velocity: list[float]) -> None:
        from rclpy.serialization import serialize_message
        imu.header.stamp.sec, imu.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        t.pubs['/imu'].publish(serialize_message(imu))
        o, j = Odometry(), JointState()
        o.header = odom.header
        o.child_frame_id = odom.child_frame_id
        o.twist = odom.twist
        o.twist.twist.linear.x = vx
        j.name, j.position, j.velocity = names, position, velocity
        for m in (o, j):
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        t.pubs['/odom'].publish(serialize_message(o))
        t.pubs['/joint_states'].publish(serialize_message(j))

    names, pos, vel = list(js.name), list(js.position), list(js.velocity)
    send(BAD['nan'], math.nan, names, pos, vel)
    steered = list(pos)
    steered[steer_fl] = math.radians(100.0)
    send(BAD['steer'], 10.0, names, steered, vel)
    assert t.spin_until(lambda: all(BAD['steer'] in t.wrenches[w] for w in ('fr', 'rl', 'rr'))
                        and BAD['steer'] in t.patches['rr'], 20.0), 'steer tick'

    def named() -> bool:
        for arr in t.diagnostics:
            for st in arr.status:
                if st.name == f'{NS}/tyre_node: fl' and 'front_left_steer_joint' in st.message:
                    return True
        return False
    assert t.spin_until(named, 10.0), 'no diagnostic naming the steer joint'
    send(BAD['lengths'], 10.0, names, pos, vel[:3])      # velocities ignored: no tick
    send(BAD['lengths'] + 1, 10.0, ['unrelated_joint'], [0.0], [1.0])
    send(BAD['good'], 10.0, names, pos, vel)
    assert t.spin_until(lambda: BAD['good'] in t.vehicle and all(
        BAD['good'] in t.patches[w] and BAD['good'] in t.wrenches[w] for w in WHEELS),
        20.0), 'good tick after bad input'

    def mismatch() -> bool:
        return any('velocity has 3 entries' in kv.value for arr in t.diagnostics
                   for st in arr.status for kv in st.values)
    t.diagnostics.clear()
    send(BAD['lengths2'], 10.0, names, pos, vel[:3])
    assert t.spin_until(mismatch, 10.0), 'no diagnostic for the mismatched lists'
    send(BAD['final'], 10.0, names, pos, vel)
    assert t.spin_until(lambda: BAD['final'] in t.vehicle and all(
        BAD['final'] in t.patches[w] and BAD['final'] in t.wrenches[w] for w in WHEELS),
        20.0), 'final tick'


def _restamped(topic: str, raw: bytes, stamp: int) -> bytes:
    from rclpy.serialization import serialize_message
    msg = deserialize_message(raw, TOPICS[topic])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
    return bytes(serialize_message(msg))


@pytest.fixture(scope='module')
def live(tmp_path_factory: pytest.TempPathFactory) -> Live:
    work = tmp_path_factory.mktemp('vehicle')
    source = work / 'synthetic'
    write_bag(source, Vehicle())
    recording = work / 'recording'
    proc = NodeProcess(work, NS, extra=['-p', 'inputs:=vehicle', '-p',
                                        f'record.path:={recording}',
                                        '-p', 'qos.reliability:=reliable'])
    t = VehicleTester()
    _, err = drive_and_stop(proc, t, lambda: drive(t, source))
    return Live(source, recording, dict(t.wrenches), dict(t.vehicle), dict(t.patches), err)


def bag_stamps() -> list[int]:
    return [T0 + k * 10_000_000 for k in range(200)]


def test_live_bad_inputs(live: Live) -> None:
    """The bad-input phase: nothing from the NaN twist, fl alone missing at the steer
    tick (no vehicle wrench), nothing from the mismatched lists, then normal ticks."""
    for w in WHEELS:
        assert BAD['nan'] not in live.wrenches[w]
        assert BAD['lengths'] not in live.wrenches[w]
        assert BAD['good'] in live.wrenches[w] and BAD['final'] in live.wrenches[w]
        assert (BAD['steer'] in live.wrenches[w]) == (w != 'fl')
    assert BAD['steer'] not in live.vehicle and BAD['nan'] not in live.vehicle
    assert 'Traceback' not in live.stderr


def test_live_outputs_follow_the_kinematics(live: Live) -> None:
    """Every tick answered, stamped with the bag's header stamp; the loads are the
    kinematics' loads and sum to m g."""
    car = Vehicle()
    with open_bag(live.source) as bag:
        replay = run_vehicle_replay(bag, vehicle=car)
    for w in WHEELS:
        assert set(bag_stamps()) <= set(live.wrenches[w])
    stamps = bag_stamps()
    total = [sum(live.wrenches[w][s][2] for w in WHEELS) for s in stamps]
    assert np.allclose(total, car.mass * car.gravity, rtol=1e-12)
    first = wheel_states(car, vx=12.0, vy=0.0, yaw_rate=0.3,
                         wheel_speed=replay.states['fl']['wheel_state.wheel_speed'][:1]
                         .tolist() + [0.0] * 3, steer=[0.0] * 4, ay=3.6)
    assert live.wrenches['fl'][stamps[0]][2] == float(first.fz[0])
    # the patch carries the derived wheel state
    patch = live.patches['fr'][stamps[5]]
    assert float(patch['wheel_state.fz']) == live.wrenches['fr'][stamps[5]][2]
    assert {'wheel_state.vx', 'wheel_state.slip', 'wheel_state.alpha', 'wheel_state.steer',
            'wheel_state.wheel_speed', 'regime'} <= set(patch)


def test_recording_replays_bit_for_bit(live: Live, tmp_path: Path) -> None:
    with open_bag(live.recording) as bag:
        assert not bag.warnings
        assert {f'{NS}/odom', f'{NS}/joint_states', f'{NS}/imu', f'{NS}/vehicle_wrench'} <= \
            set(bag.topics)
        replay = run_vehicle_replay(bag)      # vehicle from the recorded vehicle.* params
        comparison = compare_with_recorded(bag, replay)
        rec_t, rec_v = recorded_wrenches(bag, f'{NS}/vehicle_wrench')
        rec_wheels = {w: recorded_wrenches(bag, f'{NS}/{w}/wrench') for w in WHEELS}
        raw_patches = {w: [bytes(m.data) for m in bag.messages([f'{NS}/{w}/patch'])]
                       for w in WHEELS}
    assert replay.recorded_parameters and replay.vehicle == Vehicle()
    assert comparison.identical, comparison.text()
    # warm-up + 200 ticks + the good ticks of the bad-input phase (+ the steer tick for
    # the wheels other than fl)
    assert {c.wheel: c.recorded for c in comparison.wheels} == {
        'fl': 203, 'fr': 204, 'rl': 204, 'rr': 204}
    assert replay.wrench_t_ns.tolist() == rec_t.tolist()
    assert np.array_equal(replay.wrench, rec_v)
    # bit for bit, not only equal in value (-0.0 is not 0.0 here)
    assert _bits(replay.wrench) == _bits(rec_v)
    for w in WHEELS:
        t, v = replay.wheels[w].wrenches()
        assert t.tolist() == rec_wheels[w][0].tolist(), w
        assert _bits(v) == _bits(rec_wheels[w][1]), w
    # the replay's patches decode to the node's (with the derived wheel states)
    write_replay_bag(replay, tmp_path / 'out')
    with open_bag(tmp_path / 'out') as out:
        for w in WHEELS:
            mine = [_patch(bytes(m.data)) for m in out.messages([f'{NS}/{w}/patch'])]
            assert mine == [_patch(r) for r in raw_patches[w]]
        t_out, v_out = recorded_wrenches(out, f'{NS}/vehicle_wrench')
    assert t_out.tolist() == rec_t.tolist() and np.array_equal(v_out, rec_v)


def _bits(values: np.ndarray) -> bytes:
    return np.ascontiguousarray(values, dtype=np.float64).tobytes()


def _patch(raw: bytes) -> tuple[int, str, tuple[tuple[str, str], ...]]:
    msg = deserialize_message(raw, DiagnosticArray)
    s = msg.status[0]
    return (stamp_ns(msg), s.message, tuple((v.key, v.value) for v in s.values))


def test_source_bag_replay_gives_the_live_results(live: Live) -> None:
    with open_bag(live.source) as bag:
        assert find_topics(bag).odom == '/odom'
        replay = run_vehicle_replay(bag, vehicle=Vehicle())
    for w in WHEELS:
        t, v = replay.wheels[w].wrenches()
        assert t.tolist() == bag_stamps()
        for stamp, row in zip(t.tolist(), v.tolist(), strict=True):
            assert tuple(row) == live.wrenches[w][stamp], (w, stamp)
    assert replay.wrench_t_ns.tolist() == bag_stamps()
    for stamp, row in zip(replay.wrench_t_ns.tolist(), replay.wrench.tolist(), strict=True):
        assert tuple(row) == live.vehicle[stamp]


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    return subprocess.run([sys.executable, '-m', 'tyre_ros.cli', *args], capture_output=True,
                          text=True, timeout=120, env=env, cwd=REPO)


def test_cli_replay(live: Live, tmp_path: Path) -> None:
    ok = cli('replay', str(live.recording), '--out', str(tmp_path / 'same'), '--compare')
    assert ok.returncode == 0, ok.stderr
    assert 'replay reproduces the recorded wrenches exactly' in ok.stderr
    assert f'{NS}/vehicle_wrench: 203' in ok.stderr
    assert 'vehicle_wrench: recorded 203, replayed 203, identical 203: identical' in ok.stderr
    heavy = cli('replay', str(live.recording), '--out', str(tmp_path / 'heavy'), '--compare',
                '--set', 'mu_x0=0.8')
    assert heavy.returncode == 1, heavy.stderr
    assert 'replay differs from the recording' in heavy.stderr
    car = Vehicle()
    vehicle_yaml = tmp_path / 'vehicle.yaml'
    vehicle_yaml.write_text(yaml.safe_dump({'vehicle': {
        'mass': 1200.0, 'wheel_joints': list(car.wheel_joints),
        'steer_joints': list(car.steer_joints)}}))
    other = cli('replay', str(live.source), '--vehicle', str(vehicle_yaml), '--out',
                str(tmp_path / 'light'), '--odom-topic', '/odom')
    assert other.returncode == 0, other.stderr
    with open_bag(tmp_path / 'light') as out:
        t, v = recorded_wrenches(out, '/vehicle_wrench')
    assert t.tolist() == bag_stamps()
    assert np.allclose(v[:, 2], 1200.0 * car.gravity, rtol=1e-12)
    # the shipped file, as documented: what the node (its defaults, the same car) published
    shipped = cli('replay', str(live.source), '--vehicle', str(REPO / 'config' / 'vehicle.yaml'),
                  '--out', str(tmp_path / 'shipped'))
    assert shipped.returncode == 0, shipped.stderr
    with open_bag(tmp_path / 'shipped') as out:
        t, v = recorded_wrenches(out, '/vehicle_wrench')
    assert t.tolist() == bag_stamps()
    assert _bits(v) == _bits(np.array([live.vehicle[s] for s in bag_stamps()]))
    bad = cli('replay', str(live.source), '--out', str(tmp_path / 'x'), '--odom-topic',
              '/nothing')
    assert bad.returncode != 0 and 'Traceback' not in bad.stderr
    assert '/nothing' in bad.stderr


def test_map_joint_element_by_name_and_scale(live: Live) -> None:
    car = Vehicle()
    joint = car.wheel_joints[0]
    with open_bag(live.source) as bag:
        layout = resolve(bag, [f'speed=/joint_states:velocity[{joint}]*0.31',
                               'slip=0', 'alpha=/joint_states:position[2]', 'fz=4000'],
                         wheels=['fl'])
        events = collect(bag, layout)
        raw = [bytes(m.data) for m in bag.messages(['/joint_states'])]
        speed = next(s for s in layout.sources if s.name == 'speed')
        assert speed.describe() == f'fl.speed <- /joint_states:velocity[{joint}]*0.31'
        with pytest.raises(Exception, match='JointState'):
            resolve(bag, ['speed=/odom:velocity[fl_joint]', 'slip=0', 'alpha=0', 'fz=1'],
                    wheels=['fl'])
    expected = []
    for r in raw:
        msg = deserialize_message(r, JointState)
        expected.append(msg.velocity[list(msg.name).index(joint)] * 0.31)
    key = events.keys.index(('fl', 'speed'))
    got = events.value[events.key == key]
    assert got.tolist() == expected
