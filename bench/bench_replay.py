"""Replay throughput: wheel samples per second through ``tyre-ros replay``'s engine for a
recording of 1e6 wheel samples (4 wheels x 250k ticks, 4e6 Float64 input messages), beside
decoding the same bag message by message with mcap-ros2-support. ``--dynamics`` also
replays it with ``dynamics: relaxation`` (``tyre-ros replay --dynamics relaxation``: one
``step_transient`` call per node computation, in order, as the node made them).

    python bench/bench_replay.py [--samples 1000000] [--dynamics]
"""

from __future__ import annotations

import argparse
import itertools
import struct
import tempfile
import time
from pathlib import Path

import numpy as np

from tyre_ros.bag import BagWriter, open_bag
from tyre_ros.replay.engine import run_replay
from tyre_ros.replay.inputs import resolve
from tyre_ros.replay.output import write_bag

WHEELS = ('fl', 'fr', 'rl', 'rr')
INPUTS = ('speed', 'slip', 'alpha', 'fz')


def make_recording(path: Path, samples: int) -> float:
    ticks = samples // len(WHEELS)
    rng = np.random.default_rng(0)
    values = {'speed': rng.uniform(5, 30, ticks), 'slip': rng.uniform(-0.3, 0.2, ticks),
              'alpha': rng.uniform(-0.1, 0.1, ticks), 'fz': rng.uniform(2000, 6000, ticks)}
    t0 = time.perf_counter()
    with BagWriter(path, max_queue_bytes=1 << 30) as writer:
        for w, n in itertools.product(WHEELS, INPUTS):
            writer.add_topic(f'/veh/{w}/{n}', 'std_msgs/msg/Float64')
        header = b'\x00\x01\x00\x00'
        for i in range(ticks):
            t = 1_700_000_000_000_000_000 + i * 2_000_000
            k = 0
            for w in WHEELS:
                for n in INPUTS:
                    writer.write(f'/veh/{w}/{n}', header + struct.pack('<d', values[n][i]),
                                 t + k)
                    k += 1
    assert writer.dropped == 0
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--samples', type=int, default=1_000_000)
    parser.add_argument('--decode-sample', type=int, default=200_000,
                        help='messages decoded with mcap-ros2-support (rate extrapolated)')
    parser.add_argument('--dynamics', action='store_true',
                        help='also replay with dynamics: relaxation')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        rec = Path(tmp) / 'rec'
        write_s = make_recording(rec, args.samples)
        print(f'recording: {args.samples} wheel samples = {args.samples * 4} messages, '
              f'written in {write_s:.1f} s')
        runs = [(True, 'steady'), (False, 'steady')]
        if args.dynamics:
            runs.append((True, 'relaxation'))
        for exact, dynamics in runs:
            t0 = time.perf_counter()
            with open_bag(rec) as bag:
                replay = run_replay(bag, resolve(bag), exact=exact,
                                    overrides={'dynamics': dynamics})
            t1 = time.perf_counter()
            write_bag(replay, Path(tmp) / f'out{int(exact)}{dynamics}')
            t2 = time.perf_counter()
            label = ('--dynamics relaxation' if dynamics == 'relaxation' else
                     'exact (scalar path)' if exact else '--fast (numpy path)')
            print(f'replay {label:22s}: {replay.samples / (t1 - t0):10,.0f} samples/s '
                  f'aligned+evaluated ({t1 - t0:.1f} s); with output bag '
                  f'{replay.samples / (t2 - t0):10,.0f} samples/s ({t2 - t0:.1f} s)')
        from mcap_ros2.reader import read_ros2_messages
        mcap = next(rec.glob('*.mcap'))
        t0 = time.perf_counter()
        n = 0
        for msg in read_ros2_messages(str(mcap)):
            _ = msg.ros_msg.data
            n += 1
            if n >= args.decode_sample:
                break
        dt = time.perf_counter() - t0
        print(f'mcap-ros2-support decode    : {n / dt:10,.0f} messages/s = '
              f'{n / dt / 4:10,.0f} wheel samples/s (4 messages each; first {n} messages)')


if __name__ == '__main__':
    main()
