"""Output throughput: wrenches/s written to a bag by ``stream_output.WindowWriter`` (windows of
``--window`` wheel samples) and by ``fast_output.write_bag`` (the whole replay), best of 3.

The replay: a recording as ``bench_replay.make_recording``'s (4 wheels, 4 Float64 inputs a
tick at 500 Hz, each wheel at its own stamps) but with each wheel's own random inputs (there
all wheels get the same values, so their wrenches repeat and compress 2.5x better than real
ones), replayed once with the numpy path (``exact=False``: the output does not depend on
it). Windows are cut beforehand, each wheel's model result as arrays (what a windowed
engine's model call returns). Figures: the caller's wall time (``write`` calls; the writer
thread compresses and writes meanwhile), the whole write including ``close``, the caller
thread's CPU time, the process CPU time (both threads) and the file size.

    python bench/bench_write.py [--samples 1000000] [--window 65536] [--sweep] [--patches]

``--sweep`` compares zstd levels and chunk sizes for WindowWriter; ``--patches`` also writes
every patch (both writers).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from common import float64_recording  # noqa: E402

from tyre_ros.bag import open_bag  # noqa: E402
from tyre_ros.replay import fast_output  # noqa: E402
from tyre_ros.replay.engine import run_replay  # noqa: E402
from tyre_ros.replay.inputs import resolve  # noqa: E402
from tyre_ros.replay.stream_output import CHUNK_SIZE, ZSTD_LEVEL, WindowWriter  # noqa: E402


def make_recording(path: Path, samples: int) -> None:
    """``bench_replay.make_recording`` with each wheel's own random inputs."""
    float64_recording(path, samples, own_inputs=True)


class _Rows:
    """Rows of a model result, as arrays."""

    def __init__(self, result: Any, sel: slice) -> None:
        for name in ('status', 'fx', 'fy', 'mz', 'mx', 'my'):
            setattr(self, name, np.ascontiguousarray(np.asarray(getattr(result, name))[sel]))
        self._patch = {k: np.ascontiguousarray(np.asarray(v)[sel])
                       for k, v in result.patch_columns().items()}

    def patch_columns(self) -> dict[str, Any]:
        return self._patch


def windows(replay: Any, window: int) -> list[dict[str, tuple[Any, ...]]]:
    """Windows of ``window`` wheel samples (the same number per wheel)."""
    per_wheel = max(1, window // len(replay.wheels))
    n = max(d.t_ns.size for d in replay.wheels.values())
    out = []
    for lo in range(0, n, per_wheel):
        sel = slice(lo, lo + per_wheel)
        out.append({w: (d.t_ns[sel].copy(), _Rows(d.results[0][1], sel),
                        d.inputs['fz'][sel].copy(), None) for w, d in replay.wheels.items()})
    return out


def bag_size(path: Path) -> int:
    return sum(f.stat().st_size for f in path.glob('*.mcap'))


def run_window_writer(replay: Any, wins: list[Any], out: Path, patches: int | None,
                      **kwargs: Any) -> tuple[float, float, float, float, int, int]:
    segment = replay.segments[0]
    c0, p0 = time.thread_time(), time.process_time()
    t0 = time.perf_counter()
    writer = WindowWriter(out, replay.layout.namespace, list(replay.wheels), segment.values,
                          segment.model.kind, patches=patches, **kwargs)
    for window in wins:
        writer.write(window)
    t1 = time.perf_counter()
    c1 = time.thread_time()
    counts = writer.close()
    t2 = time.perf_counter()
    return (t1 - t0, t2 - t0, c1 - c0, time.process_time() - p0, sum(counts.values()),
            bag_size(out))


def run_write_bag(replay: Any, out: Path, patches: int | None
                  ) -> tuple[float, float, float, float, int, int]:
    p0 = time.process_time()
    t0 = time.perf_counter()
    counts = fast_output.write_bag(replay, out, patches=patches)
    t = time.perf_counter() - t0
    return t, t, t, time.process_time() - p0, sum(counts.values()), bag_size(out)


def best_of(runs: int, tmp: Path, func: Any, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
    results = []
    for _ in range(runs):
        out = tmp / f'out_{time.perf_counter_ns()}'
        results.append(func(*args, out, **kwargs))
    return min(results, key=lambda r: r[1])


def report(label: str, wrenches: int, r: tuple[float, ...]) -> None:
    caller, total, caller_cpu, cpu, messages, size = r
    print(f'  {label:44s} {wrenches / total / 1e6:5.2f} M wrenches/s  total {total:.3f} s, '
          f'caller {caller:.3f} s (cpu {caller_cpu:.3f}), process cpu {cpu:.3f} s, '
          f'{messages:,} messages, {size / 2**20:.1f} MiB')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--samples', type=int, default=1_000_000)
    parser.add_argument('--window', type=int, default=1 << 16,
                        help='wheel samples per window (all wheels)')
    parser.add_argument('--runs', type=int, default=3)
    parser.add_argument('--sweep', action='store_true', help='zstd levels x chunk sizes')
    parser.add_argument('--patches', action='store_true', help='also with every patch')
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        make_recording(tmp / 'rec', args.samples)
        with open_bag(tmp / 'rec') as bag:
            replay = run_replay(bag, resolve(bag), exact=False)
        wins = windows(replay, args.window)
        n = sum(d.wrenches()[0].size for d in replay.wheels.values())
        print(f'{replay.samples:,} wheel samples ({n:,} valid), {len(wins)} windows of '
              f'{args.window:,}; best of {args.runs} (by total)')
        report(f'WindowWriter (zstd {ZSTD_LEVEL}, {CHUNK_SIZE >> 10} KiB chunks)', n,
               best_of(args.runs, tmp, run_window_writer, replay, wins, patches=0))
        report('fast_output.write_bag (zstd 3, 768 KiB chunks)', n,
               best_of(args.runs, tmp, run_write_bag, replay, patches=0))
        if args.sweep:
            for level in (-3, -1, 1, 3):
                for chunk in (768 << 10, 4 << 20, 16 << 20):
                    for threads in (0, 2):
                        report(f'WindowWriter zstd {level}, {chunk >> 10} KiB, {threads} thr',
                               n, best_of(args.runs, tmp, run_window_writer, replay, wins,
                                          patches=0, compression_level=level,
                                          chunk_size=chunk, compression_threads=threads))
            report('WindowWriter, no compression', n,
                   best_of(args.runs, tmp, run_window_writer, replay, wins, patches=0,
                           compression='none'))
        if args.patches:
            report('WindowWriter, every patch', n,
                   best_of(1, tmp, run_window_writer, replay, wins, patches=None))
            report('fast_output.write_bag, every patch', n,
                   best_of(1, tmp, run_write_bag, replay, patches=None))


if __name__ == '__main__':
    main()
