"""End-to-end benchmark of tyre_node (prints figures; not a test).

Three processes on localhost: the node (its console script, shipped params file), a
publisher process that sends, per tick, the four Float64 inputs of 4 wheels (reliable QoS,
the tick number encoded in ``fz`` so each wrench names its tick), and this process, which
receives the wrenches and reads the node's CPU time from /proc. For each rate it reports
lost wheel-ticks, p50/p99 latency from the last input of a tick to its wrench, and the
node's CPU use; the highest rate with no lost tick is marked.

It also reports how late the publisher itself was (a machine stall shows there first) and
the share of the latency after the node received the wheel's last input (the wrench stamp).
``--executor baseline`` measures ``bench/echo_node.py`` (a node that only republishes) in
the same harness: the floor of DDS, rclpy and this machine.

    .venv/bin/python bench/bench_node.py                       # both executors
    .venv/bin/python bench/bench_node.py --executor events --rates 500 1000 --duration 5
    .venv/bin/python bench/bench_node.py --executor baseline --rates 500 --repeat 3
    .venv/bin/python bench/bench_node.py --executor events --rates 500 --dynamics both

``--dynamics both`` runs the node with ``dynamics: steady`` and then with ``dynamics:
relaxation`` (the tyre relaxation lengths, issue 8) in the same run, rate by rate.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from node_harness import (  # noqa: E402
    FZ0,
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

INPUTS = ('speed', 'slip', 'alpha', 'fz')


def publisher_main(ns: str, rate: float, duration: float, out: str) -> None:
    """Publisher role: wait for the node, then send ticks at ``rate`` for ``duration``."""
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64
    rclpy.init()
    node = rclpy.create_node('bench_publisher')
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    pubs = [[node.create_publisher(Float64, f'{ns}/{w}/{n}', qos) for n in INPUTS]
            for w in WHEELS]
    deadline = time.monotonic() + 30
    while any(p.get_subscription_count() == 0 for row in pubs for p in row):
        if time.monotonic() > deadline:
            sys.exit('bench publisher: the node did not appear')
        time.sleep(0.05)
    time.sleep(1.0)
    msgs = [[Float64() for _ in INPUTS] for _ in WHEELS]
    period = 1.0 / rate
    n_ticks = int(rate * duration)
    sent = []
    late = []  # s from the planned send time to the end of the tick's publishing
    start = time.monotonic() + 0.05
    t_start = time.time_ns()
    for k in range(n_ticks):
        target = start + k * period
        delay = target - time.monotonic()
        if delay > 0:  # a plain sleep: a busy-wait would take CPU from the node, and
            time.sleep(delay)  # latency is measured from the real send time anyway
        values = (10.0 + 0.001 * (k % 1000), 0.02, 0.03, FZ0 + k)
        for w in range(len(WHEELS)):
            row, m = pubs[w], msgs[w]
            for i in range(len(INPUTS)):
                m[i].data = values[i]
                row[i].publish(m[i])
        sent.append(time.time_ns())  # after the last input of the tick (all wheels)
        late.append(time.monotonic() - target)
    t_end = time.time_ns()
    Path(out).write_text(json.dumps({'sent': sent, 'start': t_start, 'end': t_end,
                                       'late': late}))
    for row in pubs:  # the last ticks are delivered before this process goes away
        for p in row:
            p.wait_for_all_acked(Duration(seconds=1.0))
    time.sleep(0.3)
    node.destroy_node()
    rclpy.shutdown()


#: command prefix for the node process (``--pin``: taskset to CPU 1)
NODE_PREFIX: list[str] = []


def run_executor(executor: str, rates: list[float], duration: float,
                 patch_decimation: int | None = None,
                 dynamics: str | None = None) -> list[dict[str, float]]:
    ns = f'/bench_{executor}' + (f'_{dynamics}' if dynamics else '')
    label = executor + (f'/{dynamics}' if dynamics else '')
    env = ros_env()  # before rclpy.init below
    if executor == 'baseline':
        cmd = [sys.executable, str(REPO / 'bench' / 'echo_node.py'), '--ros-args']
    else:
        cmd = [str(Path(sys.prefix) / 'bin' / 'tyre_node'), '--executor', executor,
               '--ros-args', '--params-file', str(PARAMS)]
        if patch_decimation is not None:
            cmd += ['-p', f'patch_decimation:={patch_decimation}']
        if dynamics is not None:
            cmd += ['-p', f'dynamics:={dynamics}']
    node_proc = subprocess.Popen([*NODE_PREFIX, *cmd, '-r', f'__ns:={ns}'], env=env,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    rx = Receiver('bench_receiver', {w: f'{ns}/{w}/wrench' for w in WHEELS})
    received = rx.received
    rows = []
    try:
        rx.wait_for_node()
        for rate in rates:
            data, cpu_samples = rx.measure(__file__, ns, rate, duration, env, node_proc.pid)
            sent, t0, t1 = data['sent'], data['start'], data['end']
            lat = []
            after_stamp = []  # the wrench's stamp (node receive time of the completing
            got = 0           # input) to its receipt: the node's own share and the way back
            answered: dict[str, set[int]] = {}
            for w in WHEELS:
                seen = answered[w] = set()
                for k, t_rx, stamp in decode_wrenches(received[w]):
                    if 0 <= k < len(sent) and k not in seen:
                        seen.add(k)
                        lat.append((t_rx - sent[k]) * 1e-6)
                        after_stamp.append((t_rx - stamp) * 1e-6)
                got += len(seen)
            lost = len(sent) * len(WHEELS) - got
            first_lost = min((k for w in WHEELS for k in set(range(len(sent))) - answered[w]),
                             default=-1)
            cpu = cpu_share(cpu_samples, t0, t1)
            p50, p99 = percentiles(lat)
            s50, s99 = percentiles(after_stamp)
            achieved = len(sent) / ((t1 - t0) * 1e-9)
            # the publisher's own lateness shows when the whole machine stalled: a tick
            # published > 1 ms after its planned time was held up before the node saw it
            late_ms = [x * 1e3 for x in data['late']]
            stalls = sum(x > 1.0 for x in late_ms)
            rows.append({'rate': rate, 'achieved': achieved, 'ticks': len(sent),
                         'lost': lost, 'p50_ms': p50, 'p99_ms': p99, 'cpu': 100.0 * cpu,
                         'sender_late': stalls, 'sender_late_max_ms': max(late_ms),
                         'stamp_p50_ms': s50, 'stamp_p99_ms': s99})
            r = rows[-1]
            print(f'  {label:15s} {rate:7.0f} Hz (sent {achieved:7.1f}/s) ticks {len(sent):6d} '
                  f'lost {lost:6d}  p50 {p50:6.3f} ms  p99 {p99:7.3f} ms  node CPU '
                  f'{r["cpu"]:5.1f} %  (first lost tick {first_lost}; publisher > 1 ms late '
                  f'{stalls} ticks, at most {max(late_ms):.1f} ms; stamp to receipt p50 '
                  f'{s50:.3f} ms p99 {s99:.3f} ms)', flush=True)
    finally:
        rx.close()
        stop_node(node_proc)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--role', default='bench', choices=['bench', 'publish'])
    parser.add_argument('--executor',
                        choices=['events', 'single_threaded', 'both', 'baseline'],
                        default='both',
                        help='tyre_node executor; baseline: bench/echo_node.py instead of '
                             'tyre_node (the floor of this harness)')
    parser.add_argument('--repeat', type=int, default=1,
                        help='runs per executor; prints the median of each figure too')
    parser.add_argument('--rates', type=float, nargs='+',
                        default=[250.0, 500.0, 750.0, 1000.0, 1500.0])
    parser.add_argument('--duration', type=float, default=4.0, help='s per rate')
    parser.add_argument('--patch-decimation', type=int, default=None,
                        help='override patch_decimation (shipped file: 1)')
    parser.add_argument('--dynamics', choices=['steady', 'relaxation', 'both'], default=None,
                        help='tyre dynamics of the node (shipped file: steady); both: '
                             'steady, then relaxation, for each executor')
    parser.add_argument('--ns', default='')
    parser.add_argument('--rate', type=float, default=500.0)
    parser.add_argument('--out', default='')
    parser.add_argument('--pin', action='store_true',
                        help='pin the node to CPU 1 and the publisher and receiver to CPU 0 '
                             '(separates the node from the load generator)')
    args = parser.parse_args()
    if args.pin and hasattr(os, 'sched_setaffinity') and (os.cpu_count() or 1) >= 2:
        os.sched_setaffinity(0, {0})        # this process and the publisher it starts
        NODE_PREFIX[:] = ['taskset', '-c', '1']
    if args.role == 'publish':
        publisher_main(args.ns, args.rate, args.duration, args.out)
        return
    executors = ['events', 'single_threaded'] if args.executor == 'both' else [args.executor]
    print(f'tyre_node benchmark: 4 wheels x 4 Float64 inputs per tick, {args.duration:g} s per '
          f'rate, {os.cpu_count()} cores')
    dynamics_modes: list[str | None] = (
        ['steady', 'relaxation'] if args.dynamics == 'both' else [args.dynamics])
    configs = [(e, d) for e in executors for d in dynamics_modes]
    # repeats interleaved (steady, relaxation, steady, ...): a load that comes and goes on
    # the machine then hits both alike
    results: dict[tuple[str, str | None], list[list[dict[str, float]]]] = {
        c: [] for c in configs}
    for _ in range(args.repeat):
        for executor, dynamics in configs:
            results[(executor, dynamics)].append(run_executor(
                executor, args.rates, args.duration, args.patch_decimation,
                dynamics if executor != 'baseline' else None))
    for (executor, dynamics), runs in results.items():
        label = executor + (f'/{dynamics}' if dynamics else '')
        for rows in runs:
            clean = [r['rate'] for r in rows if r['lost'] == 0]
            best = max(clean) if clean else None
            print(f'  -> {label}: highest rate with no lost tick: '
                  f'{best if best is not None else "none"} Hz', flush=True)
        if args.repeat > 1:
            for i, rate in enumerate(args.rates):
                same = [rows[i] for rows in runs]
                med = {k: statistics.median(r[k] for r in same)
                       for k in ('lost', 'p50_ms', 'p99_ms', 'cpu', 'sender_late',
                                 'stamp_p50_ms', 'stamp_p99_ms')}
                spread = [r['p99_ms'] for r in same]
                print(f'  == {label} {rate:7.0f} Hz over {len(same)} runs: median lost '
                      f'{med["lost"]:g}, runs with loss {sum(r["lost"] > 0 for r in same)}, '
                      f'median p50 {med["p50_ms"]:.3f} ms, median p99 {med["p99_ms"]:.3f} ms '
                      f'(min {min(spread):.3f}, max {max(spread):.3f}), median CPU '
                      f'{med["cpu"]:.1f} %, median publisher-late ticks {med["sender_late"]:g}, '
                      f'stamp to receipt median p50 {med["stamp_p50_ms"]:.3f} ms p99 '
                      f'{med["stamp_p99_ms"]:.3f} ms',
                      flush=True)


if __name__ == '__main__':
    main()
