"""Helpers shared by the benchmarks: timing, random wheel states, replay recordings, peak
memory."""

from __future__ import annotations

import resource
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

#: the replay benchmarks' recordings: 4 wheels x 4 Float64 inputs a tick
WHEELS = ('fl', 'fr', 'rl', 'rr')
INPUTS = ('speed', 'slip', 'alpha', 'fz')
_RANGES = {'speed': (5, 30), 'slip': (-0.3, 0.2), 'alpha': (-0.1, 0.1), 'fz': (2000, 6000)}


def float64_recording(path: Path, samples: int, own_inputs: bool = False) -> float:
    """A bag of ``samples`` wheel samples: ``/veh/<wheel>/<input>`` Float64 messages, 4
    wheels x 4 inputs a tick at 500 Hz, written in bulk (``write_many``); ``own_inputs``:
    each wheel its own random values (else every wheel the same). Seconds taken."""
    from tyre_ros.bag import BagWriter
    ticks = samples // len(WHEELS)
    rng = np.random.default_rng(0)
    topics = [f'/veh/{w}/{n}' for w in WHEELS for n in INPUTS]
    if own_inputs:
        values = {t: rng.uniform(*_RANGES[t.rsplit('/', 1)[1]], ticks) for t in topics}
    else:
        shared = {n: rng.uniform(*_RANGES[n], ticks) for n in INPUTS}
        values = {t: shared[t.rsplit('/', 1)[1]] for t in topics}
    t0 = time.perf_counter()
    with BagWriter(path) as writer:
        for topic in topics:
            writer.add_topic(topic, 'std_msgs/msg/Float64')
        block = 65536
        for lo in range(0, ticks, block):
            hi = min(ticks, lo + block)
            n = hi - lo
            cdr = np.zeros((n, len(topics), 12), dtype=np.uint8)
            cdr[:, :, 1] = 1                                   # CDR little endian
            for k, topic in enumerate(topics):
                cdr[:, k, 4:] = np.ascontiguousarray(values[topic][lo:hi]).view(np.uint8) \
                    .reshape(n, 8)
            raw = cdr.tobytes()
            datas = [raw[i:i + 12] for i in range(0, len(raw), 12)]
            t = (1_700_000_000_000_000_000 + np.arange(lo, hi, dtype=np.int64)[:, None]
                 * 2_000_000 + np.arange(len(topics))[None, :]).reshape(-1)
            writer.write_many(topics, np.tile(np.arange(len(topics)), n), datas, t)
    return time.perf_counter() - t0


def vm_hwm_mib() -> float:
    """This process's peak RSS [MiB] from /proc (VmHWM: its own memory image), or -1."""
    try:
        for line in Path('/proc/self/status').read_text().splitlines():
            if line.startswith('VmHWM:'):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return -1.0


def peak_rss_mib() -> float:
    """VmHWM, else ``ru_maxrss`` (which keeps a pre-exec image's peak: a spawned child's
    would be its parent's) [MiB]."""
    hwm = vm_hwm_mib()
    return hwm if hwm >= 0 else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def random_states(n: int, seed: int = 0, slip_range: float = 1.0) -> dict[str, np.ndarray]:
    """Random valid wheel states: speed, slip, slip angle and load (SI, MODEL.md §1)."""
    rng = np.random.default_rng(seed)
    return {'vx': rng.uniform(1.0, 40.0, n), 'slip': rng.uniform(-slip_range, slip_range, n),
            'alpha': rng.uniform(-0.3, 0.3, n), 'fz': rng.uniform(500.0, 8000.0, n)}


def best_of(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """(best, median) wall time in seconds over ``repeat`` calls."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times)


def per_call_us(fn: Callable[[], object], calls: int = 20000, rounds: int = 5) -> float:
    """Median over ``rounds`` of the mean time of one call, in microseconds."""
    results = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        results.append((time.perf_counter() - t0) / calls * 1e6)
    return statistics.median(results)
