"""Reading a recording's inputs: ``columnar_read.iter_event_windows`` (window by window,
with and without the prefetch thread) and ``inputs.collect`` (the whole bag as one
``Events``), on ``bench_replay.make_recording``'s bag (4 wheels x 4 Float64 inputs a tick;
N wheel samples = 4 N messages). Each run is a fresh interpreter (``subprocess``), so its
peak RSS (``resource.getrusage``) is its own; the time is the best of ``--repeat`` passes in
that process, wall and CPU (all threads).

    python bench/bench_read.py [--samples 1000000 [10000000 ...]] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import vm_hwm_mib  # noqa: E402

MODES = ('windows', 'windows-sync', 'collect')


def _rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024   # Linux: KiB


def child(mode: str, rec: str, repeat: int, min_events: int) -> None:
    from tyre_ros.bag import open_bag
    from tyre_ros.replay.columnar_read import iter_event_windows
    from tyre_ros.replay.inputs import collect, resolve
    with open_bag(rec) as bag:
        layout = resolve(bag)
        idle = _rss_mib()
        walls, cpus = [], []
        events = windows = 0
        for _ in range(repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            if mode == 'collect':
                got = collect(bag, layout, others=['/parameter_events'])
                events, windows = int(got.order.size), 1
                del got
            else:
                events = windows = 0
                for win in iter_event_windows(bag, layout, ['/parameter_events'],
                                              min_events=min_events,
                                              prefetch=0 if mode == 'windows-sync' else None):
                    events += int(win.order.size)
                    windows += 1
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
    print(json.dumps({'wall': min(walls), 'cpu': min(cpus), 'events': events,
                      'windows': windows, 'rss': _rss_mib(), 'idle': idle,
                      'hwm': vm_hwm_mib()}))


def run_child(mode: str, rec: Path, repeat: int, min_events: int) -> dict[str, float]:
    out = subprocess.run([sys.executable, __file__, '--child', mode, str(rec), str(repeat),
                          str(min_events)], check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def make(rec: str, samples: int) -> None:
    sys.path.insert(0, str(Path(__file__).parent))
    from bench_replay import make_recording
    print(json.dumps({'write': make_recording(Path(rec), samples)}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--samples', type=int, nargs='+', default=[1_000_000, 10_000_000])
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--min-events', type=int, default=1 << 18)
    parser.add_argument('--modes', nargs='+', choices=MODES, default=list(MODES))
    parser.add_argument('--child', nargs=4, help=argparse.SUPPRESS)
    parser.add_argument('--make', nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        mode, rec, repeat, min_events = args.child
        child(mode, rec, int(repeat), int(min_events))
        return
    if args.make:
        make(args.make[0], int(args.make[1]))
        return
    # this process stays small: a child's ru_maxrss starts from its parent's peak (kept
    # across fork and exec), so the recording is written in a child too
    for samples in args.samples:
        with tempfile.TemporaryDirectory() as tmp:
            rec = Path(tmp) / 'rec'
            out = subprocess.run([sys.executable, __file__, '--make', str(rec), str(samples)],
                                 check=True, capture_output=True, text=True)
            write_s = json.loads(out.stdout.strip().splitlines()[-1])['write']
            size = sum(p.stat().st_size for p in rec.glob('*.mcap'))
            print(f'recording: {samples:,} wheel samples = {samples * 4:,} messages, '
                  f'{size / 2 ** 20:,.0f} MiB, written in {write_s:.1f} s')
            for mode in args.modes:
                if mode == 'collect' and samples > 2_000_000:
                    continue    # the whole bag in memory: not the point at 10 M
                r = run_child(mode, rec, args.repeat, args.min_events)
                print(f'  {mode:12s}: best of {args.repeat} {r["wall"]:6.3f} s wall '
                      f'({r["cpu"]:6.3f} s CPU) = {r["events"] / r["wall"] / 1e6:5.1f} M '
                      f'messages/s = {r["events"] / 4 / r["wall"] / 1e6:5.2f} M wheel '
                      f'samples/s; {r["windows"]:,} window(s); peak RSS {r["rss"]:,.0f} MiB '
                      f'({r["rss"] - r["idle"]:+,.0f} MiB over the opened bag; VmHWM '
                      f'{r["hwm"]:,.0f} MiB)')


if __name__ == '__main__':
    main()
