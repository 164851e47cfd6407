"""Replay throughput: wheel samples per second through ``tyre-ros replay``'s streaming path
(``replay.stream``: bag -> bag, window by window) for recordings of N wheel samples (4
wheels x N/4 ticks, 4 N Float64 input messages), beside decoding the same bag message by
message with mcap-ros2-support (the reference ratio). Each run is a fresh (spawned)
process, so its peak RSS is its own and its heap is not the benchmark's (a forked child
inherited the recording's pages: copy-on-write faults cost it ~0.6 s a 1e6 run); the time is
from opening the bag to the closed output bag (imports excluded).

Runs: exact (the node's scalar path) without patches (``--patches none``: bag -> bag of
wrenches), exact with every patch, ``--fast`` (numpy path) with every patch; ``--dynamics``
adds ``dynamics: relaxation`` (sequential in time, the state carried across windows),
without and with patches; ``--whole`` the whole-bag path (``engine.run_replay`` +
``fast_output.write_bag``: live changes, timer, ``--csv``) for comparison; ``--whole
--dynamics`` also the whole-bag path with ``dynamics: relaxation`` (``publish_on: timer``
and ``all_inputs``; ``engine.run_replay`` alone), its runs of calls as series against the
call-by-call path (``_evaluate_dynamics(series=False)``), interleaved in one process, best
of ``--repeat``.

    python bench/bench_replay.py [--samples 1000000 [10000000 ...]] [--dynamics] [--whole]
"""

from __future__ import annotations

import argparse
import functools
import multiprocessing
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, os.path.dirname(__file__))
from common import float64_recording, peak_rss_mib  # noqa: E402

from tyre_ros.bag import open_bag  # noqa: E402
from tyre_ros.replay.engine import run_replay  # noqa: E402
from tyre_ros.replay.fast_output import write_bag  # noqa: E402
from tyre_ros.replay.inputs import resolve  # noqa: E402
from tyre_ros.replay.stream import stream_replay  # noqa: E402



def make_recording(path: Path, samples: int) -> float:
    """4 wheels x 4 Float64 inputs a tick at 500 Hz (every wheel the same values)."""
    return float64_recording(path, samples)


def _run(rec: str, out: str, exact: bool, dynamics: str, patches: int | None,
         path: str, queue: Any) -> None:
    t0 = time.perf_counter()
    with open_bag(rec) as bag:
        layout = resolve(bag)
        if path == 'stream':
            report = stream_replay(bag, layout, out, exact=exact, patches=patches,
                                   overrides={'dynamics': dynamics})
            assert report is not None, 'the run did not stream'
            samples, written = report.samples, sum(report.counts.values())
            t1 = t2 = time.perf_counter()
        else:
            replay = run_replay(bag, layout, exact=exact, overrides={'dynamics': dynamics})
            t1 = time.perf_counter()
            counts = write_bag(replay, out, patches=patches)
            t2 = time.perf_counter()
            samples, written = replay.samples, sum(counts.values())
    rss = peak_rss_mib()
    queue.put((samples, t1 - t0, t2 - t0, rss, written))


def run_in_child(*args: Any) -> tuple[int, float, float, float, int]:
    context = multiprocessing.get_context('spawn')
    queue = context.Queue()
    proc = context.Process(target=_run, args=(*args, queue))
    proc.start()
    result = queue.get()
    proc.join()
    return result  # type: ignore[no-any-return]


def _run_whole_dynamics(rec: str, repeat: int, queue: Any) -> None:
    """``engine.run_replay`` with ``dynamics: relaxation`` (timer, all_inputs), series runs
    and call by call, interleaved: per case and path (samples, best s, best s in
    ``_evaluate_dynamics``)."""
    from tyre_ros.replay import engine
    original = engine._evaluate_dynamics
    spent = [0.0]

    def timed(*args: Any, **kwargs: Any) -> None:
        t0 = time.perf_counter()
        original(*args, **kwargs)
        spent[0] += time.perf_counter() - t0

    cases = {'timer': {'dynamics': 'relaxation', 'publish_on': 'timer'},
             'all_inputs': {'dynamics': 'relaxation'}}
    best: dict[tuple[str, bool], tuple[int, float, float]] = {}
    for _ in range(repeat):
        for case, overrides in cases.items():
            for series in (False, True):
                engine._evaluate_dynamics = functools.partial(timed, series=series)
                spent[0] = 0.0
                t0 = time.perf_counter()
                with open_bag(rec) as bag:
                    replay = run_replay(bag, resolve(bag), overrides=overrides)
                took = time.perf_counter() - t0
                old = best.get((case, series))
                if old is None or took < old[1]:
                    best[(case, series)] = (replay.samples, took, spent[0])
    engine._evaluate_dynamics = original
    queue.put(best)


def whole_dynamics(rec: str, repeat: int) -> None:
    context = multiprocessing.get_context('spawn')
    queue = context.Queue()
    proc = context.Process(target=_run_whole_dynamics, args=(rec, repeat, queue))
    proc.start()
    best = queue.get()
    proc.join()
    for case in ('timer', 'all_inputs'):
        for series, label in ((False, 'call by call'), (True, 'series runs')):
            n, took, dyn = best[(case, series)]
            print(f'  whole-bag path, relaxation, {case:10s} {label:12s}: {n / took:10,.0f} '
                  f'samples/s run_replay ({took:.2f} s, {n:,} samples), dynamics '
                  f'{n / dyn:10,.0f} samples/s ({dyn:.2f} s); best of {repeat}')


def decode_rate(rec: Path, limit: int) -> float:
    from mcap_ros2.reader import read_ros2_messages
    mcap = next(rec.glob('*.mcap'))
    t0 = time.perf_counter()
    n = 0
    for msg in read_ros2_messages(str(mcap)):
        _ = msg.ros_msg.data
        n += 1
        if n >= limit:
            break
    return n / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--samples', type=int, nargs='+', default=[1_000_000])
    parser.add_argument('--decode-sample', type=int, default=200_000,
                        help='messages decoded with mcap-ros2-support (rate extrapolated)')
    parser.add_argument('--dynamics', action='store_true',
                        help='also replay with dynamics: relaxation')
    parser.add_argument('--whole', action='store_true',
                        help='also the whole-bag path (engine.run_replay + write_bag)')
    parser.add_argument('--only', choices=('wrenches', 'patches', 'fast', 'dynamics',
                                           'dynamics-patches', 'whole', 'whole-dynamics'),
                        help='only this run (the longer recordings)')
    parser.add_argument('--repeat', type=int, default=3,
                        help='whole-dynamics: rounds (best of)')
    args = parser.parse_args()
    for samples in args.samples:
        with tempfile.TemporaryDirectory() as tmp:
            rec = Path(tmp) / 'rec'
            write_s = make_recording(rec, samples)
            print(f'recording: {samples:,} wheel samples = {samples * 4:,} messages, '
                  f'written in {write_s:.1f} s')
            runs = [('wrenches', 'exact, --patches none', True, 'steady', 0, 'stream'),
                    ('patches', 'exact, every patch', True, 'steady', None, 'stream'),
                    ('fast', '--fast, every patch', False, 'steady', None, 'stream')]
            if args.dynamics:
                runs.append(('dynamics', 'relaxation, --patches none', True, 'relaxation', 0,
                             'stream'))
                runs.append(('dynamics-patches', 'relaxation, every patch', True,
                             'relaxation', None, 'stream'))
            if args.whole:
                runs.append(('whole', 'whole-bag path, no patches', True, 'steady', 0,
                             'whole'))
            for key, label, exact, dynamics, patches, path in runs:
                if args.only and key != args.only:
                    continue
                n, t_eval, t_all, rss, written = run_in_child(
                    str(rec), str(Path(tmp) / f'out_{key}'), exact, dynamics, patches, path)
                if path == 'stream':
                    print(f'  stream {label:26s}: bag->bag {n / t_all:10,.0f} samples/s '
                          f'({t_all:.2f} s, {written:,} messages); peak RSS {rss:,.0f} MiB')
                else:
                    print(f'  {label:33s}: {n / t_eval:10,.0f} samples/s read+aligned+'
                          f'evaluated ({t_eval:.1f} s); bag->bag {n / t_all:10,.0f} '
                          f'samples/s ({t_all:.1f} s); peak RSS {rss:,.0f} MiB')
            if (args.whole and args.dynamics and not args.only) or args.only == 'whole-dynamics':
                whole_dynamics(str(rec), args.repeat)
            if args.only == 'whole-dynamics':
                continue
            rate = decode_rate(rec, args.decode_sample)
            print(f'  mcap-ros2-support decode      : {rate:10,.0f} messages/s = '
                  f'{rate / 4:10,.0f} wheel samples/s (4 messages each; first '
                  f'{args.decode_sample:,} messages)')


if __name__ == '__main__':
    main()
