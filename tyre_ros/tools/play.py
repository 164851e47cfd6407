"""``tyre-ros play``: republish a bag's messages at their recorded timing.

Like ``ros2 bag play`` (which needs rosbag2): messages go out as their recorded CDR bytes,
unchanged, at ``log_time`` offsets scaled by ``--rate``; with ``--clock`` the bag's time is
published on ``/clock`` before each message, so a node with ``use_sim_time`` sees the
recorded time. Topics whose message package is not installed are skipped with a warning.

The bag is read and checked before the first message goes out: damaged parts are skipped
with a warning naming them (offset, topics, messages lost), or, with ``--strict``, nothing
is played and the exit status is 1. SIGINT/SIGTERM stop the playback between two messages
(exit status 0, the count so far reported); no wait outlasts a signal.
"""

from __future__ import annotations

import argparse
import importlib
import math
import sys
import time
from dataclasses import dataclass
from typing import Any

from tyre_ros.bag import QosProfile, open_bag
from tyre_ros.tools.common import StopRequest, add_strict_option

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
    add_strict_option(parser)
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


@dataclass
class PlayReport:
    """What a playback did."""

    published: int
    skipped: str = ''        #: ``Bag.skip_summary()``: '' when the bag was read whole
    skips: tuple[str, ...] = ()
    refused: bool = False    #: ``strict`` and something was skipped: nothing published
    stopped_by: str = ''     #: the signal that stopped the playback early ('' if none)


def play(bag_path: str, *, rate: float = 1.0, clock: bool = False,
         topics: list[str] | None = None, delay: float = 1.0, log: Any = print) -> int:
    """Play the bag; returns the number of messages published."""
    return play_bag(bag_path, rate=rate, clock=clock, topics=topics, delay=delay,
                    log=log).published


def play_bag(bag_path: str, *, rate: float = 1.0, clock: bool = False,
             topics: list[str] | None = None, delay: float = 1.0, log: Any = print,
             strict: bool = False, stop: StopRequest | None = None) -> PlayReport:
    """Play the bag. ``stop`` (installed by the caller) ends it between two messages; rclpy's
    own signal handlers are then not installed (they invalidate the context mid-publish)."""
    import rclpy
    from rclpy.qos import QoSProfile
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock

    if not (rate > 0.0 and math.isfinite(rate)):
        raise ValueError(f'--rate must be a finite number > 0, got {rate}')
    if not (delay >= 0.0 and math.isfinite(delay)):
        raise ValueError(f'--delay must be a finite number >= 0, got {delay}')
    waiter = stop or StopRequest()  # not installed: its sleep is a plain (sliced) sleep
    with open_bag(bag_path) as bag:
        for warning in bag.warnings:
            log(f'play: warning: {warning}')
        chosen = list(bag.topics) if topics is None else topics
        for name in chosen:
            if name not in bag.topics:
                raise ValueError(f'{bag_path}: no topic {name}; the bag has '
                                 f'{", ".join(sorted(bag.topics))}')
        skips = bag.verify()
        report = PlayReport(0, bag.skip_summary(), tuple(s.text() for s in skips))
        if skips and strict:
            report.refused = True
            return report
        if skips:
            log(f'play: warning: skipped {report.skipped}')
            for line in report.skips:
                log(f'  skipped: {line}')
        owned = not rclpy.ok()
        if owned:
            rclpy.init(signal_handler_options=SignalHandlerOptions.NO if stop is not None
                       else SignalHandlerOptions.ALL)
        node = rclpy.create_node('tyre_ros_player')
        try:
            _publish(bag, node, chosen, rate, clock, delay, log, waiter, report, Clock,
                     QoSProfile)
        finally:
            node.destroy_node()
            if owned:
                rclpy.try_shutdown()
    if waiter.requested:
        report.stopped_by = waiter.name
    return report


def _publish(bag: Any, node: Any, chosen: list[str], rate: float, clock: bool, delay: float,
             log: Any, waiter: StopRequest, report: PlayReport, clock_type: Any,
             qos_type: Any) -> None:
    pubs: dict[str, Any] = {}
    for name in chosen:
        info = bag.topics[name]
        cls = message_class(info.msg_type)
        if cls is None:
            log(f'play: skipping {name}: message type {info.msg_type} is not installed')
            continue
        pubs[name] = node.create_publisher(cls, name, _qos(info.qos_profiles))
    clock_pub = node.create_publisher(clock_type, CLOCK_TOPIC, qos_type(depth=100)) \
        if clock else None
    # up to ``delay`` for every publisher to be matched (a blind sleep lost the first
    # seconds of a bag when discovery was slow), then a moment for the subscriber side
    waiting = [*pubs.values(), *([clock_pub] if clock_pub is not None else [])]
    deadline = time.monotonic() + delay
    while time.monotonic() < deadline and not all(
            p.get_subscription_count() > 0 for p in waiting):
        if not waiter.sleep(0.02):
            return
    if not waiter.sleep(min(0.2, deadline - time.monotonic())):
        return
    start_wall = time.monotonic()
    start_bag: int | None = None
    for msg in bag.messages(list(pubs)):
        if start_bag is None:
            start_bag = msg.log_time_ns
        target = start_wall + (msg.log_time_ns - start_bag) * 1e-9 / rate
        if not waiter.sleep(target - time.monotonic()):
            return
        if clock_pub is not None:
            stamp = clock_type()
            stamp.clock.sec = int(msg.log_time_ns // 1_000_000_000)
            stamp.clock.nanosec = int(msg.log_time_ns % 1_000_000_000)
            clock_pub.publish(stamp)
        pubs[msg.topic].publish(bytes(msg.data))
        report.published += 1
    report.skipped = bag.skip_summary()  # iterating finds nothing new after verify()
    waiter.sleep(0.2)  # let the last messages leave before the publishers go


def run(args: argparse.Namespace) -> int:
    with StopRequest() as stop:
        try:
            report = play_bag(args.bag, rate=args.rate, clock=args.clock, topics=args.topics,
                              delay=args.delay, log=lambda text: print(text, file=sys.stderr),
                              strict=args.strict, stop=stop)
        except ValueError as exc:
            print(f'tyre-ros play: error: {exc}', file=sys.stderr)
            return 2
    if report.refused:
        print(f'tyre-ros play: error: --strict: skipped {report.skipped}; first: '
              f'{report.skips[0]}; nothing published', file=sys.stderr)
        return 1
    how = f' (stopped by {report.stopped_by})' if report.stopped_by else ''
    lost = f'; skipped {report.skipped}' if report.skipped else ''
    print(f'tyre-ros play: published {report.published} messages from {args.bag}{how}{lost}',
          file=sys.stderr)
    return 0
