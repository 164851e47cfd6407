"""The streaming replay (``replay.stream``) = the whole-bag replay, message by message.

Each run is compared with ``engine.run_replay`` + ``fast_output.write_bag`` on the same bag:
every output topic holds the same messages (log time and CDR bytes) in the same order. The
windows are made small so that a run crosses many window boundaries."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_replay_columnar import _messy_bag

from tyre_ros.bag import BagWriter, open_bag
from tyre_ros.replay.engine import run_replay
from tyre_ros.replay.fast_output import write_bag
from tyre_ros.replay.inputs import resolve
from tyre_ros.replay.stream import stream_replay

TIR = str(Path(__file__).resolve().parents[1] / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir')


def _by_topic(path):
    out: dict[str, list[tuple[int, bytes]]] = {}
    with open_bag(path) as bag:
        for m in bag.messages():
            out.setdefault(m.topic, []).append((m.log_time_ns, bytes(m.data)))
    return out


def _both(rec, tmp_path, *, maps=(), window_events=37, patches=None, exact=True, **overrides):
    with open_bag(rec) as bag:
        layout = resolve(bag, list(maps))
        report = stream_replay(bag, layout, tmp_path / 'stream', overrides=overrides,
                               exact=exact, patches=patches, window_events=window_events)
    with open_bag(rec) as bag:
        replay = run_replay(bag, resolve(bag, list(maps)), overrides=overrides, exact=exact)
    counts = write_bag(replay, tmp_path / 'whole', patches=patches)
    return report, replay, counts


def _check(report, replay, counts, tmp_path) -> None:
    assert report is not None
    a, b = _by_topic(tmp_path / 'stream'), _by_topic(tmp_path / 'whole')
    assert a.keys() == b.keys()
    for topic in b:
        assert a[topic] == b[topic], topic
    assert report.counts == counts
    assert report.samples == replay.samples
    assert report.windows > 1


@pytest.mark.parametrize('policy', ['all_inputs', 'any_input'])
@pytest.mark.parametrize('seed,camber,timeout,exact', [(1, True, 0.5, True),
                                                        (2, False, 0.012, True),
                                                        (3, True, 0.012, False)])
def test_stream_equals_the_whole_bag_replay(tmp_path, policy, seed, camber, timeout,
                                            exact) -> None:
    _messy_bag(tmp_path / 'rec', seed, camber)
    report, replay, counts = _both(tmp_path / 'rec', tmp_path, exact=exact,
                                   publish_on=policy, input_timeout=timeout)
    assert replay.samples > 100
    _check(report, replay, counts, tmp_path)


@pytest.mark.parametrize('patches', [0, 3])
def test_stream_patches_none_and_every_n(tmp_path, patches) -> None:
    _messy_bag(tmp_path / 'rec', 5, True)
    report, replay, counts = _both(tmp_path / 'rec', tmp_path, patches=patches,
                                   window_events=1)
    _check(report, replay, counts, tmp_path)


def test_stream_with_a_constant_and_own_timeouts(tmp_path) -> None:
    _messy_bag(tmp_path / 'rec', 7, True)
    overrides = {'timeout.camber': 0.0, 'timeout.slip': 0.05}
    report, replay, counts = _both(tmp_path / 'rec', tmp_path, maps=['rr.fz=4100'],
                                   **overrides)
    _check(report, replay, counts, tmp_path)


def test_stream_magic_formula(tmp_path) -> None:
    _messy_bag(tmp_path / 'rec', 8, True)
    report, replay, counts = _both(tmp_path / 'rec', tmp_path, window_events=101,
                                   **{'model': 'magic_formula',
                                      'magic_formula.tir_file': TIR})
    _check(report, replay, counts, tmp_path)


@pytest.mark.parametrize('model', ['brush', 'magic_formula'])
def test_stream_dynamics_relaxation(tmp_path, model) -> None:
    _messy_bag(tmp_path / 'rec', 9, True)
    mf = {'magic_formula.tir_file': TIR} if model == 'magic_formula' else {}
    report, replay, counts = _both(tmp_path / 'rec', tmp_path, window_events=53,
                                   dynamics='relaxation', model=model, **mf)
    _check(report, replay, counts, tmp_path)


def test_stream_window_size_does_not_matter(tmp_path) -> None:
    _messy_bag(tmp_path / 'rec', 10, True)
    outs = []
    for k, events in enumerate((1, 64, 1 << 20)):
        with open_bag(tmp_path / 'rec') as bag:
            stream_replay(bag, resolve(bag), tmp_path / f's{k}', window_events=events)
        outs.append(_by_topic(tmp_path / f's{k}'))
    assert outs[0] == outs[1] == outs[2]


def _float64(value: float) -> bytes:
    return b'\x00\x01\x00\x00' + np.float64(value).tobytes()


def test_runs_that_need_the_whole_bag_write_nothing(tmp_path) -> None:
    """timer, and a live parameter change, go to run_replay: None, nothing written."""
    _messy_bag(tmp_path / 'rec', 11, False)
    with open_bag(tmp_path / 'rec') as bag:
        assert stream_replay(bag, resolve(bag), tmp_path / 'o1',
                             overrides={'publish_on': 'timer'}) is None
    assert not (tmp_path / 'o1').exists()
    # a recording with a live change: a parameter snapshot, inputs, then a change
    from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterType, ParameterValue
    from rclpy.serialization import serialize_message

    def event(t_ns: int, value: float) -> bytes:
        msg = ParameterEvent()
        msg.node = '/veh/tyre_node'
        p = Parameter(name='brush.mu_x0')
        p.value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
        msg.new_parameters = [p]
        return serialize_message(msg)

    t0 = 1_700_000_000_000_000_000
    with BagWriter(tmp_path / 'live') as w:
        w.add_topic('/parameter_events', 'rcl_interfaces/msg/ParameterEvent')
        for n in ('speed', 'slip', 'alpha', 'fz'):
            w.add_topic(f'/veh/fl/{n}', 'std_msgs/msg/Float64')
        w.write('/parameter_events', event(t0, 1.0), t0)
        for i in range(1, 50):
            for n, v in (('speed', 10.0), ('slip', 0.01 * i), ('alpha', 0.01), ('fz', 4e3)):
                w.write(f'/veh/fl/{n}', _float64(v), t0 + i * 10_000_000)
            if i == 25:
                w.write('/parameter_events', event(t0 + i * 10_000_001, 0.9),
                        t0 + i * 10_000_001)
    with open_bag(tmp_path / 'live') as bag:
        assert stream_replay(bag, resolve(bag), tmp_path / 'o2') is None
    assert not (tmp_path / 'o2').exists()
    # only the snapshot: streamed, with the recorded parameters
    with BagWriter(tmp_path / 'snap') as w:
        w.add_topic('/parameter_events', 'rcl_interfaces/msg/ParameterEvent')
        for n in ('speed', 'slip', 'alpha', 'fz'):
            w.add_topic(f'/veh/fl/{n}', 'std_msgs/msg/Float64')
        w.write('/parameter_events', event(t0, 0.9), t0)
        for i in range(1, 50):
            for n, v in (('speed', 10.0), ('slip', 0.01 * i), ('alpha', 0.01), ('fz', 4e3)):
                w.write(f'/veh/fl/{n}', _float64(v), t0 + i * 10_000_000)
    report, replay, counts = _both(tmp_path / 'snap', tmp_path, window_events=8)
    _check(report, replay, counts, tmp_path)
    assert replay.segments[0].values['brush.mu_x0'] == 0.9


def test_tool_streams_and_reports(tmp_path, capsys) -> None:
    from tyre_ros.cli import main
    _messy_bag(tmp_path / 'rec', 12, True)
    assert main(['replay', str(tmp_path / 'rec'), '--out', str(tmp_path / 'out')]) == 0
    err = capsys.readouterr().err
    assert 'streamed in' in err and '/veh/fl/wrench' in err
    # --csv needs every sample at once: the whole-bag path, the same wrenches
    assert main(['replay', str(tmp_path / 'rec'), '--out', str(tmp_path / 'out2'),
                 '--csv', str(tmp_path / 'x.csv')]) == 0
    assert 'streamed in' not in capsys.readouterr().err
    assert _by_topic(tmp_path / 'out') == _by_topic(tmp_path / 'out2')


def test_stream_reproduces_a_node_recording_bit_for_bit(tmp_path) -> None:
    """A real node's recording (no live change: the streamed path) replays to the wrenches
    the node published, float64 for float64, and to the whole-bag replay's messages."""
    pytest.importorskip('rclpy')
    import test_record_replay as rr

    from tyre_ros.replay.compare import recorded_wrenches
    run = rr.record(tmp_path, '/test_stream_rec', 60, None, {}, {(20, 'fl'): {'slip': -2.0}})
    with open_bag(run.bag) as bag:
        layout = resolve(bag)
        report = stream_replay(bag, layout, tmp_path / 'stream', window_events=29)
        recorded = {w: recorded_wrenches(bag, f'{run.ns}/{w}/wrench') for w in rr.WHEELS}
    assert report is not None and report.windows > 1 and report.invalid == 1
    with open_bag(tmp_path / 'stream') as out:
        for w in rr.WHEELS:
            mine = recorded_wrenches(out, f'{run.ns}/{w}/wrench')
            assert mine[0].size == recorded[w][0].size > 50
            assert mine[0].tolist() == recorded[w][0].tolist()
            assert np.array_equal(mine[1], recorded[w][1])     # bit for bit
    with open_bag(run.bag) as bag:
        replay = run_replay(bag, resolve(bag))
    write_bag(replay, tmp_path / 'whole')
    assert _by_topic(tmp_path / 'stream') == _by_topic(tmp_path / 'whole')


def test_stream_warns_as_the_whole_bag_replay(tmp_path) -> None:
    """A mapped series outside its plausible range: the same warnings, counted over every
    window (running ranges) as over the whole run."""
    from tyre_ros.replay.inputs import plausibility_warnings
    _messy_bag(tmp_path / 'rec', 8, False)
    maps = ['fl.slip=/veh/fl/slip*10', 'rr.fz=/veh/rr/fz*-1']
    report, replay, counts = _both(tmp_path / 'rec', tmp_path, maps=maps)
    _check(report, replay, counts, tmp_path)
    expected = plausibility_warnings(replay.layout, {
        (w, n): v for w, data in replay.wheels.items() for n, v in data.inputs.items()})
    assert len(expected) == 2, expected
    assert report.warnings == expected


def test_exact_magic_formula_where_the_scalar_path_raises(tmp_path) -> None:
    """A Magic Formula sample whose scalar path raises: the node computed it alone (its
    call of one sample went to numpy's path); the exact replay does the same for it and
    keeps the scalar path's bits for the others (a window at once would give numpy's bits
    to all)."""
    from tyre_ros.node.ros_params import ModelBuilder
    from tyre_ros.replay.engine import evaluate_exact, node_defaults
    tir = tmp_path / 'raising.tir'   # exp(PKX3 dfz) overflows in Python at large loads
    tir.write_text('\n'.join('PKX3 = 3' if line.split('=')[0].strip() == 'PKX3' else line
                             for line in Path(TIR).read_text().splitlines()) + '\n')
    values = {**node_defaults(), 'model': 'magic_formula', 'magic_formula.tir_file': str(tir)}
    model = ModelBuilder().candidate(values, changed=['magic_formula.tir_file'])
    rng = np.random.default_rng(4)
    n = 300
    cols = {'speed': rng.uniform(5, 30, n), 'slip': rng.uniform(-0.2, 0.2, n),
            'alpha': rng.uniform(-0.1, 0.1, n), 'fz': rng.uniform(2000, 6000, n),
            'camber': np.where(rng.random(n) < 0.5, 0.0, rng.uniform(-0.05, 0.05, n))}
    cols['fz'][[3, 150, 151, 299]] = 1e6
    got = evaluate_exact(model, cols, True)
    names = ('fx', 'fy', 'mz', 'mx', 'my', 'status')
    node = [model.evaluate(vx=cols['speed'][i:i + 1], slip=cols['slip'][i:i + 1],
                           alpha=cols['alpha'][i:i + 1], fz=cols['fz'][i:i + 1],
                           camber=cols['camber'][i:i + 1], path='scalar') for i in range(n)]
    for name in names:
        want = np.concatenate([np.asarray(getattr(r, name)) for r in node])
        assert np.asarray(getattr(got, name)).tobytes() == want.tobytes(), name
    whole = model.evaluate(vx=cols['speed'], slip=cols['slip'], alpha=cols['alpha'],
                           fz=cols['fz'], camber=cols['camber'], path='scalar')
    assert np.asarray(whole.fx).tobytes() != np.asarray(got.fx).tobytes()   # the case is real
