"""Record with a real tyre_node, read the bag back three ways, replay it offline exactly.

A tyre_node process (shipped params file, its own namespace, reliable inputs, recording on)
is driven tick by tick through real DDS with varied inputs, a few invalid samples and an
airborne one, and a live, atomic change of two brush parameters through the parameter
service in the middle; SIGINT closes the bag. The recording is then checked with
``tyre_ros.bag``, ``mcap_ros2`` and ``rosbags``, and replayed offline (``run_replay`` and
``tyre-ros replay --compare``): the replay must reproduce the recorded wrenches bit for bit,
and an override must make the comparison fail. Also: a live switch to the Magic Formula, a
recording cut short by SIGKILL, and the tyre dynamics (a live switch to ``dynamics:
relaxation`` and a ``~/reset_dynamics`` call replayed bit for bit; ``--dynamics relaxation``
on a steady recording against the closed form).
"""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import subprocess
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip('rclpy')

from geometry_msgs.msg import WrenchStamped  # noqa: E402
from mcap_ros2.reader import read_ros2_messages  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402
from test_node_support import (  # noqa: E402
    PARAMS,
    REPO,
    NodeProcess,
    Tester,
    drive_and_stop,
    stamp_ns,
)

from tyre_ros.bag import open_bag  # noqa: E402
from tyre_ros.config import load_brush_params  # noqa: E402
from tyre_ros.core.brush import evaluate_brush  # noqa: E402
from tyre_ros.core.conventions import Status  # noqa: E402
from tyre_ros.node.ros_params import BRUSH_PREFIX, BRUSH_SCHEMA  # noqa: E402
from tyre_ros.replay.compare import compare_with_recorded, recorded_wrenches  # noqa: E402
from tyre_ros.replay.engine import run_replay  # noqa: E402
from tyre_ros.replay.inputs import resolve  # noqa: E402
from tyre_ros.replay.output import write_bag  # noqa: E402

INPUTS = ('speed', 'slip', 'alpha', 'fz')
WHEELS = ('fl', 'fr', 'rr')   # rl is served by the node but gets no input
N_TICKS = 150
CHANGE_AT = 75
WET = {'brush.mu_x0': 0.7, 'brush.mu_y0': 0.65}
#: (tick, wheel) -> inputs replaced: two invalid samples and an airborne (valid) one
SPECIAL: dict[tuple[int, str], dict[str, float]] = {
    (40, 'fl'): {'speed': math.nan},
    (90, 'fr'): {'slip': -2.0},
    (110, 'rr'): {'fz': -10.0},
}
INVALID = {(40, 'fl'), (90, 'fr')}
TIR = REPO / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir'
DRY = load_brush_params(PARAMS)
WET_PARAMS = dataclasses.replace(DRY, mu_x0=WET['brush.mu_x0'], mu_y0=WET['brush.mu_y0'])


def tick_inputs(tick: int, i: int) -> dict[str, float]:
    """Varied, valid inputs: partial sliding both ways, combined slip, load transfer."""
    return {'speed': 15.0 + 5.0 * math.sin(0.05 * tick) + i,
            'slip': 0.15 * math.sin(0.1 * tick + i),
            'alpha': 0.1 * math.cos(0.07 * tick + i),
            'fz': 3500.0 + 800.0 * math.sin(0.13 * tick + i)}


def is_valid(v: dict[str, float]) -> bool:
    return all(math.isfinite(x) for x in v.values()) and v['slip'] >= -1.0


def same(a: float, b: float) -> bool:
    """Equal as float64, NaN equal to NaN."""
    return (math.isnan(a) and math.isnan(b)) or a == b


def decoded(raw: bytes) -> tuple[Any, ...]:
    msg = deserialize_message(raw, WrenchStamped)
    return (stamp_ns(msg), msg.header.frame_id, *force(msg))


def force(msg: Any) -> tuple[float, ...]:
    f, m = msg.wrench.force, msg.wrench.torque
    return (f.x, f.y, f.z, m.x, m.y, m.z)


@dataclasses.dataclass
class Run:
    ns: str
    bag: Path
    sent: dict[tuple[str, str], list[float]]        #: (wheel, input) -> values in order
    inputs: dict[str, list[dict[str, float]]]       #: wheel -> per tick inputs
    live: dict[str, dict[int, Any]]                  #: wheel -> tick -> WrenchStamped
    node_stderr: str


def start_recording_node(workdir: Path, ns: str, bag: Path) -> NodeProcess:
    return NodeProcess(workdir, ns, extra=['-p', f'record.path:={bag}',
                                           '-p', 'qos.reliability:=reliable'])


def drive(t: Tester, ns: str, n_ticks: int, change_at: int | None,
          change: dict[str, Any], special: dict[tuple[int, str], dict[str, float]]
          ) -> tuple[dict[tuple[str, str], list[float]], dict[str, list[dict[str, float]]],
                     dict[str, dict[int, Any]]]:
    """Send ``n_ticks`` ticks to ``WHEELS``; after each, wait for the wrench of every valid
    sample (so the live change lands between two known ticks)."""
    client = AsyncParameterClient(t.node, f'{ns}/tyre_node')
    assert t.spin_until(client.services_are_ready, 20.0), 'no parameter service'
    sent: dict[tuple[str, str], list[float]] = defaultdict(list)
    inputs: dict[str, list[dict[str, float]]] = defaultdict(list)
    live: dict[str, dict[int, Any]] = {w: {} for w in WHEELS}
    for tick in range(n_ticks):
        if tick == change_at:
            future = client.set_parameters_atomically(
                [Parameter(k, value=v) for k, v in change.items()])
            assert t.spin_until(future.done, 15.0), 'no answer to the live change'
            result = future.result().result
            assert result.successful, result.reason
        before = {w: len(t.wrenches[w]) for w in WHEELS}
        want = dict(before)
        for i, w in enumerate(WHEELS):
            values = dict(tick_inputs(tick, i), **special.get((tick, w), {}))
            t.send(w, values)
            inputs[w].append(values)
            for k, v in values.items():
                sent[(w, k)].append(v)
            want[w] += int(is_valid(values))
        assert t.spin_until(lambda want=want: all(len(t.wrenches[w]) >= want[w]
                                                  for w in WHEELS), 15.0), f'tick {tick}'
        for w in WHEELS:
            assert len(t.wrenches[w]) == want[w], (tick, w)
            if want[w] > before[w]:
                live[w][tick] = t.wrenches[w][-1]
    return sent, inputs, live


def record(workdir: Path, ns: str, n_ticks: int, change_at: int | None,
           change: dict[str, Any], special: dict[tuple[int, str], dict[str, float]]) -> Run:
    bag = workdir / f'rec{ns.replace("/", "_")}'
    proc = start_recording_node(workdir, ns, bag)
    t = Tester(f'tester{ns.replace("/", "_")}')

    def work() -> tuple[Any, Any, Any]:
        t.publishers(ns, WHEELS)
        t.listen(ns, WHEELS)
        t.wait_discovery()
        t.warm_up(WHEELS)
        return drive(t, ns, n_ticks, change_at, change, special)

    (sent, inputs, live), err = drive_and_stop(proc, t, work)
    return Run(ns, bag, dict(sent), dict(inputs), live, err)


def cli(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    return subprocess.run([sys.executable, '-m', 'tyre_ros.cli', *args], capture_output=True,
                          text=True, timeout=timeout, env=env, cwd=REPO)


def param_value(value: Any) -> Any:
    """A decoded rcl_interfaces/ParameterValue (any reader's class) as Python."""
    return {1: lambda v: v.bool_value, 2: lambda v: v.integer_value,
            3: lambda v: v.double_value, 4: lambda v: v.string_value,
            9: lambda v: list(v.string_array_value)}[value.type](value)


@pytest.fixture(scope='module')
def run(tmp_path_factory: pytest.TempPathFactory) -> Run:
    return record(tmp_path_factory.mktemp('record'), '/test_rec_replay', N_TICKS, CHANGE_AT,
                  WET, SPECIAL)


@pytest.fixture(scope='module')
def mcap_file(run: Run) -> Path:
    assert (run.bag / 'metadata.yaml').is_file(), 'bag not closed (no metadata.yaml)'
    files = sorted(run.bag.glob('*.mcap'))
    assert len(files) == 1
    return files[0]


# --- the live run itself ------------------------------------------------------------------

def test_live_wrenches_follow_the_live_change(run: Run) -> None:
    for w in WHEELS:
        valid = [k for k in range(N_TICKS) if (k, w) not in INVALID]
        assert sorted(run.live[w]) == valid
        for tick in valid:
            v = run.inputs[w][tick]
            params = DRY if tick < CHANGE_AT else WET_PARAMS
            r = evaluate_brush(params, vx=v['speed'], slip=v['slip'], alpha=v['alpha'],
                               fz=v['fz'])
            got = force(run.live[w][tick])
            assert (got[0], got[1], got[5]) == (float(r.fx), float(r.fy), float(r.mz)), \
                (w, tick)
            assert got[2] == max(v['fz'], 0.0)
    airborne = force(run.live['rr'][110])
    assert airborne == (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert 'parameters set: brush.mu_x0=0.7, brush.mu_y0=0.65' in run.node_stderr


# --- the recording, three readers ----------------------------------------------------------

def test_bag_holds_every_input_and_every_live_wrench(run: Run, mcap_file: Path) -> None:
    with open_bag(run.bag) as bag:
        assert not bag.truncated and not bag.warnings
        for (w, name), values in run.sent.items():
            topic = f'{run.ns}/{w}/{name}'
            assert bag.topics[topic].msg_type == 'std_msgs/msg/Float64'
            got = [deserialize_message(m.data, Float64).data for m in bag.messages([topic])]
            # the warm-up ticks come first, then exactly what the test sent
            assert len(got) >= len(values)
            tail = got[len(got) - len(values):]
            assert all(same(a, b) for a, b in zip(tail, values, strict=True)), topic
        fz_times = {w: [m.log_time_ns for m in bag.messages([f'{run.ns}/{w}/fz'])]
                    [-N_TICKS:] for w in WHEELS}
        for w in WHEELS:
            topic = f'{run.ns}/{w}/wrench'
            recorded = {}
            for m in bag.messages([topic]):
                msg = deserialize_message(m.data, WrenchStamped)
                recorded[stamp_ns(msg)] = force(msg)
                assert m.log_time_ns == stamp_ns(msg)
            for tick, msg in run.live[w].items():
                # a wrench's stamp is the receive time of the input that completed its tick
                assert stamp_ns(msg) == fz_times[w][tick]
                assert recorded[stamp_ns(msg)] == force(msg)
            first = min(stamp_ns(m) for m in run.live[w].values())
            assert sorted(s for s in recorded if s >= first) == sorted(
                stamp_ns(m) for m in run.live[w].values())


def test_mcap_ros2_reader_agrees(run: Run, mcap_file: Path) -> None:
    values: dict[str, list[float]] = defaultdict(list)
    wrenches: dict[str, dict[int, tuple[float, ...]]] = defaultdict(dict)
    events = []
    for item in read_ros2_messages(str(mcap_file)):
        topic = item.channel.topic
        if topic == '/parameter_events':
            events.append(item.ros_msg)
        elif topic.endswith('/wrench'):
            wrenches[topic][stamp_ns(item.ros_msg)] = force(item.ros_msg)
        elif topic.rsplit('/', 1)[-1] in INPUTS:
            values[topic].append(item.ros_msg.data)
    _check_inputs_and_wrenches(run, values, wrenches)
    # /parameter_events: the snapshot at start (every brush.* value), then the live change
    assert len(events) == 2
    snapshot, change = events
    node = f'{run.ns}/tyre_node'
    assert snapshot.node == node and change.node == node
    assert not snapshot.changed_parameters and not change.new_parameters
    start = {p.name: param_value(p.value) for p in snapshot.new_parameters}
    for spec in BRUSH_SCHEMA:
        assert start[BRUSH_PREFIX + spec.name] == getattr(DRY, spec.name), spec.name
    assert start['record.path'] == str(run.bag) and start['qos.reliability'] == 'reliable'
    assert start['model'] == 'brush'
    assert {p.name: param_value(p.value) for p in change.changed_parameters} == WET
    t_change = change.stamp.sec * 1_000_000_000 + change.stamp.nanosec
    assert max(stamp_ns(run.live[w][CHANGE_AT - 1]) for w in WHEELS) < t_change < min(
        stamp_ns(run.live[w][CHANGE_AT]) for w in WHEELS)


def _check_inputs_and_wrenches(run: Run, values: dict[str, list[float]],
                               wrenches: dict[str, dict[int, tuple[float, ...]]]) -> None:
    """What a reader decoded: every input the test sent, every wrench received live."""
    for (w, name), sent in run.sent.items():
        got = values[f'{run.ns}/{w}/{name}']
        assert all(same(a, b) for a, b in zip(got[len(got) - len(sent):], sent, strict=True))
    for w in WHEELS:
        for msg in run.live[w].values():
            assert wrenches[f'{run.ns}/{w}/wrench'][stamp_ns(msg)] == force(msg)


def test_rosbags_reader_agrees(run: Run) -> None:
    values: dict[str, list[float]] = defaultdict(list)
    wrenches: dict[str, dict[int, tuple[float, ...]]] = defaultdict(dict)
    with AnyReader([run.bag]) as reader:
        topics = {c.topic for c in reader.connections}
        assert '/parameter_events' in topics
        conns = [c for c in reader.connections if c.topic != '/parameter_events'
                 and (c.topic.endswith('/wrench') or c.topic.rsplit('/', 1)[-1] in INPUTS)]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic.endswith('/wrench'):
                wrenches[conn.topic][stamp_ns(msg)] = force(msg)
            else:
                values[conn.topic].append(msg.data)
    _check_inputs_and_wrenches(run, values, wrenches)


# --- offline replay --------------------------------------------------------------------------

def test_run_replay_reproduces_the_recording_exactly(run: Run, tmp_path: Path) -> None:
    with open_bag(run.bag) as bag:
        layout = resolve(bag)
        assert layout.namespace == run.ns and set(WHEELS) <= set(layout.wheels)
        replay = run_replay(bag, layout)
        comparison = compare_with_recorded(bag, replay)
        recorded = {w: recorded_wrenches(bag, f'{run.ns}/{w}/wrench') for w in WHEELS}
        raw_recorded = {w: [bytes(m.data) for m in bag.messages([f'{run.ns}/{w}/wrench'])]
                        for w in WHEELS}
    assert comparison.identical, comparison.text()
    assert replay.recorded_parameters
    for w in WHEELS:
        data = replay.wheels[w]
        status = data.column('status')
        ok = status == Status.OK
        stamps, values = recorded[w]
        assert stamps.size == int(ok.sum()) > len(run.live[w]) - 1
        assert data.t_ns[ok].tolist() == stamps.tolist()     # same stamps, same order
        mine = np.column_stack([data.column('fx')[ok], data.column('fy')[ok],
                                np.maximum(data.inputs['fz'][ok], 0.0), data.column('mx')[ok],
                                data.column('my')[ok], data.column('mz')[ok]])
        assert np.array_equal(mine, values)                  # same float64, bit for bit
        # the invalid samples: computed in both, published in neither
        n_invalid = sum(1 for k, ww in INVALID if ww == w)
        assert int((~ok).sum()) == n_invalid
        assert not set(data.t_ns[~ok].tolist()) & set(stamps.tolist())
        # the segment boundary is where the live change happened
        index = {int(s): i for i, s in enumerate(data.t_ns.tolist())}
        for tick, msg in run.live[w].items():
            assert data.segment[index[stamp_ns(msg)]] == (0 if tick < CHANGE_AT else 1)
    assert len(replay.segments) == 2
    seg = replay.segments[1]
    assert seg.changed == tuple(WET)
    assert seg.values['brush.mu_x0'] == 0.7 and seg.values['brush.mu_y0'] == 0.65
    assert max(stamp_ns(run.live[w][CHANGE_AT - 1]) for w in WHEELS) < seg.t_ns < min(
        stamp_ns(run.live[w][CHANGE_AT]) for w in WHEELS)
    # the replay's own bag decodes to the very messages the node published (same size;
    # not byte for byte: rclpy leaves CDR padding bytes uninitialised, the replay zeroes them)
    write_bag(replay, tmp_path / 'out')
    with open_bag(tmp_path / 'out') as out:
        for w in WHEELS:
            mine_raw = [bytes(m.data) for m in out.messages([f'{run.ns}/{w}/wrench'])]
            assert [len(r) for r in mine_raw] == [len(r) for r in raw_recorded[w]]
            assert [decoded(r) for r in mine_raw] == [decoded(r) for r in raw_recorded[w]]


def test_cli_replay_compare_passes_then_fails_with_an_override(run: Run,
                                                               tmp_path: Path) -> None:
    ok = cli('replay', str(run.bag), '--out', str(tmp_path / 'same'), '--compare',
             '--csv', str(tmp_path / 'same.csv'))
    assert ok.returncode == 0, ok.stderr
    assert 'replay reproduces the recorded wrenches exactly' in ok.stderr
    assert '2 parameter segment(s)' in ok.stderr
    assert '2 invalid sample(s)' in ok.stderr and 'Traceback' not in ok.stderr
    assert (tmp_path / 'same' / 'metadata.yaml').is_file()
    rows = (tmp_path / 'same.csv').read_text().splitlines()
    assert len(rows) > 1 + len(WHEELS) * (N_TICKS - 1)
    bad = cli('replay', str(run.bag), '--out', str(tmp_path / 'other'), '--compare',
              '--set', 'mu_x0=0.5')
    assert bad.returncode == 1, bad.stderr
    assert 'replay differs from the recording' in bad.stderr and 'Traceback' not in bad.stderr


# --- a live switch to the Magic Formula ------------------------------------------------------

def test_live_switch_to_magic_formula_replays_exactly(tmp_path: Path) -> None:
    change = {'model': 'magic_formula', 'magic_formula.tir_file': str(TIR)}
    mf = record(tmp_path, '/test_rec_mf', 60, 30, change, {})
    with open_bag(mf.bag) as bag:
        replay = run_replay(bag, resolve(bag))
        comparison = compare_with_recorded(bag, replay)
    assert comparison.identical, comparison.text()
    assert [s.model.kind for s in replay.segments] == ['brush', 'magic_formula']
    for w in WHEELS:
        data = replay.wheels[w]
        assert data.t_ns.size >= 60 and (data.column('status') == Status.OK).all()
        index = {int(s): i for i, s in enumerate(data.t_ns.tolist())}
        for tick, msg in mf.live[w].items():
            i = index[stamp_ns(msg)]
            assert data.segment[i] == (0 if tick < 30 else 1)
            assert data.column('fx')[i] == msg.wrench.force.x
    # the Magic Formula gives other forces than the brush for the same inputs
    v = mf.inputs['fl'][45]
    brush = evaluate_brush(DRY, vx=v['speed'], slip=v['slip'], alpha=v['alpha'], fz=v['fz'])
    assert mf.live['fl'][45].wrench.force.x != float(brush.fx)


# --- SIGKILL: no metadata.yaml, the flushed chunks still replay ------------------------------

def test_sigkill_recording_still_replays(tmp_path: Path) -> None:
    ns = '/test_rec_kill'
    bag_dir = tmp_path / 'killed'
    proc = start_recording_node(tmp_path, ns, bag_dir)
    t = Tester('tester_kill')
    try:
        t.publishers(ns, WHEELS)
        t.listen(ns, WHEELS)
        t.wait_discovery()
        t.warm_up(WHEELS)
        _, _, live = drive(t, ns, 60, None, {}, {})
        last = {w: stamp_ns(live[w][59]) for w in WHEELS}

        def flushed() -> bool:
            # the writer writes a chunk out at least once a second: wait until every live
            # wrench is on disk (a bounded wait on a condition, read as a truncated file)
            files = list(bag_dir.glob('*.mcap'))
            if not files:
                return False
            with open_bag(files[0]) as partial:
                stamps = {w: recorded_wrenches(partial, f'{ns}/{w}/wrench')[0]
                          for w in WHEELS}
            return all(stamps[w].size and int(stamps[w][-1]) == last[w] for w in WHEELS)
        assert t.spin_until(flushed, 20.0), 'the recording was never flushed'
    finally:
        proc.kill()      # SIGKILL: the recorder gets no chance to close the bag
        t.close()
    assert proc.proc.returncode == -signal.SIGKILL
    assert not (bag_dir / 'metadata.yaml').exists()
    with open_bag(bag_dir) as bag:
        assert bag.truncated or bag.warnings
        assert bag.warnings
        replay = run_replay(bag, resolve(bag))
        comparison = compare_with_recorded(bag, replay)
    assert comparison.identical, comparison.text()
    for w in WHEELS:
        cmp = next(c for c in comparison.wheels if c.wheel == w)
        assert cmp.recorded >= 60
    out = cli('replay', str(bag_dir), '--out', str(tmp_path / 'out'), '--compare')
    assert out.returncode == 0, out.stderr
    assert 'Traceback' not in out.stderr
    assert 'tyre-ros replay: warning:' in out.stderr and 'wheel samples' in out.stderr


# --- tyre dynamics: a live switch to relaxation and a reset, replayed bit for bit -----------

def step_inputs(tick: int, i: int) -> dict[str, float]:
    """Steps of slip angle and slip every few ticks, at a low speed (long lag in time)."""
    return {'speed': 6.0 + i, 'slip': 0.04 if (tick // 13) % 2 else 0.0,
            'alpha': 0.06 if (tick // 10) % 2 else -0.02, 'fz': 3500.0 + 300.0 * i}


def test_live_relaxation_with_switch_and_reset_replays_exactly(tmp_path: Path) -> None:
    """A steady start, a live switch to relaxation, a reset_dynamics call, then a live
    switch to the Magic Formula (its own sigmas), all replayed bit for bit."""
    pytest.importorskip('tyre_ros.core.transient')
    from std_srvs.srv import Trigger
    ns, n_ticks, switch_at, reset_at, mf_at = '/test_rec_dyn', 90, 20, 50, 70
    bag_dir = tmp_path / 'dyn'
    proc = start_recording_node(tmp_path, ns, bag_dir)
    t = Tester('tester_dyn')
    live: dict[str, dict[int, Any]] = {w: {} for w in WHEELS}
    inputs: dict[str, list[dict[str, float]]] = defaultdict(list)
    try:
        t.publishers(ns, WHEELS)
        t.listen(ns, WHEELS)
        t.wait_discovery()
        t.warm_up(WHEELS)
        params = AsyncParameterClient(t.node, f'{ns}/tyre_node')
        reset = t.node.create_client(Trigger, f'{ns}/tyre_node/reset_dynamics')
        assert t.spin_until(lambda: params.services_are_ready()
                            and reset.service_is_ready(), 20.0), 'no services'
        for tick in range(n_ticks):
            if tick == switch_at:
                future = params.set_parameters([Parameter('dynamics', value='relaxation')])
                assert t.spin_until(future.done, 15.0)
                (result,) = future.result().results
                assert result.successful, result.reason
            if tick == reset_at:
                future = reset.call_async(Trigger.Request())
                assert t.spin_until(future.done, 15.0)
                assert future.result().success
            if tick == mf_at:   # the Magic Formula's own relaxation lengths from here on
                future = params.set_parameters_atomically([
                    Parameter('magic_formula.tir_file', value=str(TIR)),
                    Parameter('model', value='magic_formula')])
                assert t.spin_until(future.done, 15.0)
                assert future.result().result.successful, future.result().result.reason
            want = {w: len(t.wrenches[w]) + 1 for w in WHEELS}
            for i, w in enumerate(WHEELS):
                values = step_inputs(tick, i)
                t.send(w, values)
                inputs[w].append(values)
            assert t.spin_until(lambda want=want: all(len(t.wrenches[w]) >= want[w]
                                                      for w in WHEELS), 15.0), tick
            for w in WHEELS:
                live[w][tick] = t.wrenches[w][-1]
    except BaseException:
        proc.kill()
        raise
    finally:
        t.close()
    assert proc.stop(signal.SIGINT) == 0, proc.stderr()
    assert 'Traceback' not in proc.stderr()

    def steady(w: str, tick: int) -> tuple[float, ...]:
        v = inputs[w][tick]
        r = evaluate_brush(DRY, vx=v['speed'], slip=v['slip'], alpha=v['alpha'], fz=v['fz'])
        return (float(r.fx), float(r.fy), float(r.mz))

    for w in WHEELS:
        for tick in (0, switch_at - 1, switch_at, reset_at):   # steady, or from steady
            got = force(live[w][tick])
            assert np.allclose((got[0], got[1], got[5]), steady(w, tick), rtol=1e-12,
                               atol=1e-9), (w, tick)
        for step_tick in (switch_at + 10, reset_at + 10):      # just after a step: it lags
            # (in one of its first ticks: a stall longer than input_timeout restarts steady)
            assert any(abs(force(live[w][tick])[1] - steady(w, tick)[1]) > 1.0
                       for tick in range(step_tick, step_tick + 4)), (w, step_tick)
    with open_bag(bag_dir) as bag:
        replay = run_replay(bag, resolve(bag))
        comparison = compare_with_recorded(bag, replay)
        steady_replay = compare_with_recorded(
            bag, run_replay(bag, resolve(bag), overrides={'dynamics': 'steady'}))
    assert comparison.identical, comparison.text()
    assert not steady_replay.identical
    assert [s.values['dynamics'] for s in replay.segments] == [
        'steady', 'relaxation', 'relaxation']
    assert [s.model.kind for s in replay.segments] == ['brush', 'brush', 'magic_formula']
    assert any('1 reset_dynamics call(s)' in note for note in replay.notes), replay.notes
    for w in WHEELS:
        data = replay.wheels[w]
        index = {int(s): i for i, s in enumerate(data.t_ns.tolist())}
        for tick, msg in live[w].items():
            i = index[stamp_ns(msg)]
            assert data.segment[i] == (0 if tick < switch_at else 1 if tick < mf_at else 2)
            assert data.column('fy')[i] == msg.wrench.force.y            # bit for bit
        alpha_t = data.column('alpha_transient')
        assert np.isnan(alpha_t[data.segment == 0]).all()
        assert np.isfinite(alpha_t[data.segment >= 1]).all()
        sigma_y = data.column('sigma_y')
        assert (sigma_y[data.segment >= 1] > 0.0).all()
        assert not set(sigma_y[data.segment == 1]) & set(sigma_y[data.segment == 2])  # MF's own
    out = cli('replay', str(bag_dir), '--out', str(tmp_path / 'out'), '--compare')
    assert out.returncode == 0, out.stderr
    assert 'replay reproduces the recorded wrenches exactly' in out.stderr


def test_replay_with_dynamics_relaxation_lags_a_steady_recording(run: Run,
                                                                 tmp_path: Path) -> None:
    """``--dynamics relaxation`` on a steady recording: each wheel starts from its steady
    force, then the transient slips follow the closed form over the recorded dt."""
    pytest.importorskip('tyre_ros.core.transient')
    with open_bag(run.bag) as bag:
        steady = run_replay(bag, resolve(bag))
        dyn = run_replay(bag, resolve(bag), overrides={'dynamics': 'relaxation'})
    assert [s.values['dynamics'] for s in dyn.segments] == ['relaxation', 'relaxation']
    for w in WHEELS:
        a, b = steady.wheels[w], dyn.wheels[w]
        assert a.t_ns.tolist() == b.t_ns.tolist()
        ok = np.flatnonzero(b.column('status') == Status.OK)
        first = ok[0]
        assert math.isclose(b.column('fy')[first], a.column('fy')[first], rel_tol=1e-12)
        assert not np.allclose(b.column('fy')[ok], a.column('fy')[ok], rtol=1e-6)
        kappa, alpha = b.column('slip_transient'), b.column('alpha_transient')
        sigma_x, sigma_y = b.column('sigma_x'), b.column('sigma_y')
        speed, slip, alpha_in = b.inputs['speed'], b.inputs['slip'], b.inputs['alpha']
        checked = 0
        for prev, i in zip(ok[:-1], ok[1:], strict=True):
            dt = (int(b.t_ns[i]) - int(b.t_ns[prev])) * 1e-9
            if dt > dyn.segments[0].values['input_timeout'] or min(
                    b.inputs['fz'][prev], b.inputs['fz'][i]) <= 0.0:   # gap, airborne
                continue
            x = abs(speed[i]) * dt
            want_k = slip[i] + (kappa[prev] - slip[i]) * math.exp(-x / sigma_x[i])
            want_t = math.tan(alpha_in[i]) + (math.tan(alpha[prev]) - math.tan(alpha_in[i])
                                              ) * math.exp(-x / sigma_y[i])
            assert math.isclose(kappa[i], want_k, rel_tol=1e-12, abs_tol=1e-15), (w, i)
            assert math.isclose(math.tan(alpha[i]), want_t, rel_tol=1e-12,
                                abs_tol=1e-15), (w, i)
            checked += 1
        assert checked > 100
    rc = cli('replay', str(run.bag), '--out', str(tmp_path / 'dyn'), '--dynamics',
             'relaxation', '--compare', '--csv', str(tmp_path / 'dyn.csv'))
    assert rc.returncode == 1 and 'replay differs from the recording' in rc.stderr, rc.stderr
    header = (tmp_path / 'dyn.csv').read_text().splitlines()[0].split(',')
    assert {'slip_transient', 'alpha_transient', 'sigma_x', 'sigma_y'} <= set(header)
