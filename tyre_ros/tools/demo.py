"""``tyre-ros demo``: the whole pipeline on built-in defaults.

1. starts ``tyre_node`` (its own process, the shipped ``config/tyre_node.yaml``) with
   recording on;
2. drives it with a built-in manoeuvre: braking while cornering, four wheels with load
   transfer, 100 Hz;
3. halfway, changes the friction live through the node's parameter service (a wet patch);
4. then switches the tyre dynamics live to ``relaxation`` and drives a steering step at low
   speed, where the side force builds up over the relaxation length;
5. stops the node (SIGINT), replays the recording offline and checks that the replay
   reproduces the recorded wrenches bit for bit, and the live ones the driver received;
6. prints a summary table and writes plots (PNG) whose paths it prints (the steering step:
   steady against transient Fy, with the travelled distance at 63.2 % marked).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from tyre_ros.core import BrushParams
from tyre_ros.resources import share_file
from tyre_ros.tools.manoeuvre import WHEELS, braking_in_a_turn, steering_step

NAMESPACE = '/demo'
WET = {'brush.mu_x0': 0.6, 'brush.mu_y0': 0.55}
DYNAMICS: dict[str, float | str] = {'dynamics': 'relaxation'}
ONE_MINUS_INV_E = 1.0 - float(np.exp(-1.0))   # 63.2 %: one relaxation length travelled


def register(sub: Any) -> None:
    parser = sub.add_parser('demo', help='run the whole pipeline on built-in defaults',
                            description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--out', help='output directory (default: out/demo-<time>)')
    parser.add_argument('--duration', type=float, default=6.0, help='manoeuvre length [s]')
    parser.add_argument('--rate', type=float, default=100.0, help='input rate [Hz]')
    parser.add_argument('--no-plots', action='store_true', help='skip the PNG plots')
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    out = Path(args.out or time.strftime('out/demo-%Y%m%d-%H%M%S')).resolve()
    out.mkdir(parents=True, exist_ok=True)
    record = out / 'recording'
    if record.exists():
        print(f'tyre-ros demo: error: {record} exists; choose another --out', file=sys.stderr)
        return 2
    os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    params_file = share_file('config/tyre_node.yaml')
    manoeuvre = braking_in_a_turn(args.duration, args.rate)
    step = steering_step(1.0, args.rate)
    print(f'tyre_ros demo -> {out}')
    print(f'  manoeuvre: {manoeuvre.description}')
    print(f'  then: dynamics -> relaxation (live), {step.description}')
    print(f'  tyre_node: {params_file}, namespace {NAMESPACE}, recording to {record}')
    log = open(out / 'tyre_node.log', 'w', encoding='utf-8')
    node = subprocess.Popen(
        [sys.executable, '-m', 'tyre_ros.node.main', '--ros-args', '--params-file',
         str(params_file), '-p', f'record.path:={record}', '-r', f'__ns:={NAMESPACE}'],
        stdout=log, stderr=subprocess.STDOUT)
    try:
        received, changed_at = _drive(manoeuvre, args.duration / 2, step)
    finally:
        if node.poll() is None:
            node.send_signal(signal.SIGINT)
        try:
            node.wait(timeout=30)
        except subprocess.TimeoutExpired:
            node.kill()
        log.close()
    if node.returncode != 0:
        print(f'tyre-ros demo: error: tyre_node exited with {node.returncode}; see '
              f'{out / "tyre_node.log"}', file=sys.stderr)
        return 1
    return _report(out, record, manoeuvre, received, changed_at, plots=not args.no_plots,
                   extra_ticks=step.t.size)


def _drive(manoeuvre: Any, change_at: float, step: Any) -> tuple[dict[str, Any], float]:
    import rclpy

    from tyre_ros.tools.demo_driver import DemoDriver
    rclpy.init()
    driver = DemoDriver(NAMESPACE, WHEELS)
    try:
        driver.wait_for_tyre_node()
        changed = driver.drive(manoeuvre, change_at, dict(WET))
        # the steering step under relaxation: the switch is made before its first tick
        driver.drive(step, float(step.t[0]), DYNAMICS)
        return driver.received, changed
    finally:
        driver.destroy_node()
        rclpy.try_shutdown()


def _report(out: Path, record: Path, manoeuvre: Any, received: dict[str, Any],
            changed_at: float, plots: bool, extra_ticks: int = 0) -> int:
    from tyre_ros.bag import open_bag
    from tyre_ros.replay.compare import compare_with_recorded, pair_in_order
    from tyre_ros.replay.engine import run_replay
    from tyre_ros.replay.inputs import resolve
    from tyre_ros.replay.output import write_bag

    with open_bag(record) as bag:
        layout = resolve(bag, wheels=WHEELS, namespace=NAMESPACE)
        replay = run_replay(bag, layout)
        comparison = compare_with_recorded(bag, replay)
        recorded_topics = {t: i.message_count for t, i in bag.topics.items()}
    write_bag(replay, out / 'replay')
    n_ticks = manoeuvre.t.size + extra_ticks
    print()
    print(f'{"wheel":5s} {"ticks":>6s} {"live":>6s} {"recorded":>8s} {"replayed":>8s} '
          f'{"identical":>9s} {"live=replay":>11s} {"max|Fx| N":>9s} {"max|Fy| N":>9s} '
          f'{"adhesion dry":>12s} {"wet":>5s}')
    all_live_equal = True
    for cmp in comparison.wheels:
        w = replay.wheels[cmp.wheel]
        live = received[cmp.wheel]
        mine_t, mine = w.wrenches()
        pairs = pair_in_order(mine_t.tolist(), live.t_ns)
        equal = sum(int(tuple(mine[i]) == live.values[j]) for i, j in pairs)
        all_live_equal &= equal == len(live.t_ns) == mine_t.size
        fx, fy = w.column('fx'), w.column('fy')
        adhesion = w.column('adhesion_fraction')
        dry = adhesion[w.segment == 0]
        wet = adhesion[w.segment == 1]
        print(f'{cmp.wheel:5s} {n_ticks:6d} {len(live.t_ns):6d} {cmp.recorded:8d} '
              f'{cmp.replayed:8d} {cmp.identical:9d} {equal:11d} '
              f'{np.nanmax(np.abs(fx)):9.0f} {np.nanmax(np.abs(fy)):9.0f} '
              f'{np.nanmean(dry) if dry.size else float("nan"):12.2f} '
              f'{np.nanmean(wet) if wet.size else float("nan"):5.2f}')
    print()
    print(f'  live change {WET} at t = {changed_at:.2f} s: '
          f'{len(replay.segments)} parameter segment(s) in the recording')
    print(f'  recording: {sum(recorded_topics.values())} messages on '
          f'{len(recorded_topics)} topics ({record})')
    lags = _step_lags(replay)
    for wheel, lag in lags.items():
        print(f'  steering step, {wheel}: sigma_y {lag.sigma_y:.3f} -> {lag.sigma_y_end:.3f} m; '
              f"63.2 % of the step reached by tan alpha' after {lag.x_63_alpha:.3f} m, by the "
              f"node's Fy after {lag.x_63:.3f} m of travel")
    verdict = comparison.identical and all_live_equal
    print('  offline replay reproduces the recorded and the live wrenches bit for bit'
          if verdict else '  offline replay DIFFERS from the live run (see the table)')
    if plots:
        for path in _plots(out, manoeuvre, replay, received, changed_at):
            print(f'  plot: {path}')
        if lags:
            from tyre_ros.tools import plots as plotting
            print(f'  plot: {plotting.dynamics_step(out / "dynamics_step.png", lags)}')
    return 0 if verdict else 1


def _step_lags(replay: Any) -> dict[str, Any]:
    """The steering step of the relaxation segment, per front-left and rear-left wheel:
    the node's Fy (the replay's, equal bit for bit) against the steady model on the same
    inputs, and where it crossed 63.2 % of its step (linear between samples)."""
    from tyre_ros.tools.plots import StepLag
    lags: dict[str, StepLag] = {}
    seg = next((g for g in replay.segments if g.values.get('dynamics') == 'relaxation'), None)
    if seg is None:
        return lags
    for wheel in ('fl', 'rl'):
        w = replay.wheels[wheel]
        idx = np.flatnonzero(w.segment == seg.index)
        alpha = w.inputs['alpha'][idx]
        moved = np.flatnonzero(alpha != alpha[0])
        if idx.size < 3 or not moved.size or moved[0] == 0:
            continue
        k = int(moved[0]) - 1           # last sample before the step: distance 0 there
        idx = idx[k:]
        steady = seg.model.evaluate(vx=w.inputs['speed'][idx], slip=w.inputs['slip'][idx],
                                    alpha=w.inputs['alpha'][idx], fz=w.inputs['fz'][idx])
        t = (w.t_ns[idx] - w.t_ns[idx[0]]) * 1e-9
        x = np.concatenate([[0.0], np.cumsum(np.abs(w.inputs['speed'][idx[1:]])
                                             * np.diff(t))])
        fy = w.column('fy')[idx]
        fy_steady = np.asarray(steady.fy, dtype=np.float64)
        alpha_t = w.column('alpha_transient')[idx]
        sigma_y = w.column('sigma_y')[idx]
        lags[wheel] = StepLag(t, x, fy, fy_steady, w.inputs['alpha'][idx], alpha_t,
                              float(sigma_y[1]), float(sigma_y[-1]), _x_63(x, fy_steady, fy),
                              _x_63(x, np.tan(w.inputs['alpha'][idx]), np.tan(alpha_t)))
    return lags


def _x_63(x: Any, steady: Any, transient: Any) -> float:
    """Travelled distance at which ``transient`` crossed 63.2 % of the step of ``steady``
    (linear between samples; NaN if it never did)."""
    frac = (transient - steady[0]) / (steady[-1] - steady[0]) - ONE_MINUS_INV_E
    cross = np.flatnonzero(frac >= 0.0)
    if not cross.size or cross[0] == 0:
        return float('nan')
    j = int(cross[0])
    return float(np.interp(0.0, [frac[j - 1], frac[j]], [x[j - 1], x[j]]))


def _plots(out: Path, manoeuvre: Any, replay: Any, received: dict[str, Any],
           changed_at: float) -> list[Path]:
    from tyre_ros.tools import plots

    t0 = min(int(w.t_ns[0]) for w in replay.wheels.values() if w.t_ns.size)
    live = {}
    offline = {}
    for wheel, w in replay.wheels.items():
        r = received[wheel]
        values = np.asarray(r.values) if r.values else np.zeros((0, 6))
        live[wheel] = plots.Series((np.asarray(r.t_ns) - t0) * 1e-9,
                                   {'fx': values[:, 0], 'fy': values[:, 1],
                                    'mz': values[:, 5]})
        offline[wheel] = plots.Series((w.t_ns - t0) * 1e-9,
                                      {n: w.column(n) for n in ('fx', 'fy', 'mz')})
    dry = BrushParams()
    wet = BrushParams(mu_x0=WET['brush.mu_x0'], mu_y0=WET['brush.mu_y0'])
    t_change = changed_at - float(manoeuvre.t[0])
    paths = [plots.forces_vs_time(out / 'forces_vs_time.png', live, offline,
                                  [(t_change, 'live change: wet patch (mu 0.6 / 0.55)')])]
    points = {wheel: {'slip': w.inputs['slip'], 'alpha': w.inputs['alpha'],
                      'fx': w.column('fx'), 'fy': w.column('fy')}
              for wheel, w in replay.wheels.items()}
    paths.append(plots.forces_vs_slip(out / 'forces_vs_slip.png', {'dry': dry, 'wet': wet},
                                      4000.0, points=points))
    fl = replay.wheels['fl']
    cases = []
    for label, frac in (('fl, dry, braking', 0.3), ('fl, wet, over-braking', 0.72)):
        i = min(int(frac * fl.t_ns.size), fl.t_ns.size - 1)
        params = dry if fl.segment[i] == 0 else wet
        cases.append((f'{label} (t = {(fl.t_ns[i] - t0) * 1e-9:.2f} s)', params,
                      float(fl.inputs['speed'][i]), float(fl.inputs['slip'][i]),
                      float(fl.inputs['alpha'][i]), float(fl.inputs['fz'][i])))
    rr = replay.wheels['rr']
    i = rr.t_ns.size // 2 - 10
    cases.append((f'rr, dry, cornering (t = {(rr.t_ns[i] - t0) * 1e-9:.2f} s)', dry,
                  float(rr.inputs['speed'][i]), float(rr.inputs['slip'][i]),
                  float(rr.inputs['alpha'][i]), float(rr.inputs['fz'][i])))
    paths.append(plots.contact_patch(out / 'contact_patch.png', cases))
    return paths
