"""tyre_node in ``inputs: vehicle`` mode beside the 16-topic mode and the echo baseline
(prints figures; not a test).

The same harness as ``bench_node.py`` (node, publisher and receiver as three processes on
localhost, reliable QoS, the shipped params file, a patch every computation). In vehicle
mode the publisher sends, per tick, one ``nav_msgs/Odometry`` and one
``sensor_msgs/JointState`` (four wheel spin joints and two steer joints) of the default
car turning, both stamped with the send time; the receiver takes the four wheel wrenches
and ``vehicle_wrench``. Per rate: lost wheel-ticks (and lost vehicle wrenches), p50/p99
latency from the end of the tick's publishing to each wrench (as ``bench_node.py``), and
from the input header stamp to the wrench (the stamp the wrench carries), node CPU.

    .venv/bin/python bench/bench_vehicle_node.py                    # 500 and 1000 Hz
    .venv/bin/python bench/bench_vehicle_node.py --rates 500 --duration 8 --modes vehicle
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_node  # noqa: E402
from node_harness import (  # noqa: E402
    PARAMS,
    REPO,
    WHEELS,
    cpu_share,
    Receiver,
    decode_wrenches,
    percentiles,
    ros_env,
    stop_node,
)


def publisher_main(ns: str, rate: float, duration: float, out: str) -> None:
    """Publisher role: odometry + joint states per tick, stamped with the send time."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from tyre_ros.core.vehicle import Vehicle
    car = Vehicle()
    rclpy.init()
    node = rclpy.create_node('bench_vehicle_publisher')
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    p_odom = node.create_publisher(Odometry, f'{ns}/odom', qos)
    p_js = node.create_publisher(JointState, f'{ns}/joint_states', qos)
    deadline = time.monotonic() + 30
    while p_odom.get_subscription_count() == 0 or p_js.get_subscription_count() == 0:
        if time.monotonic() > deadline:
            sys.exit('bench publisher: the node did not appear')
        time.sleep(0.05)
    time.sleep(1.0)
    odom = Odometry()
    odom.header.frame_id = 'odom'
    odom.child_frame_id = car.base_frame
    js = JointState()
    js.name = [*car.wheel_joints, *[j for j in car.steer_joints if j]]
    period = 1.0 / rate
    n_ticks = int(rate * duration)
    stamps: list[int] = []
    sent: list[int] = []
    late: list[float] = []
    start = time.monotonic() + 0.05
    t_start = time.time_ns()
    for k in range(n_ticks):
        target = start + k * period
        delay = target - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        v = 15.0 + 0.001 * (k % 1000)
        stamp = time.time_ns()
        sec, nsec = divmod(stamp, 1_000_000_000)
        odom.header.stamp.sec, odom.header.stamp.nanosec = sec, nsec
        odom.twist.twist.linear.x = v
        odom.twist.twist.angular.z = 0.2
        js.header.stamp.sec, js.header.stamp.nanosec = sec, nsec
        js.velocity = [v * 1.01 / r for r in car.wheel_radius] + [0.0, 0.0]
        js.position = [0.0] * 4 + [0.05, 0.045]
        p_odom.publish(odom)
        p_js.publish(js)
        stamps.append(stamp)
        sent.append(time.time_ns())
        late.append(time.monotonic() - target)
    t_end = time.time_ns()
    Path(out).write_text(json.dumps({'stamps': stamps, 'sent': sent, 'start': t_start,
                                       'end': t_end, 'late': late}))
    for p in (p_odom, p_js):
        p.wait_for_all_acked(Duration(seconds=1.0))
    time.sleep(0.3)
    node.destroy_node()
    rclpy.shutdown()


def run_vehicle(rates: list[float], duration: float) -> list[dict[str, float]]:
    ns = '/bench_vehicle'
    env = ros_env()
    cmd = [str(Path(sys.prefix) / 'bin' / 'tyre_node', ), '--executor', 'events',
           '--ros-args', '--params-file', str(PARAMS), '-p', 'inputs:=vehicle']
    log = tempfile.NamedTemporaryFile(prefix='bench_vehicle_node_', suffix='.log',
                                      delete=False)   # never a pipe nobody reads
    node_proc = subprocess.Popen([*bench_node.NODE_PREFIX, *cmd, '-r', f'__ns:={ns}'],
                                 env=env, stdout=subprocess.DEVNULL, stderr=log)
    topics = [*WHEELS, 'vehicle']
    rx = Receiver('bench_vehicle_receiver',
                  {w: f'{ns}/vehicle_wrench' if w == 'vehicle' else f'{ns}/{w}/wrench'
                   for w in topics})
    received = rx.received
    rows = []
    try:
        rx.wait_for_node()
        for rate in rates:
            data, cpu_samples = rx.measure(__file__, ns, rate, duration, env, node_proc.pid)
            index = {s: k for k, s in enumerate(data['stamps'])}
            sent, t0, t1 = data['sent'], data['start'], data['end']
            lat: list[float] = []
            from_stamp: list[float] = []
            answered: dict[str, set[int]] = {}
            for w in topics:
                seen = answered[w] = set()
                for _, t_rx, stamp in decode_wrenches(received[w]):
                    k = index.get(stamp)
                    if k is not None and k not in seen:
                        seen.add(k)
                        if w != 'vehicle':
                            lat.append((t_rx - sent[k]) * 1e-6)
                            from_stamp.append((t_rx - stamp) * 1e-6)
            n = len(sent)
            lost = n * len(WHEELS) - sum(len(answered[w]) for w in WHEELS)
            lost_vehicle = n - len(answered['vehicle'])
            cpu = cpu_share(cpu_samples, t0, t1)
            p50, p99 = percentiles(lat)
            s50, s99 = percentiles(from_stamp)
            late_ms = [x * 1e3 for x in data['late']]
            row = {'rate': rate, 'ticks': n, 'lost': lost, 'lost_vehicle': lost_vehicle,
                   'p50_ms': p50, 'p99_ms': p99, 'stamp_p50_ms': s50, 'stamp_p99_ms': s99,
                   'cpu': 100.0 * cpu, 'sender_late': sum(x > 1.0 for x in late_ms)}
            rows.append(row)
            print(f'  {"vehicle":15s} {rate:7.0f} Hz ticks {n:6d} lost wheel-ticks {lost:6d} '
                  f'(vehicle_wrench {lost_vehicle})  p50 {p50:6.3f} ms  p99 {p99:7.3f} ms  '
                  f'input stamp -> wrench p50 {s50:6.3f} ms p99 {s99:7.3f} ms  node CPU '
                  f'{row["cpu"]:5.1f} %  (publisher > 1 ms late {row["sender_late"]} ticks)',
                  flush=True)
    finally:
        rx.close()
        stop_node(node_proc)
        log.close()
        print(f'  (node log: {log.name})')
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--role', default='bench', choices=['bench', 'publish'])
    parser.add_argument('--rates', type=float, nargs='+', default=[500.0, 1000.0])
    parser.add_argument('--duration', type=float, default=4.0, help='s per rate')
    parser.add_argument('--modes', nargs='+', default=['baseline', 'wheel_topics', 'vehicle'],
                        choices=['baseline', 'wheel_topics', 'vehicle'])
    parser.add_argument('--repeat', type=int, default=1,
                        help='runs of the whole sequence; prints medians per mode and rate')
    parser.add_argument('--ns', default='')
    parser.add_argument('--rate', type=float, default=500.0)
    parser.add_argument('--out', default='')
    args = parser.parse_args()
    if args.role == 'publish':
        publisher_main(args.ns, args.rate, args.duration, args.out)
        return
    print(f'tyre_node vehicle-mode benchmark: {args.duration:g} s per rate, '
          f'{os.cpu_count()} cores, EventsExecutor, reliable; repo {REPO}')
    results: dict[tuple[str, float], list[dict[str, float]]] = {}
    for _ in range(args.repeat):
        for mode in args.modes:   # interleaved: a slow spell of the machine hits every mode
            if mode == 'vehicle':
                rows = run_vehicle(args.rates, args.duration)
            else:   # bench_node's own harness: 16 Float64 topics per tick
                rows = bench_node.run_executor('baseline' if mode == 'baseline' else 'events',
                                               args.rates, args.duration)
            for row in rows:
                results.setdefault((mode, row['rate']), []).append(row)
    if args.repeat > 1:
        print(f'medians over {args.repeat} runs (lost = wheel-ticks; stamp = from the input '
              'stamp, for the 16-topic modes from the receive time of the last input):')
        for (mode, rate), rows in results.items():
            med = {k: statistics.median(r[k] for r in rows)
                   for k in ('lost', 'p50_ms', 'p99_ms', 'stamp_p50_ms', 'stamp_p99_ms', 'cpu')}
            p99 = sorted(r['p99_ms'] for r in rows)
            print(f'  {mode:13s} {rate:6.0f} Hz  lost {med["lost"]:6.0f} (runs with loss '
                  f'{sum(r["lost"] > 0 for r in rows)}/{len(rows)})  p50 {med["p50_ms"]:.3f} ms'
                  f'  p99 {med["p99_ms"]:.3f} ms ({p99[0]:.2f}-{p99[-1]:.2f})  stamp p50 '
                  f'{med["stamp_p50_ms"]:.3f} / p99 {med["stamp_p99_ms"]:.3f} ms  CPU '
                  f'{med["cpu"]:.0f} %', flush=True)


if __name__ == '__main__':
    main()
