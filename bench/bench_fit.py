"""Time of ``tyre-ros fit`` on the .tir files (target: <= 10 s for the default fit).

Prints, per file: samples, starts, evaluations, wall time of ``fit_brush`` (best of 3
repetitions and the median), and the Fx/Fy/Mz RMS error in % of the channel peak.
Run: ``python bench/bench_fit.py [FILE.tir ...]``.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

from tyre_ros.core import load_tir
from tyre_ros.fit import fit_brush, samples_from_tir

REPO = Path(__file__).resolve().parents[1]
DEFAULT = sorted((REPO / 'config' / 'tyres').glob('*.tir')) + sorted(
    p for d in ('tir', 'mfeval') for p in (Path('/work/shared/refdata') / d).glob('*.tir'))


def main(argv: list[str]) -> int:
    files = [Path(a) for a in argv] or DEFAULT
    print(f'{"file":<42}{"n":>6}{"starts":>7}{"nfev":>6}{"best s":>8}{"median s":>10}'
          f'{"Fx %":>7}{"Fy %":>7}{"Mz %":>7}')
    for path in files:
        t0 = time.perf_counter()
        tyre = load_tir(path)
        samples = samples_from_tir(tyre)
        t_grid = time.perf_counter() - t0
        fixed = {'unloaded_radius': tyre['UNLOADED_RADIUS'],
                 'cpy_reference_load': tyre['FNOMIN'], 'mu_reference_load': tyre['FNOMIN']}
        if tyre.given('VERTICAL_STIFFNESS'):
            fixed['vertical_stiffness'] = tyre['VERTICAL_STIFFNESS']
        times = []
        for _ in range(3):
            t1 = time.perf_counter()
            result = fit_brush(samples, fixed=fixed)
            times.append(time.perf_counter() - t1)
        rms = [result.error(ch).rms_pct for ch in ('fx', 'fy', 'mz')]
        print(f'{path.name:<42}{len(samples):>6}{result.starts:>7}{result.nfev:>6}'
              f'{min(times):>8.3f}{statistics.median(times):>10.3f}'
              f'{rms[0]:>7.2f}{rms[1]:>7.2f}{rms[2]:>7.2f}   (grid {t_grid * 1e3:.0f} ms)')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
