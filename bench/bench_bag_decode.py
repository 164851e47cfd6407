"""Write 1e5 Float64 messages, then time: write, our reader, fast-path extraction, mcap_ros2."""

from __future__ import annotations

import struct
import sys
import tempfile
import time
from pathlib import Path

from mcap_ros2.reader import read_ros2_messages

from tyre_ros.bag import BagWriter, FieldExtractor, open_bag

N = 100_000


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'bench'
        payloads = [b'\x00\x01\x00\x00' + struct.pack('<d', i * 0.5) for i in range(N)]
        t = time.perf_counter()
        with BagWriter(path, max_queue_bytes=1 << 30) as writer:
            writer.add_topic('/f', 'std_msgs/msg/Float64')
            for i, p in enumerate(payloads):
                writer.write('/f', p, 1_000 + i)
        print(f'write+close: {N / (time.perf_counter() - t):,.0f} msg/s, dropped {writer.dropped}')
        t = time.perf_counter()
        with open_bag(path) as bag:
            raw = [m.data for m in bag.messages()]
            schema = bag.topics['/f'].schema_text
        print(f'read (open_bag): {N / (time.perf_counter() - t):,.0f} msg/s')
        ex = FieldExtractor('std_msgs/msg/Float64', schema, 'data')
        t = time.perf_counter()
        values = ex.extract_many(raw)
        print(f'fast path extract_many: {N / (time.perf_counter() - t):,.0f} msg/s')
        t = time.perf_counter()
        for i, m in enumerate(raw):
            ex.extract(m, i)
        print(f'python walk extract: {N / (time.perf_counter() - t):,.0f} msg/s')
        t = time.perf_counter()
        decoded = [m.ros_msg.data for m in read_ros2_messages(str(path / 'bench_0.mcap'))]
        print(f'mcap_ros2 read+decode: {N / (time.perf_counter() - t):,.0f} msg/s')
        assert list(values) == decoded
    return 0


if __name__ == '__main__':
    sys.exit(main())
