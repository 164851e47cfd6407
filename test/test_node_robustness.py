"""tyre_node under mixed QoS, floods of bad input, signals, timer policy and recording."""

from __future__ import annotations

import math
import signal
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticStatus
from test_node_support import (
    BEST_EFFORT,
    PARAMS,
    RELIABLE,
    WHEELS,
    NodeProcess,
    Tester,
    inputs_for,
    kv,
)

from tyre_ros.config import load_brush_params
from tyre_ros.core.brush import evaluate_brush

BAD_INPUTS = [
    dict(inputs_for(0, 0), speed=math.nan),
    dict(inputs_for(0, 0), slip=math.inf),
    dict(inputs_for(0, 0), slip=-1.5),
    dict(inputs_for(0, 0), alpha=math.radians(90.0)),
    dict(inputs_for(0, 0), fz=1.0e6),  # deflection fz/Cz beyond the unloaded radius
    dict(inputs_for(0, 0), fz=1.0e9),  # beyond the numeric domain (core.conventions)
]


@pytest.fixture
def tester() -> Iterator[Tester]:
    t = Tester()
    yield t
    t.close()


def start(tmp_path: Path, ns: str, *extra: str, **kwargs: Any) -> NodeProcess:
    return NodeProcess(tmp_path, ns, extra=extra, **kwargs)


def stop_clean(proc: NodeProcess, sig: int = signal.SIGINT) -> None:
    rc = proc.stop(sig)
    err = proc.stderr()
    assert rc == 0, err
    assert 'Traceback' not in err, err


def expected(v: dict[str, float]) -> tuple[float, float, float]:
    r = evaluate_brush(load_brush_params(PARAMS), vx=v['speed'], slip=v['slip'],
                       alpha=v['alpha'], fz=v['fz'])
    return float(r.fx), float(r.fy), float(r.mz)


def got(msg: Any) -> tuple[float, float, float]:
    return msg.wrench.force.x, msg.wrench.force.y, msg.wrench.torque.z


def test_reliable_and_best_effort_producers_both_served(tmp_path: Path,
                                                        tester: Tester) -> None:
    ns = '/test_mixed_qos'
    proc = start(tmp_path, ns)
    try:
        t = tester
        t.publishers(ns, ['fl'], RELIABLE)
        t.publishers(ns, ['fr'], BEST_EFFORT)
        t.listen(ns, ['fl', 'fr'])
        t.wait_discovery()
        t.warm_up(['fl', 'fr'])
        for tick in range(5):
            n = {w: len(t.wrenches[w]) for w in ('fl', 'fr')}
            for i, w in enumerate(('fl', 'fr')):
                t.send(w, inputs_for(tick, i))
            assert t.spin_until(lambda n=n: all(len(t.wrenches[w]) > n[w] for w in n))
            for i, w in enumerate(('fl', 'fr')):
                assert got(t.wrenches[w][-1]) == expected(inputs_for(tick, i))
    finally:
        stop_clean(proc)


def test_incompatible_qos_is_logged_and_counted(tmp_path: Path, tester: Tester) -> None:
    ns = '/test_incompatible_qos'
    proc = start(tmp_path, ns, '-p', 'qos.reliability:=reliable')
    try:
        t = tester
        t.publishers(ns, ['fl'], BEST_EFFORT)
        t.listen(ns, ['fl'], diagnostics=True)
        assert t.spin_until(lambda: 'incompatible QoS' in proc.stderr(), 20.0), proc.stderr()
        assert t.spin_until(lambda: any(
            int(kv(s).get('incompatible QoS events', '0')) > 0
            for s in t.wheel_diagnostics('tyre_node', 'fl')), 15.0)
    finally:
        stop_clean(proc)


def test_flood_of_invalid_messages_does_not_stop_a_good_wheel(tmp_path: Path,
                                                              tester: Tester) -> None:
    ns = '/test_flood'
    # reliable inputs: this test is about bad values, not about best-effort loss in bursts
    proc = start(tmp_path, ns, '-p', 'qos.reliability:=reliable')
    try:
        t = tester
        t.publishers(ns, ['fl', 'fr'])
        t.listen(ns, ['fl', 'fr'], diagnostics=True)
        t.wait_discovery()
        t.warm_up(['fl', 'fr'])
        for tick in range(20):
            for k in range(10):  # 10 bad sets on fr for each good set on fl
                t.send('fr', BAD_INPUTS[(tick + k) % len(BAD_INPUTS)])
            n = len(t.wrenches['fl'])
            t.send('fl', inputs_for(tick, 0))
            assert t.spin_until(lambda n=n: len(t.wrenches['fl']) > n), f'tick {tick}'
            assert got(t.wrenches['fl'][-1]) == expected(inputs_for(tick, 0))
        assert t.wrenches['fr'] == []

        def all_reasons_counted() -> bool:
            statuses = t.wheel_diagnostics('tyre_node', 'fr')
            if not statuses:
                return False
            values = kv(statuses[-1])
            return all(f'invalid: {name}' in values for name in (
                'nan_input', 'inf_input', 'slip_below_locked', 'alpha_out_of_range',
                'load_beyond_model', 'input_beyond_domain'))
        assert t.spin_until(all_reasons_counted, 15.0)
        statuses = t.wheel_diagnostics('tyre_node', 'fr')
        assert statuses[-1].level != DiagnosticStatus.OK  # WARN: the warm-up tick was valid
        assert proc.proc.poll() is None
    finally:
        stop_clean(proc)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
@pytest.mark.parametrize('executor', ['events', 'single_threaded'])
def test_shutdown_on_signal(tmp_path: Path, tester: Tester, sig: int, executor: str) -> None:
    ns = f'/test_signal_{sig}_{executor}'
    proc = start(tmp_path, ns, args=['--executor', executor])
    try:
        tester.publishers(ns, ['fl'])
        tester.listen(ns, ['fl'])
        tester.wait_discovery()
        tester.warm_up(['fl'])  # a wrench came back: the node is spinning
    except BaseException:
        proc.kill()
        raise
    stop_clean(proc, sig)
    assert f'executor: {"EventsExecutor" if executor == "events" else "SingleThreaded"}' \
        in proc.stderr() + proc.stdout()


def test_timer_policy_serves_all_wheels(tmp_path: Path, tester: Tester) -> None:
    ns = '/test_timer'
    proc = start(tmp_path, ns, '-p', 'publish_on:=timer', '-p', 'rate_hz:=50.0',
                 '-p', 'input_timeout:=5.0')
    try:
        t = tester
        t.publishers(ns, ['fl', 'rr'])
        t.listen(ns, ['fl', 'rr'])
        t.wait_discovery()
        t.warm_up(['fl', 'rr'], input_timeout=0.0)  # timer mode: no pairing to wait out
        t.send('fl', inputs_for(1, 0))
        t.send('rr', inputs_for(2, 3))
        assert t.spin_until(lambda: len(t.wrenches['fl']) >= 5 and len(t.wrenches['rr']) >= 5)
        assert got(t.wrenches['fl'][-1]) == expected(inputs_for(1, 0))
        assert got(t.wrenches['rr'][-1]) == expected(inputs_for(2, 3))
        assert t.wrenches['fr'] == []  # never received inputs
    finally:
        stop_clean(proc)


def test_bad_params_file_fails_with_one_line(tmp_path: Path) -> None:
    doc = yaml.safe_load(PARAMS.read_text())
    doc['/**/tyre_node']['ros__parameters']['brush']['mu_x0'] = 0.0
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump(doc))
    proc = start(tmp_path, '/test_bad_file', params_file=bad)
    try:
        rc = proc.proc.wait(30)
    finally:
        proc.kill()
    assert rc == 2  # start-up errors exit 2
    err = proc.stderr()
    assert 'Traceback' not in err
    assert 'mu_x0' in err and '(0, 5]' in err, err


def recording_node(tmp_path: Path, tester: Tester, ns: str,
                   wheels: Sequence[str]) -> tuple[NodeProcess, Path]:
    """A node recording to ``tmp_path/run``, with ``tester`` publishing to and listening on
    ``wheels`` (discovered and warmed up)."""
    bag = tmp_path / 'run'
    proc = start(tmp_path, ns, '-p', f'record.path:={bag}', '-p', 'qos.reliability:=reliable')
    try:
        tester.publishers(ns, wheels)
        tester.listen(ns, wheels)
        tester.wait_discovery()
        tester.warm_up(wheels)
    except BaseException:
        proc.kill()
        raise
    return proc, bag


def test_stop_during_a_stream_keeps_every_tick_whole(tmp_path: Path, tester: Tester) -> None:
    """SIGINT while all four wheels stream: the node stops between callbacks, so every
    recorded wrench has its patch (same stamp) and the bag closes with both."""
    bag_module = pytest.importorskip('tyre_ros.bag.reader')
    ns = '/test_stop_stream'
    proc, bag = recording_node(tmp_path, tester, ns, WHEELS)
    try:
        t = tester
        deadline = time.monotonic() + 30.0
        signalled_at = None
        tick = 0
        while signalled_at is None or tick < signalled_at + 100:
            for i, wheel in enumerate(WHEELS):
                t.send(wheel, inputs_for(tick % 20, i))
            t.executor.spin_once(timeout_sec=0.0)
            # the signal goes while the node is busy with ticks: once it has answered 50
            # of them (at tick 300 at the earliest), and 100 more ticks follow it
            if signalled_at is None and tick >= 300 and (
                    sum(len(t.wrenches[w]) for w in WHEELS) >= 50
                    or time.monotonic() > deadline):
                proc.proc.send_signal(signal.SIGINT)
                signalled_at = tick
            tick += 1
        rc = proc.proc.wait(15)
    finally:
        proc.kill()
    err = proc.stderr()
    assert rc == 0 and 'Traceback' not in err, err
    with bag_module.open_bag(bag) as b:
        for wheel in WHEELS:
            wrench = [m.log_time_ns for m in b.messages([f'{ns}/{wheel}/wrench'])]
            patch = [m.log_time_ns for m in b.messages([f'{ns}/{wheel}/patch'])]
            assert len(wrench) > 1 and wrench == patch, (wheel, len(wrench), len(patch))


def test_recording_to_a_bag(tmp_path: Path, tester: Tester) -> None:
    bag_module = pytest.importorskip('tyre_ros.bag.reader')
    ns = '/test_record'
    proc, bag = recording_node(tmp_path, tester, ns, ['fl'])
    try:
        t = tester
        for tick in range(5):
            n = len(t.wrenches['fl'])
            t.send('fl', inputs_for(tick, 0))
            assert t.spin_until(lambda n=n: len(t.wrenches['fl']) > n)
    finally:
        stop_clean(proc)
    with bag_module.open_bag(bag) as b:
        counts = {name: info.message_count for name, info in b.topics.items()}
        n = counts[f'{ns}/fl/wrench']
        assert n >= 5 and counts[f'{ns}/fl/patch'] == n  # warm-up ticks plus the 5 above
        assert all(counts[f'{ns}/fl/{name}'] >= n for name in ('speed', 'slip', 'alpha', 'fz'))
        assert f'{ns}/rr/fz' in counts and '/diagnostics' in counts
        wrench_times = [m.log_time_ns for m in b.messages([f'{ns}/fl/wrench'])]
        input_times = {m.log_time_ns for m in b.messages(
            [f'{ns}/fl/{name}' for name in ('speed', 'slip', 'alpha', 'fz')])}
    # log time = node clock at receive; a wrench is logged at the time of the input that
    # completed its tick (which is also its stamp)
    assert set(wrench_times) <= input_times
