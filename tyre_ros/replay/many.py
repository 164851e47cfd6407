"""``tyre-ros replay`` over several bags: one output bag per input, ``--jobs`` at once.

Inputs are bags (a rosbag2 directory, an ``.mcap`` or ``.db3`` file) or directories of bags
(their entries that are bags, sorted by name). One input that is a bag runs as before
(``--out`` is its output bag). Otherwise ``--out`` is a directory and input ``NAME`` goes to
``--out/NAME`` (``NAME_2``, ... when names repeat); each bag's report is printed whole, in
input order, then a combined summary. The exit status is the worst of the bags'.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from tyre_ros.core.errors import TyreRosError

BAG_SUFFIXES = ('.mcap', '.db3')


def is_bag(path: Path) -> bool:
    """A bag file, or a directory with a metadata.yaml, or with bag files and no bag
    directories (those make it a directory of bags)."""
    if path.is_file():
        return path.suffix in BAG_SUFFIXES
    if not path.is_dir():
        return False
    if (path / 'metadata.yaml').is_file():
        return True
    entries = list(path.iterdir())
    if any(p.is_dir() and is_bag(p) for p in entries):
        return False
    return any(p.suffix in BAG_SUFFIXES and p.is_file() for p in entries)


def expand(paths: Sequence[str]) -> tuple[list[Path], bool]:
    """(bags, several): the input bags, and whether outputs go under ``--out``."""
    out: list[Path] = []
    several = len(paths) > 1
    for text in paths:
        path = Path(text)
        if not path.exists():
            raise TyreRosError(f'{text}: no such bag, file or directory')
        if is_bag(path):
            out.append(path)
            continue
        if not path.is_dir():
            raise TyreRosError(f'{text}: not a bag (a rosbag2 directory, .mcap or .db3 file)')
        found = sorted(p for p in path.iterdir() if is_bag(p))
        if not found:
            raise TyreRosError(f'{text}: a directory without bags (rosbag2 directories, '
                               '.mcap or .db3 files)')
        out += found
        several = True
    return out, several


def output_names(bags: Sequence[Path]) -> list[str]:
    names: list[str] = []
    for bag in bags:
        base = bag.stem if bag.is_file() else bag.name
        name, k = base, 1
        while name in names:
            k += 1
            name = f'{base}_{k}'
        names.append(name)
    return names


def _one(run_one: Callable[[argparse.Namespace], int], args: argparse.Namespace
         ) -> tuple[int, str, dict[str, Any], float]:
    """One bag in a worker: (exit status, its report, summary figures, seconds)."""
    text = io.StringIO()
    t0 = time.perf_counter()
    args.summary = {}
    with contextlib.redirect_stderr(text):
        try:
            code = int(run_one(args) or 0)
        except TyreRosError as exc:
            print(f'tyre-ros replay: error: {exc}', file=sys.stderr)
            code = 2
    return code, text.getvalue(), dict(args.summary), time.perf_counter() - t0


def run_many(args: argparse.Namespace, run_one: Callable[[argparse.Namespace], int]) -> int:
    """``tyre-ros replay`` on ``args.bag`` (a list of paths); see the module docstring."""
    bags, several = expand(args.bag)
    if not several:
        args.bag = str(bags[0])
        return run_one(args)
    if args.csv:
        raise TyreRosError('--csv takes one bag; with several, write one CSV per run')
    if args.jobs < 0:
        raise TyreRosError(f'--jobs {args.jobs}: must be >= 0 (0 = one per core)')
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise TyreRosError(f'--out {out}: with several bags, a directory (one bag each)')
    out.mkdir(parents=True, exist_ok=True)
    runs = []
    for bag, name in zip(bags, output_names(bags), strict=True):
        one = argparse.Namespace(**vars(args))
        one.bag, one.out = str(bag), str(out / name)
        runs.append(one)
    jobs = min(len(runs), args.jobs or os.cpu_count() or 1)
    t0 = time.perf_counter()
    if jobs <= 1:
        results = [_one(run_one, r) for r in runs]
    else:
        # forkserver: workers forked from a fresh, single-threaded server process (a fork
        # of this one would copy its threads' state and its heap; Python 3.12 warns)
        context = multiprocessing.get_context('forkserver' if sys.platform == 'linux'
                                              else 'spawn')
        with ProcessPoolExecutor(jobs, mp_context=context) as pool:
            results = list(pool.map(_one, [run_one] * len(runs), runs))
    wall = time.perf_counter() - t0
    samples = messages = 0
    failed = []
    for one, (code, text, summary, _) in zip(runs, results, strict=True):
        sys.stderr.write(text)
        samples += int(summary.get('samples', 0))
        messages += int(summary.get('messages', 0))
        if code:
            failed.append(f'{one.bag} (exit {code})')
    print(f'tyre-ros replay: {len(runs)} bag(s), {samples} wheel samples, {messages} '
          f'messages written under {out} in {wall:.1f} s ({jobs} job(s))'
          + (f'; failed: {", ".join(failed)}' if failed else ''), file=sys.stderr)
    return max((code for code, *_ in results), default=0)
