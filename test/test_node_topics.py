"""tyre_node end to end: inputs of several wheels in, wrenches/patches/diagnostics out.

The node runs as a separate process from its console script with the shipped params file;
every wrench is compared with ``evaluate_brush`` on the same inputs.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from test_node_support import (
    PARAMS,
    WHEELS,
    NodeProcess,
    Tester,
    inputs_for,
    kv,
    stamp_ns,
)

from tyre_ros.config import load_brush_params
from tyre_ros.core.brush import evaluate_brush
from tyre_ros.core.conventions import regime_text

NS = '/test_topics'


@pytest.fixture(scope='module')
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[NodeProcess, Tester]]:
    proc = NodeProcess(tmp_path_factory.mktemp('topics'), NS)
    tester = Tester()
    try:
        tester.publishers(NS, WHEELS)
        tester.listen(NS, WHEELS, diagnostics=True)
        tester.wait_discovery()
        tester.warm_up(WHEELS)
        yield proc, tester
    finally:
        tester.close()
        proc.stop_clean()


def test_every_wrench_matches_the_core(rig: tuple[NodeProcess, Tester]) -> None:
    proc, t = rig
    params = load_brush_params(PARAMS)
    for tick in range(12):
        before = time.time_ns()
        counts = {w: len(t.wrenches[w]) for w in WHEELS}
        sent = {}
        for i, wheel in enumerate(WHEELS):
            sent[wheel] = inputs_for(tick, i)
            t.send(wheel, sent[wheel])
        assert t.spin_until(lambda c=counts: all(len(t.wrenches[w]) > c[w] for w in WHEELS)), \
            f'tick {tick}: no wrench for some wheel; node stderr:\n{proc.stderr()}'
        t.spin_for(0.02)  # a second wrench for the same tick would show up here
        after = time.time_ns()
        for wheel in WHEELS:
            assert len(t.wrenches[wheel]) == counts[wheel] + 1, 'exactly one per tick'
            msg = t.wrenches[wheel][-1]
            v = sent[wheel]
            r = evaluate_brush(params, vx=v['speed'], slip=v['slip'], alpha=v['alpha'],
                               fz=v['fz'])
            assert int(r.status) == 0
            f, m = msg.wrench.force, msg.wrench.torque
            assert (f.x, f.y, f.z) == (float(r.fx), float(r.fy), v['fz'])
            assert (m.x, m.y, m.z) == (0.0, 0.0, float(r.mz))
            assert msg.header.frame_id == f'{wheel}_contact'
            assert before <= stamp_ns(msg) <= after
    # patch state of the last tick (decimation 1 in the shipped file)
    assert t.spin_until(lambda: all(t.patches[w] for w in WHEELS))
    for i, wheel in enumerate(WHEELS):
        v = inputs_for(11, i)
        r = evaluate_brush(params, vx=v['speed'], slip=v['slip'], alpha=v['alpha'],
                           fz=v['fz'])
        patch = t.patches[wheel][-1]
        assert patch.header.frame_id == f'{wheel}_contact'
        assert stamp_ns(patch) == stamp_ns(t.wrenches[wheel][-1])
        (status,) = patch.status
        values = kv(status)
        assert values['model'] == 'brush'
        for key, column in r.patch_columns().items():
            if key == 'regime':
                assert values[key] == regime_text(int(column)) == status.message
            else:
                assert float(values[key]) == float(column), key
        assert values['regime'] == 'partial_sliding'


def test_airborne_wheel_publishes_zero_forces(rig: tuple[NodeProcess, Tester]) -> None:
    _, t = rig
    count = len(t.wrenches['fl'])
    t.send('fl', {'speed': 10.0, 'slip': 0.05, 'alpha': 0.05, 'fz': -20.0})
    assert t.spin_until(lambda: len(t.wrenches['fl']) > count)
    w = t.wrenches['fl'][-1].wrench
    assert (w.force.x, w.force.y, w.force.z, w.torque.z) == (0.0, 0.0, 0.0, 0.0)
    assert t.spin_until(lambda: kv(t.patches['fl'][-1].status[0])['regime'] == 'airborne')


def test_diagnostics_levels_fresh_stale_invalid(rig: tuple[NodeProcess, Tester]) -> None:
    _, t = rig
    good = inputs_for(3, 0)
    bad = dict(good, slip=math.nan)
    fr_count = len(t.wrenches['fr'])

    def feed() -> None:  # fl fresh and valid, fr fresh but NaN, rl and rr silent
        t.send('fl', good)
        t.send('fr', bad)

    timer = t.node.create_timer(0.05, feed)
    try:
        def levels_as_expected() -> bool:
            return (t.latest_level('fl') == DiagnosticStatus.OK
                    and t.latest_level('fr') == DiagnosticStatus.ERROR
                    and t.latest_level('rl') == DiagnosticStatus.STALE
                    and t.latest_level('rr') == DiagnosticStatus.STALE)
        assert t.spin_until(levels_as_expected, timeout=15.0), [
            (w, t.latest_level(w)) for w in WHEELS]
    finally:
        t.node.destroy_timer(timer)
    assert len(t.wrenches['fr']) == fr_count, 'no wrench from NaN input'
    fr = t.wheel_diagnostics('tyre_node', 'fr')[-1]
    values = kv(fr)
    assert int(values['invalid inputs']) > 0
    assert values['last invalid reason'] == 'input is NaN'
    assert int(values['invalid: nan_input']) > 0
    assert fr.name == f'{NS}/tyre_node: fr' and fr.hardware_id == f'{NS}/tyre_node/fr'
    assert values['model'] == 'brush'
    fl = kv(t.wheel_diagnostics('tyre_node', 'fl')[-1])
    assert float(fl['rate speed [Hz]']) > 0.0
    rl = t.wheel_diagnostics('tyre_node', 'rl')[-1]
    assert 'stale' in rl.message
