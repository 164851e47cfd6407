"""/diagnostics under an input flood: still about 1 Hz, and rates that are true.

A separate process publishes the four inputs of four wheels as fast as it can for a few
seconds into a real node (EventsExecutor, ``publish_on: any_input`` so that every input received
is one computation). The node's reports are judged by their header stamps (when the node
published them, so a busy tester cannot distort the gaps), by the flooder's own count of
what it sent, and by the node's cumulative ``computations`` counter.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import pytest
from test_node_support import WHEELS, NodeProcess, Tester, kv, stamp_ns

NS = '/test_flood'
FLOOD_S = 6.0

FLOODER = textwrap.dedent('''
    import sys, time
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64
    ns, duration, wheels = sys.argv[1], float(sys.argv[2]), sys.argv[3].split(',')
    rclpy.init()
    node = rclpy.create_node('flooder')
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    values = {'speed': 10.0, 'slip': -0.05, 'alpha': 0.02, 'fz': 3000.0}
    pubs = [(node.create_publisher(Float64, f'{ns}/{w}/{n}', qos),
             serialize_message(Float64(data=v))) for w in wheels for n, v in values.items()]
    deadline = time.monotonic() + 30.0
    while any(p.get_subscription_count() == 0 for p, _ in pubs):
        assert time.monotonic() < deadline, 'tyre_node not discovered'
        time.sleep(0.05)
    time.sleep(0.5)
    print('start', time.time_ns(), flush=True)
    sent = 0
    t0 = time.monotonic()
    while time.monotonic() - t0 < duration:
        for p, raw in pubs:
            p.publish(raw)
        sent += len(pubs)
    print('end', time.time_ns(), sent, flush=True)
    node.destroy_node()
    rclpy.shutdown()
''')


@pytest.fixture
def tester() -> Iterator[Tester]:
    t = Tester()
    yield t
    t.close()


def rate_sum(status: object) -> float:
    values = kv(status)
    return sum(float(values[f'rate {n} [Hz]']) for n in ('speed', 'slip', 'alpha', 'fz'))


def test_diagnostics_keep_their_rate_and_true_rates_under_a_flood(tmp_path: Path,
                                                                  tester: Tester) -> None:
    proc = NodeProcess(tmp_path, NS, extra=('-p', 'publish_on:=any_input'))
    flooder = None
    try:
        t = tester
        t.listen(NS, [], diagnostics=True)
        assert t.spin_until(lambda: len(t.diagnostics) >= 2, 30.0), 'no /diagnostics'
        flooder = subprocess.Popen(
            [sys.executable, '-c', FLOODER, NS, str(FLOOD_S), ','.join(WHEELS)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ.copy())
        assert t.spin_until(lambda: flooder.poll() is not None, FLOOD_S + 60.0)
        out, err = flooder.communicate(timeout=10)
        assert flooder.returncode == 0, err
        t.spin_for(3.0)  # the reports of the end of the flood
    finally:
        if flooder is not None and flooder.poll() is None:
            flooder.kill()
        rc = proc.stop()
    assert rc == 0 and 'Traceback' not in proc.stderr(), proc.stderr()
    lines = dict((ln.split()[0], ln.split()[1:]) for ln in out.splitlines() if ln.strip())
    t_start, t_end, sent = int(lines['start'][0]), int(lines['end'][0]), int(lines['end'][1])
    sent_rate = sent / ((t_end - t_start) / 1e9)

    reports = [(stamp_ns(arr), s) for arr in t.diagnostics for s in arr.status
               if s.name == f'{NS}/tyre_node: fl']
    stamps = [ts for ts, _ in reports]
    assert stamps == sorted(stamps)
    # 1 Hz kept: no gap over 2.5 s from just before the flood to after it
    window = [ts for ts in stamps if t_start - 2e9 <= ts <= t_end + 2e9]
    gaps = [(b - a) / 1e9 for a, b in zip(window, window[1:], strict=False)]
    assert len(window) >= FLOOD_S - 1 and max(gaps) < 2.5, gaps
    # true rates: no report claims more than was sent, and each report's rates times its
    # real period give the inputs the node counted in that period (computations)
    during = [(ts, s) for ts, s in reports if t_start + 1.5e9 <= ts <= t_end]
    assert during, 'no report during the flood'
    assert max(rate_sum(s) for _, s in during) <= 1.5 * sent_rate, (
        [rate_sum(s) for _, s in during], sent_rate)
    for (t0, s0), (t1, s1) in zip(reports, reports[1:], strict=False):
        if not t_start <= t0 <= t_end:
            continue
        # every input received is one computation, or withheld (another input stale)
        counted = sum(int(kv(s1)[k]) - int(kv(s0)[k])
                      for k in ('computations', 'withheld (stale inputs)'))
        claimed = rate_sum(s1) * (t1 - t0) / 1e9
        assert abs(claimed - counted) <= 0.2 * counted + 50, (claimed, counted)
    assert sum(int(kv(s)['computations']) > 0 for _, s in during) > 0
