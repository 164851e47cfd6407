"""``<wheel>/patch`` encoding in bulk: ``fast_output.PatchBatchEncoder`` per patch, for arrays
of N patches (best of ``--repeat`` calls), beside the node's ``PatchEncoder`` one message at
a time (a sample of the same patches).

The patches are the brush model's (``PATCH_FIELDS``: 10 floats and ``regime``) on random
wheel states plus one wheel-state float, so 13 KeyValues a message, 11 of them floats (as the
replay writes them). ``--random-bits`` draws every float from random bit patterns instead
(17-digit values, huge and tiny exponents, NaN: the worst case for the formatting).

    python bench/bench_patch_encode.py [--sizes 16384 65536 250000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from common import random_states  # noqa: E402

from tyre_ros.core import BrushParams, evaluate_brush  # noqa: E402
from tyre_ros.core.brush import PATCH_FIELDS  # noqa: E402
from tyre_ros.node.messages import PatchEncoder  # noqa: E402
from tyre_ros.replay.fast_output import PatchBatchEncoder  # noqa: E402


def patch_columns(n: int, random_bits: bool, seed: int = 0) -> dict[str, np.ndarray]:
    """N patches: a wheel state, then the brush model's patch columns."""
    states = random_states(n, seed)
    result = evaluate_brush(BrushParams(), **states)
    columns: dict[str, np.ndarray] = {'vx': states['vx']}
    columns.update({k: np.ascontiguousarray(getattr(result, k)) for k in PATCH_FIELDS})
    if random_bits:
        rng = np.random.default_rng(seed + 1)
        for key, value in columns.items():
            if value.dtype.kind == 'f':
                columns[key] = rng.integers(0, 2 ** 64, n, dtype=np.uint64,
                                            endpoint=False).view(np.float64)
    return columns


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--sizes', type=int, nargs='+', default=[16384, 65536, 250000])
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--random-bits', action='store_true')
    args = parser.parse_args()
    name, hw, frame, model = 'tyre_node: fl patch', 'fl', 'fl_wheel', 'brush'
    batch = PatchBatchEncoder(name, hw, frame)
    packed = getattr(batch, 'encode_packed', None)
    print(f'floats: {"random bit patterns" if args.random_bits else "brush model"}; '
          f'best of {args.repeat} (us a patch)')
    for n in args.sizes:
        columns = patch_columns(n, args.random_bits)
        t_ns = 1_700_000_000_000_000_000 + np.arange(n, dtype=np.int64) * 2_000_000
        index = np.arange(n)
        n_floats = sum(1 for c in columns.values() if c.dtype.kind == 'f')
        line = f'N={n:7d} ({len(columns) + 1} values, {n_floats} floats)'
        if packed is not None:
            t = best(lambda t_ns=t_ns, c=columns, i=index: packed(t_ns, c, i, model),
                     args.repeat)
            line += f'  encode_packed {t / n * 1e6:6.3f}'
        t = best(lambda t_ns=t_ns, c=columns, i=index: batch.encode(t_ns, c, i, model),
                 args.repeat)
        line += f'  encode (list of bytes) {t / n * 1e6:6.3f}'
        node = PatchEncoder(name, hw, frame)
        m = min(n, 20000)
        t = best(lambda t_ns=t_ns, c=columns, e=node, m=m:
                 [e.encode(int(t_ns[i]), c, i, model) for i in range(m)], args.repeat)
        line += f'  node PatchEncoder {t / m * 1e6:6.2f}'
        print(line, flush=True)
        raw = batch.encode(t_ns[:2000], columns, index[:2000], model)
        assert raw == [node.encode(int(t_ns[i]), columns, i, model) for i in range(2000)]


if __name__ == '__main__':
    main()
