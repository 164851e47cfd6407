"""``tyre-ros play``: republish a bag's messages at their recorded timing.

Like ``ros2 bag play`` (which needs rosbag2): messages go out as their recorded CDR bytes,
unchanged, at ``log_time`` offsets scaled by ``--rate``; with ``--clock`` the bag's time is
published on ``/clock`` before each message, so a node with ``use_sim_time`` sees the
recorded time. Topics whose message package is not installed are skipped with a warning.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from typing import Any

from tyre_ros.bag import QosProfile, open_bag

CLOCK_TOPIC = '/clock'


def register(sub: Any) -> None:
    parser = sub.add_parser('play', help='republish a bag at its recorded timing',
                            description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('bag', help='rosbag2 directory or .mcap/.db3 file')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='playback speed factor (default 1.0)')
    parser.add_argument('--clock', action='store_true',
                        help='publish the bag time on /clock (for use_sim_time)')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='play only these topics (default: all with installed types)')
    parser.add_argument('--delay', type=float, default=1.0,
                        help='seconds to wait for subscribers before the first message '
                             '(default 1.0)')
    parser.set_defaults(func=run)


def message_class(msg_type: str) -> Any | None:
    """The Python class of ``pkg/msg/Type``, or None when that package is not installed."""
    pkg, _, name = msg_type.rpartition('/')
    module_name = pkg.replace('/', '.')
    try:
        return getattr(importlib.import_module(module_name), name)
    except (ImportError, AttributeError, ValueError):
        return None


def _qos(profiles: list[QosProfile]) -> Any:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    first = profiles[0] if profiles else QosProfile()
    reliability = (ReliabilityPolicy.BEST_EFFORT if first.reliability == 'best_effort'
                   else ReliabilityPolicy.RELIABLE)
    durability = (DurabilityPolicy.TRANSIENT_LOCAL if first.durability == 'transient_local'
                  else DurabilityPolicy.VOLATILE)
    return QoSProfile(depth=1000, reliability=reliability, durability=durability)


def play(bag_path: str, *, rate: float = 1.0, clock: bool = False,
         topics: list[str] | None = None, delay: float = 1.0, log: Any = print) -> int:
    """Play the bag; returns the number of messages published."""
    import rclpy
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock

    if not rate > 0.0:
        raise ValueError(f'--rate must be > 0, got {rate}')
    bag = open_bag(bag_path)
    chosen = list(bag.topics) if topics is None else topics
    for name in chosen:
        if name not in bag.topics:
            raise ValueError(f'{bag_path}: no topic {name}; the bag has '
                             f'{", ".join(sorted(bag.topics))}')
    owned = not rclpy.ok()
    if owned:
        rclpy.init()
    node = rclpy.create_node('tyre_ros_player')
    try:
        pubs: dict[str, Any] = {}
        for name in chosen:
            info = bag.topics[name]
            cls = message_class(info.msg_type)
            if cls is None:
                log(f'play: skipping {name}: message type {info.msg_type} is not installed')
                continue
            pubs[name] = node.create_publisher(cls, name, _qos(info.qos_profiles))
        clock_pub = node.create_publisher(Clock, CLOCK_TOPIC, QoSProfile(depth=100)) \
            if clock else None
        # up to ``delay`` for every publisher to be matched (a blind sleep lost the first
        # seconds of a bag when discovery was slow), then a moment for the subscriber side
        waiting = [*pubs.values(), *([clock_pub] if clock_pub is not None else [])]
        deadline = time.monotonic() + max(delay, 0.0)
        while time.monotonic() < deadline and not all(
                p.get_subscription_count() > 0 for p in waiting):
            time.sleep(0.02)
        time.sleep(max(0.0, min(0.2, deadline - time.monotonic())))
        count = 0
        start_wall = time.monotonic()
        start_bag: int | None = None
        for msg in bag.messages(list(pubs)):
            if start_bag is None:
                start_bag = msg.log_time_ns
            target = start_wall + (msg.log_time_ns - start_bag) * 1e-9 / rate
            pause = target - time.monotonic()
            if pause > 0:
                time.sleep(pause)
            if clock_pub is not None:
                stamp = Clock()
                stamp.clock.sec = int(msg.log_time_ns // 1_000_000_000)
                stamp.clock.nanosec = int(msg.log_time_ns % 1_000_000_000)
                clock_pub.publish(stamp)
            pubs[msg.topic].publish(bytes(msg.data))
            count += 1
        time.sleep(0.2)  # let the last messages leave before the publishers go
        return count
    finally:
        bag.close()
        node.destroy_node()
        if owned:
            rclpy.try_shutdown()


def run(args: argparse.Namespace) -> int:
    try:
        count = play(args.bag, rate=args.rate, clock=args.clock, topics=args.topics,
                     delay=args.delay, log=lambda text: print(text, file=sys.stderr))
    except ValueError as exc:
        print(f'tyre-ros play: error: {exc}', file=sys.stderr)
        return 2
    print(f'tyre-ros play: published {count} messages from {args.bag}', file=sys.stderr)
    return 0
