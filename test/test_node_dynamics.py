"""tyre_node with ``dynamics: relaxation``, built in this process with a controlled clock.

The inputs go through the node's own subscription callbacks (serialized Float64) and every
published message is captured as the bytes the node published, then decoded with rclpy.
The truth is independent of the node: the steady model for the starts from steady, and the
closed form of MODEL.md section 7, ``y = y* + (y0 - y*) exp(-|Vx| dt / sigma)`` over the dt
of the node's own receive times, for the lag.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from std_msgs.msg import Header
from std_srvs.srv import Trigger
from test_node_support import PARAMS, SHIPPED_INPUT_TIMEOUT

from tyre_ros.node.tyre_node import TyreNode

pytest.importorskip('tyre_ros.core.transient')

T0 = 1_700_000_000_000_000_000
MS = 1_000_000
A = {'speed': 8.0, 'slip': 0.0, 'alpha': 0.0, 'fz': 3200.0}
B = {'speed': 8.0, 'slip': 0.03, 'alpha': 0.04, 'fz': 3200.0}


class Rig:
    """A node, its captured output, and a clock the test sets."""

    def __init__(self, node: TyreNode) -> None:
        self.node = node
        self.t_ns = T0
        self.out: list[tuple[str, bytes, int]] = []
        node._now_ns = lambda: self.t_ns
        node._publish_raw = (  # type: ignore[method-assign]
            lambda pub, raw, t_ns: self.out.append((pub.topic_name, raw, t_ns)))
        self.callbacks = {key: sub.callback
                          for key, sub in node._subscriptions_by_input.items()}

    def send(self, values: dict[str, float], t_ns: int, wheel: str = 'fl') -> None:
        self.t_ns = t_ns
        for name, value in values.items():
            self.callbacks[(wheel, name)](b'\x00\x01\x00\x00' + struct.pack('<d', value))

    def wrenches(self, wheel: str = 'fl') -> list[WrenchStamped]:
        return [deserialize_message(raw, WrenchStamped) for topic, raw, _ in self.out
                if topic == f'/{wheel}/wrench']

    def patches(self, wheel: str = 'fl') -> list[dict[str, str]]:
        return [{kv.key: kv.value for kv in deserialize_message(raw, DiagnosticArray)
                 .status[0].values} for topic, raw, _ in self.out
                if topic == f'/{wheel}/patch']

    def diagnostics(self, wheel: str = 'fl') -> dict[str, str]:
        report = getattr(self.node, '_report', None)   # a report is due now
        if report is not None:
            report.due_ns = 0
        self.node._publish_diagnostics()
        topic, raw, _ = self.out[-1]
        assert topic == '/diagnostics'
        (status,) = [s for s in deserialize_message(raw, DiagnosticArray).status
                     if s.hardware_id == f'/tyre_node/{wheel}']
        return {kv.key: kv.value for kv in status.values}

    def steady(self, values: dict[str, float]) -> Any:
        v = values
        return self.node.model.evaluate(vx=v['speed'], slip=v['slip'], alpha=v['alpha'],
                                        fz=v['fz'])


@pytest.fixture
def make_rig() -> Iterator[Callable[[str], Rig]]:
    made: list[tuple[TyreNode, Context]] = []

    def make(dynamics: str) -> Rig:
        context = Context()
        rclpy.init(context=context, args=['tyre_node', '--ros-args', '--params-file',
                                          str(PARAMS), '-p', f'dynamics:={dynamics}'])
        node = TyreNode(context=context)
        made.append((node, context))
        return Rig(node)

    yield make
    for node, context in made:
        node.close()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def force(msg: WrenchStamped) -> tuple[float, float, float]:
    return msg.wrench.force.x, msg.wrench.force.y, msg.wrench.torque.z


def steady_force(r: Any) -> tuple[float, float, float]:
    return float(r.fx), float(r.fy), float(r.mz)


def close(a: tuple[float, ...], b: tuple[float, ...], rel: float = 1e-12) -> bool:
    return all(math.isclose(x, y, rel_tol=rel, abs_tol=rel * 1e3) for x, y in
               zip(a, b, strict=True))


def test_first_computation_starts_from_steady(make_rig: Callable[[str], Rig]) -> None:
    rig = make_rig('relaxation')
    rig.send(B, T0)
    (w,) = rig.wrenches()
    assert close(force(w), steady_force(rig.steady(B)))       # no start-up jump
    (patch,) = rig.patches()
    assert float(patch['slip_transient']) == B['slip']
    assert math.isclose(float(patch['alpha_transient']), B['alpha'], rel_tol=1e-15)
    assert float(patch['sigma_y']) > 0.0 and float(patch['sigma_x']) > 0.0
    d = rig.diagnostics()
    assert d['dynamics'] == 'relaxation' and d['dynamics starts from steady'] == '1'
    # /diagnostics carries the transient slips and the sigmas of the last computation
    assert float(d['slip transient']) == B['slip']
    assert float(d['alpha transient [rad]']) == float(patch['alpha_transient'])
    assert float(d['sigma_x [m]']) == float(patch['sigma_x'])
    assert float(d['sigma_y [m]']) == float(patch['sigma_y'])


def test_a_step_lags_as_the_closed_form_over_the_recorded_dt(
        make_rig: Callable[[str], Rig]) -> None:
    rig = make_rig('relaxation')
    rig.send(A, T0)
    times = [T0 + 7 * MS, T0 + 19 * MS, T0 + 23 * MS, T0 + 60 * MS]
    kappa, tan_a = A['slip'], math.tan(A['alpha'])
    steady_b = steady_force(rig.steady(B))
    for k, t in enumerate(times):
        rig.send(B, t)
        patch = rig.patches()[-1]
        sigma_x, sigma_y = float(patch['sigma_x']), float(patch['sigma_y'])
        dt = ((t - (times[k - 1] if k else T0)) * 1e-9)
        travelled = abs(B['speed']) * dt
        kappa = B['slip'] + (kappa - B['slip']) * math.exp(-travelled / sigma_x)
        tan_a = math.tan(B['alpha']) + (tan_a - math.tan(B['alpha'])) * math.exp(
            -travelled / sigma_y)
        assert math.isclose(float(patch['slip_transient']), kappa, rel_tol=1e-12,
                            abs_tol=1e-15), k
        assert math.isclose(math.tan(float(patch['alpha_transient'])), tan_a, rel_tol=1e-12,
                            abs_tol=1e-15), k
        got = force(rig.wrenches()[-1])
        # the force is the steady model at the transient slips ...
        at = rig.node.model.evaluate(vx=B['speed'], slip=float(patch['slip_transient']),
                                     alpha=float(patch['alpha_transient']), fz=B['fz'])
        assert close(got, steady_force(at), 1e-9), k
        # ... whose side force is below the steady one of the new inputs: it lags
        assert abs(got[1]) < abs(steady_b[1]), k
    assert rig.diagnostics()['dynamics starts from steady'] == '1'


def test_time_backwards_resets_and_is_counted(make_rig: Callable[[str], Rig]) -> None:
    rig = make_rig('relaxation')
    rig.send(A, T0)
    rig.send(B, T0 + 10 * MS)
    lagged = force(rig.wrenches()[-1])
    assert not close(lagged, steady_force(rig.steady(B)), 1e-3)
    rig.send(B, T0 + 5 * MS)                                    # a clock reset / bag loop
    assert close(force(rig.wrenches()[-1]), steady_force(rig.steady(B)))
    d = rig.diagnostics()
    assert d['dynamics time backwards'] == '1'
    assert d['dynamics starts from steady'] == '2'
    rig.send(A, T0 + 6 * MS)                                    # forward again: lags
    assert not close(force(rig.wrenches()[-1]), steady_force(rig.steady(A)), 1e-3)
    assert rig.diagnostics()['dynamics time backwards'] == '1'


def test_a_gap_longer_than_input_timeout_starts_from_steady(
        make_rig: Callable[[str], Rig]) -> None:
    rig = make_rig('relaxation')
    rig.send(A, T0)
    gap = int((SHIPPED_INPUT_TIMEOUT + 0.01) * 1e9)
    rig.send(B, T0 + gap)
    assert close(force(rig.wrenches()[-1]), steady_force(rig.steady(B)))
    d = rig.diagnostics()
    assert d['dynamics gaps > input_timeout'] == '1' and d['dynamics starts from steady'] == '2'


def test_live_switch_starts_from_steady_and_bad_values_are_rejected(
        make_rig: Callable[[str], Rig]) -> None:
    rig = make_rig('steady')
    rig.send(A, T0)
    rig.send(B, T0 + 5 * MS)
    assert force(rig.wrenches()[-1]) == steady_force(rig.steady(B))   # steady: no lag
    assert 'slip_transient' not in rig.patches()[-1]
    assert rig.diagnostics()['dynamics'] == 'steady'
    for bad in ('bogus', 'Relaxation', ''):
        (result,) = rig.node.set_parameters([Parameter('dynamics', value=bad)])
        assert not result.successful
        assert 'dynamics' in result.reason and repr(bad) in result.reason
        assert 'steady, relaxation' in result.reason
        assert rig.node.get_parameter('dynamics').value == 'steady'
    (result,) = rig.node.set_parameters([Parameter('dynamics', value='relaxation')])
    assert result.successful, result.reason
    rig.send(A, T0 + 8 * MS)                       # first under relaxation: steady, no jump
    assert close(force(rig.wrenches()[-1]), steady_force(rig.steady(A)))
    rig.send(B, T0 + 12 * MS)                      # then it lags
    assert not close(force(rig.wrenches()[-1]), steady_force(rig.steady(B)), 1e-3)
    (result,) = rig.node.set_parameters([Parameter('dynamics', value='steady')])
    assert result.successful
    rig.send(B, T0 + 14 * MS)
    assert force(rig.wrenches()[-1]) == steady_force(rig.steady(B))
    # relaxation -> steady -> relaxation: the old (lagging) state is not resumed, the wheel
    # starts again from the steady state of its inputs
    (result,) = rig.node.set_parameters([Parameter('dynamics', value='relaxation')])
    assert result.successful
    rig.send(A, T0 + 16 * MS)
    assert close(force(rig.wrenches()[-1]), steady_force(rig.steady(A)))
    assert float(rig.patches()[-1]['slip_transient']) == A['slip']
    assert rig.diagnostics()['dynamics starts from steady'] == '2'


def test_reset_dynamics_service(make_rig: Callable[[str], Rig]) -> None:
    rig = make_rig('relaxation')
    node = rig.node
    client_node = rclpy.create_node('reset_client', context=node.context)
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    executor.add_node(client_node)
    try:
        client = client_node.create_client(Trigger, '/tyre_node/reset_dynamics')
        assert client.wait_for_service(timeout_sec=10.0)
        rig.send(A, T0)
        rig.send(B, T0 + 10 * MS)
        assert not close(force(rig.wrenches()[-1]), steady_force(rig.steady(B)), 1e-3)
        rig.t_ns = T0 + 11 * MS
        future = client.call_async(Trigger.Request())
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        response = future.result()
        assert response is not None and response.success
        assert '4 wheels' in response.message
        (reset,) = [deserialize_message(raw, Header) for topic, raw, _ in rig.out
                    if topic == '/tyre_node/dynamics_reset']
        assert reset.stamp.sec * 1_000_000_000 + reset.stamp.nanosec == T0 + 11 * MS
        rig.send(B, T0 + 12 * MS)
        assert close(force(rig.wrenches()[-1]), steady_force(rig.steady(B)))
        d = rig.diagnostics()
        assert d['dynamics resets (service)'] == '1' and d['dynamics starts from steady'] == '2'
    finally:
        executor.shutdown()
        client_node.destroy_node()
