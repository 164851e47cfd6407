"""``publish_on: timer`` under an input flood: wrenches per second and the largest gap.

A real node (EventsExecutor, ``rate_hz`` 100) is flooded with the four inputs of four wheels
as fast as a second process can publish (``test/test_node_flood.py``'s flooder) for a few
seconds; its wrenches on ``fl`` are judged by their header stamps (the node's tick times).
Before ``TickSlots`` (the input path ticks when a period has passed) the timer waited behind
the flood's backlog: 16-100 wrenches/s, gaps up to 0.55 s.

    python bench/bench_timer_flood.py [--seconds 6] [--rate 100]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'test'))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--seconds', type=float, default=6.0)
    parser.add_argument('--rate', type=float, default=100.0)
    args = parser.parse_args()
    os.environ.setdefault('ROS_DOMAIN_ID', '77')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    from test_node_flood import FLOODER
    from test_node_support import WHEELS, NodeProcess, Tester, stamp_ns
    ns = '/bench_timer_flood'
    with tempfile.TemporaryDirectory() as tmp:
        proc = NodeProcess(Path(tmp), ns, extra=('-p', 'publish_on:=timer',
                                                 '-p', f'rate_hz:={args.rate}'))
        t = Tester()
        try:
            t.listen(ns, ['fl'])
            t.wait_discovery()
            flooder = subprocess.Popen(
                [sys.executable, '-c', FLOODER, ns, str(args.seconds), ','.join(WHEELS)],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                env=os.environ.copy())
            assert t.spin_until(lambda: flooder.poll() is not None, args.seconds + 60.0)
            out, _ = flooder.communicate(timeout=10)
            t.spin_until(lambda: False, 1.0)
        finally:
            t.close()
            proc.stop()
    lines = dict(line.split(' ', 1) for line in out.splitlines() if ' ' in line)
    start = int(lines['start'])
    end_ns, sent = (int(x) for x in lines['end'].split())
    stamps = sorted(s for s in (stamp_ns(w) for w in t.wrenches['fl']) if start <= s <= end_ns)
    span = (end_ns - start) / 1e9
    gaps = [(b - a) / 1e9 for a, b in zip(stamps, stamps[1:], strict=False)]
    print(f'flood: {sent:,} input messages in {span:.1f} s ({sent / span:,.0f}/s)')
    print(f'timer {args.rate:g} Hz under the flood: {len(stamps) / span:.1f} wrenches/s on fl, '
          f'largest gap {max(gaps, default=float("nan")):.3f} s')


if __name__ == '__main__':
    main()
