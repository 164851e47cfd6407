"""The demo's vehicle side: a ROS 2 node that drives ``tyre_node`` with a manoeuvre,
collects the wrenches it publishes, and changes a parameter live halfway."""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field
from typing import Any

import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

from tyre_ros.tools.manoeuvre import Manoeuvre

INPUTS = ('speed', 'slip', 'alpha', 'fz')


@dataclass
class Received:
    """Wrenches received per wheel: stamp [ns] and (fx, fy, fz, mx, my, mz)."""

    t_ns: list[int] = field(default_factory=list)
    values: list[tuple[float, ...]] = field(default_factory=list)


class DemoDriver(Node):
    def __init__(self, namespace: str, wheels: tuple[str, ...]) -> None:
        super().__init__('tyre_demo_driver')
        qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self.pubs = {(w, n): self.create_publisher(Float64, f'{namespace}/{w}/{n}', qos)
                     for w in wheels for n in INPUTS}
        self.received = {w: Received() for w in wheels}
        self.wrench_topics = [f'{namespace}/{w}/wrench' for w in wheels]
        for w, topic in zip(wheels, self.wrench_topics, strict=True):
            self.create_subscription(WrenchStamped, topic,
                                     functools.partial(self._on_wrench, w), qos)
        self.params = AsyncParameterClient(self, f'{namespace}/tyre_node')
        self._msg = Float64()

    def _on_wrench(self, wheel: str, msg: WrenchStamped) -> None:
        r = self.received[wheel]
        r.t_ns.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
        f, m = msg.wrench.force, msg.wrench.torque
        r.values.append((f.x, f.y, f.z, m.x, m.y, m.z))

    def wait_for_tyre_node(self, timeout: float = 20.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            connected = (all(p.get_subscription_count() > 0 for p in self.pubs.values())
                         and all(self.count_publishers(t) > 0 for t in self.wrench_topics))
            if connected and self.params.services_are_ready():
                settle = time.monotonic() + 0.5   # let both ends finish matching
                while time.monotonic() < settle:
                    rclpy.spin_once(self, timeout_sec=0.05)
                return
            rclpy.spin_once(self, timeout_sec=0.05)
        raise RuntimeError('tyre_node did not come up (no subscriptions or parameter '
                           f'services within {timeout:.0f} s)')

    def publish_tick(self, states: dict[str, dict[str, Any]], i: int) -> None:
        msg = self._msg
        for (wheel, name), pub in self.pubs.items():
            msg.data = float(states[wheel][name][i])
            pub.publish(msg)

    def change_parameters(self, values: dict[str, float | str],
                          timeout: float = 10.0) -> list[Any]:
        future = self.params.set_parameters_atomically(
            [Parameter(k, value=v if isinstance(v, str) else float(v))
             for k, v in values.items()])
        rclpy.spin_until_future_complete(self, future, timeout_sec=timeout)
        if not future.done():
            raise RuntimeError('tyre_node did not answer the parameter change')
        return [future.result().result]

    def drive(self, manoeuvre: Manoeuvre, change_at: float, change: dict[str, float | str],
              log: Any = print) -> float:
        """Publish every tick at the manoeuvre's rate; returns the time of the change."""
        t = manoeuvre.t
        period = float(t[1] - t[0])
        start = time.monotonic()
        changed_at = -1.0
        for i in range(t.size):
            target = start + i * period
            while True:
                rest = target - time.monotonic()
                if rest <= 0:
                    break
                rclpy.spin_once(self, timeout_sec=min(rest, 0.005))
            if changed_at < 0 and t[i] >= change_at:
                result = self.change_parameters(change)[0]
                if not result.successful:
                    raise RuntimeError(f'parameter change rejected: {result.reason}')
                changed_at = float(t[i])
                log(f'  t = {t[i]:.2f} s: live change {change} accepted')
            self.publish_tick(manoeuvre.states, i)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            rclpy.spin_once(self, timeout_sec=0.02)
        return changed_at
