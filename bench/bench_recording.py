"""Recording must not delay the control path: the time ``BagWriter.write`` takes in the
caller's thread (what the node pays per recorded message), on this disk and on a simulated
slow disk (every file write stalls), with the messages dropped when the queue is full.

    python bench/bench_recording.py [--messages 20000] [--stall-ms 200]
"""

from __future__ import annotations

import argparse
import struct
import tempfile
import time
from pathlib import Path

import numpy as np

from tyre_ros.bag import writer as writer_module
from tyre_ros.bag.writer import BagWriter


class SlowSink(writer_module._DirectSink):
    """A sink whose every write stalls, like a saturated or network disk."""

    stall = 0.2

    def write(self, data: bytes | bytearray | memoryview) -> int:
        time.sleep(self.stall)
        return super().write(data)


def run(directory: Path, messages: int, rate_hz: float, slow: bool,
        queue_bytes: int) -> tuple[np.ndarray, int, float]:
    original = writer_module._DirectSink
    if slow:
        writer_module._DirectSink = SlowSink  # type: ignore[misc]
    try:
        writer = BagWriter(directory, max_queue_bytes=queue_bytes, chunk_size=64 * 1024)
    finally:
        writer_module._DirectSink = original  # type: ignore[misc]
    writer.add_topic('/fl/wrench', 'geometry_msgs/msg/WrenchStamped')
    payload = b'\x00\x01\x00\x00' + struct.pack('<iI', 1, 2) + b'\x0b\x00\x00\x00fl_contact' \
        + b'\x00' * 5 + struct.pack('<6d', *range(6))
    period = 1.0 / rate_hz
    cost = np.empty(messages)
    start = time.perf_counter()
    for i in range(messages):
        target = start + i * period
        while time.perf_counter() < target:
            pass
        t0 = time.perf_counter_ns()
        writer.write('/fl/wrench', payload, 1_700_000_000_000_000_000 + i)
        cost[i] = (time.perf_counter_ns() - t0) / 1000.0
    t_close = time.perf_counter()
    writer.close()
    return cost, writer.dropped, time.perf_counter() - t_close


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--messages', type=int, default=20000)
    parser.add_argument('--rate', type=float, default=2000.0, help='messages per second')
    parser.add_argument('--stall-ms', type=float, default=200.0)
    args = parser.parse_args()
    SlowSink.stall = args.stall_ms / 1000.0
    print(f'{args.messages} WrenchStamped messages at {args.rate:.0f}/s '
          '(4 wheels x 500 Hz); cost of write() in the caller')
    print(f'{"disk":28s} {"p50 us":>7s} {"p99 us":>7s} {"max us":>7s} {"dropped":>8s} '
          f'{"close s":>8s}')
    with tempfile.TemporaryDirectory() as tmp:
        cases = (('this disk', False, 64 << 20),
                 (f'slow ({args.stall_ms:.0f} ms per write)', True, 64 << 20),
                 ('slow, 256 KiB queue', True, 256 << 10))
        for k, (label, slow, queue) in enumerate(cases):
            cost, dropped, close_s = run(Path(tmp) / f'b{k}', args.messages, args.rate, slow,
                                         queue)
            print(f'{label:28s} {np.percentile(cost, 50):7.1f} {np.percentile(cost, 99):7.1f} '
                  f'{cost.max():7.0f} {dropped:8d} {close_s:8.2f}')


if __name__ == '__main__':
    main()
