"""``core.sync_columns.align`` throughput: input events aligned into wheel samples per second.

The stream is a recorder's: 4 wheels x 4 inputs (speed, slip, alpha, fz; no camber) x N
ticks, one event per input per tick, 0.5 s timeouts, in wheel-major order (every input of
one wheel, then the next wheel) or interleaved (one input of every wheel, then the next
input). Aligned once in one call (``align``) and in windows of 2^18 events threading the
state (``align_window``, the streaming replay's window size); ``--messy`` adds a stream with
drops, repeats and a gap (the slow path of the ``all_inputs`` chain) for comparison.
Figures: best of ``--repeat`` runs, wall and CPU seconds (this machine's two cores are
shared: wall times vary with the load, CPU less).

    python bench/bench_align.py [--ticks 250000] [--repeat 3] [--policy all_inputs] [--messy]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from tyre_ros.core import sync_columns
from tyre_ros.core.sync_columns import align, timeouts_ns

WHEELS = 4
INPUTS = 4
WINDOW = 1 << 18


def recorder_stream(ticks: int, order: str, seed: int = 0
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(wheel, name, value, t_ns) of ``ticks`` ticks at 500 Hz, every input of every wheel
    once a tick, ``order`` 'wheel-major' or 'interleaved'; stamps: the tick time plus a few
    microseconds per message."""
    rng = np.random.default_rng(seed)
    w, n = np.meshgrid(np.arange(WHEELS), np.arange(INPUTS), indexing='ij')
    if order == 'interleaved':
        w, n = w.T, n.T
    per_tick = WHEELS * INPUTS
    wheel = np.tile(w.ravel(), ticks)
    name = np.tile(n.ravel(), ticks)
    t = (np.repeat(np.arange(ticks, dtype=np.int64) * 2_000_000, per_tick)
         + np.tile(np.arange(per_tick, dtype=np.int64) * 3_000, ticks))
    value = rng.uniform(-1.0, 1.0, ticks * per_tick)
    return wheel, name, value, t


def messy_stream(ticks: int, seed: int = 1
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The recorder's stream with 1/6 of the messages dropped, 1/6 repeated, and a 2 s gap
    at mid-stream (stale inputs)."""
    rng = np.random.default_rng(seed)
    wheel, name, value, t = recorder_stream(ticks, 'wheel-major', seed)
    copies = rng.choice([0, 1, 1, 1, 1, 2], size=wheel.size)
    t = t + np.where(np.arange(t.size) >= t.size // 2, 2_000_000_000, 0)
    return (np.repeat(wheel, copies), np.repeat(name, copies), np.repeat(value, copies),
            np.repeat(t, copies))


Stream = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def ticks_of(stream: Stream) -> tuple[np.ndarray, np.ndarray]:
    """Timer ticks (after, t_ns): one after each recorder tick, 1 ms after its last event."""
    per_tick = WHEELS * INPUTS
    after = np.arange(per_tick, stream[0].size + 1, per_tick, dtype=np.int64)
    return after, stream[3][after - 1] + 1_000_000


def one_call(policy: str, stream: Stream, timeouts: np.ndarray) -> int:
    after, tick_t = ticks_of(stream) if policy == 'timer' else (np.zeros(0), np.zeros(0))
    return int(align(policy, WHEELS, *stream, timeouts, tick_after=after,
                     tick_t_ns=tick_t).position.size)


def windowed(policy: str, stream: Stream, timeouts: np.ndarray) -> int:
    """Samples of the stream fed in windows of ``WINDOW`` events (``align_window``)."""
    wheel, name, value, t = stream
    after, tick_t = ticks_of(stream) if policy == 'timer' else (np.zeros(0), np.zeros(0))
    state = sync_columns.AlignState.initial(WHEELS)
    count = 0
    for lo in range(0, wheel.size, WINDOW):
        hi = min(wheel.size, lo + WINDOW)
        mine = slice(int(np.searchsorted(after, lo, side='right')),
                     int(np.searchsorted(after, hi, side='right')))
        got, state = sync_columns.align_window(
            policy, WHEELS, wheel[lo:hi], name[lo:hi], value[lo:hi], t[lo:hi], timeouts,
            state, tick_after=after[mine] - lo, tick_t_ns=tick_t[mine], base=lo,
            tick_base=mine.start)
        count += int(got.position.size)
    return count


def best(fn: Callable[[str, Stream, np.ndarray], int], args: tuple[str, Stream, np.ndarray],
         repeat: int) -> tuple[float, float, int]:
    """(best wall s, best CPU s, samples) over ``repeat`` calls of ``fn(*args)``."""
    wall, cpu = [], []
    out = 0
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn(*args)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return min(wall), min(cpu), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--ticks', type=int, default=250_000)
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--policy', default='all_inputs')
    parser.add_argument('--messy', action='store_true')
    args = parser.parse_args()
    timeouts = timeouts_ns(0.5)
    streams = [(order, recorder_stream(args.ticks, order))
               for order in ('wheel-major', 'interleaved')]
    if args.messy:
        streams.append(('messy', messy_stream(args.ticks)))
    print(f'align {args.policy}: {WHEELS} wheels x {INPUTS} inputs, best of {args.repeat}')
    print(f'{"stream":<12} {"mode":<16} {"events":>9} {"samples":>9} {"s":>7} '
          f'{"cpu s":>7} {"events/s":>10} {"samples/s":>10}')
    for label, stream in streams:
        runs: list[tuple[str, Callable[[str, Stream, np.ndarray], int]]] = [
            ('one call', one_call), (f'windows of 2^{WINDOW.bit_length() - 1}', windowed)]
        for mode, run in runs:
            seconds, cpu, samples = best(run, (args.policy, stream, timeouts), args.repeat)
            n = stream[0].size
            print(f'{label:<12} {mode:<16} {n:>9} {samples:>9} {seconds:>7.3f} '
                  f'{cpu:>7.3f} {n / seconds:>10.3g} {samples / seconds:>10.3g}')


if __name__ == '__main__':
    main()
