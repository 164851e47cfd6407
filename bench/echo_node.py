"""The floor of ``bench_node.py``: an rclpy node that does nothing but answer.

Same topics, QoS and executor as ``tyre_node`` (16 raw Float64 subscriptions, best effort,
EventsExecutor), and on each wheel's ``fz`` it publishes a serialized WrenchStamped with
``force.z = fz``: no model, no patch, no diagnostics, no parameters. What ``bench_node.py
--baseline`` measures with it is what the harness, DDS and rclpy cost on this machine;
``tyre_node`` can only add to it.

    .venv/bin/python bench/echo_node.py --ros-args -r __ns:=/bench_echo
"""

from __future__ import annotations

import signal
import sys
from typing import Any

import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.experimental import EventsExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from std_msgs.msg import Float64

from tyre_ros.bag.cdr_write import WrenchStampedEncoder, float64_value

WHEELS = ('fl', 'fr', 'rl', 'rr')
INPUTS = ('speed', 'slip', 'alpha', 'fz')


def main() -> None:
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(1))
    rclpy.init(args=sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('tyre_node')
    inputs = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    outputs = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    subs = []
    for wheel in WHEELS:
        pub = node.create_publisher(WrenchStamped, f'{wheel}/wrench', outputs)
        enc = WrenchStampedEncoder(f'{wheel}_wheel')
        clock = node.get_clock()

        def on_fz(raw: bytes, pub: Any = pub, enc: Any = enc, clock: Any = clock) -> None:
            fz = float64_value(raw)
            pub.publish(enc.encode(clock.now().nanoseconds, 0.0, 0.0, fz, 0.0, 0.0, 0.0))

        for name in INPUTS:
            callback = on_fz if name == 'fz' else (lambda raw: None)
            subs.append(node.create_subscription(Float64, f'{wheel}/{name}', callback, inputs,
                                                 raw=True))
    executor = EventsExecutor()
    executor.add_node(node)
    while rclpy.ok() and not stop:
        executor.spin_until_future_complete(Future(), timeout_sec=0.1)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()
