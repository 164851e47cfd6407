"""tyre_node built in this process (no DDS peers needed): its time source and its patches."""

from __future__ import annotations

import struct
from collections.abc import Iterator
from typing import Any

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from test_node_support import PARAMS

from tyre_ros.node.tyre_node import TyreNode


@pytest.fixture
def node() -> Iterator[TyreNode]:
    context = Context()
    rclpy.init(context=context, args=['tyre_node', '--ros-args', '--params-file', str(PARAMS)])
    n = TyreNode(context=context)
    yield n
    n.close()
    n.destroy_node()
    rclpy.try_shutdown(context=context)


def test_time_source_is_the_node_clock(node: TyreNode) -> None:
    """Without use_sim_time the node reads the system clock directly; it must be the ROS
    clock's time. With use_sim_time (set live) it is the ROS clock again: 0 until /clock."""
    clock = node.get_clock()
    for _ in range(100):
        before = clock.now().nanoseconds
        t = node._now_ns()
        after = clock.now().nanoseconds
        assert before <= t <= after
    assert node.set_parameters([Parameter('use_sim_time', value=True)])[0].successful
    assert node._now_ns() == clock.now().nanoseconds == 0
    assert node.set_parameters([Parameter('use_sim_time', value=False)])[0].successful
    before = clock.now().nanoseconds
    assert before <= node._now_ns() <= clock.now().nanoseconds


def _raw(value: float) -> bytes:
    return b'\x00\x01\x00\x00' + struct.pack('<d', value)


def test_patches_follow_the_queued_work(node: TyreNode) -> None:
    """A computation publishes its wrench at once and posts its patch as one task that the
    executor runs next; without an executor the patch goes out at once."""
    published: list[str] = []
    def record(pub: Any, raw: bytes, t_ns: int) -> None:
        if pub.topic_name != '/diagnostics':  # due once a second, from any thread
            published.append(pub.topic_name)
    node._publish_raw = record  # type: ignore[method-assign]
    callbacks = {key: sub.callback for key, sub in node._subscriptions_by_input.items()}
    tick = {'speed': 10.0, 'slip': 0.02, 'alpha': 0.03, 'fz': 3000.0}

    def send(wheel: str) -> None:
        for name, value in tick.items():
            callbacks[(wheel, name)](_raw(value))

    send('fl')  # not added to an executor yet
    assert published == ['/fl/wrench', '/fl/patch']
    published.clear()
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    send('fl')
    send('fr')
    assert published == ['/fl/wrench', '/fr/wrench']
    executor.spin_once(timeout_sec=1.0)
    assert published == ['/fl/wrench', '/fr/wrench', '/fl/patch', '/fr/patch']
    send('rl')
    node.close()  # shutdown publishes what is pending
    assert published[-2:] == ['/rl/wrench', '/rl/patch']
    executor.shutdown()


def test_tester_drops_late_answers_to_warm_up_ticks() -> None:
    """The tester helper: an answer to a resent warm-up tick that arrives after the warm-up
    (recognised by its load) is dropped with its patch; everything else is kept."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from test_node_support import WARM_UP_FZ, Tester

    def wrench(fz: float, nanosec: int) -> WrenchStamped:
        m = WrenchStamped()
        m.wrench.force.z = fz
        m.header.stamp.nanosec = nanosec
        return m

    def patch(nanosec: int) -> DiagnosticArray:
        m = DiagnosticArray()
        m.header.stamp.nanosec = nanosec
        return m

    t = Tester('tester_warm_up')
    try:
        t.warming_up = True
        t._on_wrench('fl', wrench(WARM_UP_FZ, 1))
        t._on_patch('fl', patch(1))
        assert len(t.wrenches['fl']) == len(t.patches['fl']) == 1
        t.warming_up = False
        t.wrenches['fl'].clear()
        t.patches['fl'].clear()
        t._on_wrench('fl', wrench(WARM_UP_FZ, 2))  # late answer to a resend
        t._on_patch('fl', patch(2))
        t._on_wrench('fl', wrench(3000.0, 3))       # the test's own tick
        t._on_patch('fl', patch(3))
        assert [m.header.stamp.nanosec for m in t.wrenches['fl']] == [3]
        assert [m.header.stamp.nanosec for m in t.patches['fl']] == [3]
    finally:
        t.close()
