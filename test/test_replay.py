"""Offline replay through real bag files: synthetic recordings in tyre_node's layout, the
reference bags through --map, outputs read back by independent readers."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import given, settings

pytest.importorskip('rclpy')
from mcap_ros2.reader import read_ros2_messages  # noqa: E402
from rcl_interfaces.msg import ParameterEvent  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from tyre_ros.bag import BagError, BagWriter, open_bag  # noqa: E402
from tyre_ros.cli import main  # noqa: E402
from tyre_ros.core import BrushParams, evaluate_brush  # noqa: E402
from tyre_ros.replay.engine import run_replay  # noqa: E402
from tyre_ros.replay.inputs import resolve  # noqa: E402
from tyre_ros.replay.output import write_bag, write_csv  # noqa: E402

REFBAGS = Path(__file__).resolve().parents[1].parent / 'shared' / 'refdata' / 'bags'
T0 = 1_700_000_000_000_000_000
TICK = 10_000_000
NS = '/veh'


def _event(node: str, values: dict[str, object], new: bool) -> bytes:
    msg = ParameterEvent()
    msg.node = node
    params = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
    if new:
        msg.new_parameters = params
    else:
        msg.changed_parameters = params
    return serialize_message(msg)


def _states(n: int) -> dict[str, dict[str, np.ndarray]]:
    rng = np.random.default_rng(1)
    return {w: {'speed': rng.uniform(5, 30, n), 'slip': rng.uniform(-0.3, 0.2, n),
                'alpha': rng.uniform(-0.1, 0.1, n), 'fz': rng.uniform(2000, 6000, n)}
            for w in ('fl', 'rr')}


def write_recording(path: Path, n: int = 120, change_at: int = 60,
                    snapshot: dict[str, object] | None = None) -> dict[str, dict]:
    """A bag laid out as tyre_node records: inputs, a parameter snapshot and one change."""
    states = _states(n)
    with BagWriter(path, chunk_size=4096) as writer:
        writer.add_topic('/parameter_events', 'rcl_interfaces/msg/ParameterEvent')
        for wheel in states:
            for name in states[wheel]:
                writer.add_topic(f'{NS}/{wheel}/{name}', 'std_msgs/msg/Float64')
        writer.write('/parameter_events', _event('/veh/tyre_node', snapshot or {
            'brush.mu_x0': 1.0, 'publish_on': 'all_inputs', 'input_timeout': 0.5}, True), T0)
        for i in range(n):
            t = T0 + (i + 1) * TICK
            if i == change_at:
                writer.write('/parameter_events', _event('/veh/tyre_node', {
                    'brush.mu_x0': 0.6, 'brush.mu_y0': 0.5}, False), t - 1)
            for wheel, inputs in states.items():
                for k, (name, values) in enumerate(inputs.items()):
                    writer.write(f'{NS}/{wheel}/{name}',
                                 serialize_message(Float64(data=float(values[i]))), t + k)
    return states


def test_replay_follows_recorded_parameters_exactly(tmp_path: Path) -> None:
    states = write_recording(tmp_path / 'rec')
    with open_bag(tmp_path / 'rec') as bag:
        layout = resolve(bag)
        assert layout.namespace == NS and layout.wheels == ('fl', 'rr')
        replay = run_replay(bag, layout)
    assert len(replay.segments) == 2 and replay.recorded_parameters
    dry, wet = BrushParams(), BrushParams(mu_x0=0.6, mu_y0=0.5)
    for wheel, inputs in states.items():
        w = replay.wheels[wheel]
        assert w.t_ns.size == 120                     # exactly one computation per tick
        assert list(w.segment) == [0] * 60 + [1] * 60
        for i in range(120):
            params = dry if i < 60 else wet
            one = evaluate_brush(params, vx=inputs['speed'][i:i + 1],
                                 slip=inputs['slip'][i:i + 1],
                                 alpha=inputs['alpha'][i:i + 1], fz=inputs['fz'][i:i + 1])
            assert w.column('fx')[i] == one.fx[0] and w.column('mz')[i] == one.mz[0]
        # the decision time is the receive time of the tick's last input (fz)
        assert w.t_ns[0] == T0 + TICK + 3


def test_overrides_and_ignoring_recorded_parameters(tmp_path: Path) -> None:
    states = write_recording(tmp_path / 'rec')
    with open_bag(tmp_path / 'rec') as bag:
        layout = resolve(bag)
        mine = run_replay(bag, layout, overrides={'brush.mu_x0': 0.8})
        ignored = run_replay(bag, layout, use_recorded=False)
    fl = states['fl']
    want = evaluate_brush(BrushParams(mu_x0=0.8, mu_y0=0.5), vx=fl['speed'][-1:],
                          slip=fl['slip'][-1:], alpha=fl['alpha'][-1:], fz=fl['fz'][-1:])
    assert mine.wheels['fl'].column('fx')[-1] == want.fx[0]   # override wins after the change
    assert len(ignored.segments) == 1 and not ignored.recorded_parameters


def test_output_bag_and_csv_read_back(tmp_path: Path) -> None:
    write_recording(tmp_path / 'rec', n=40, change_at=20)
    with open_bag(tmp_path / 'rec') as bag:
        replay = run_replay(bag, resolve(bag))
    counts = write_bag(replay, tmp_path / 'out')
    assert counts == {f'{NS}/fl/wrench': 40, f'{NS}/fl/patch': 40, f'{NS}/rr/wrench': 40,
                      f'{NS}/rr/patch': 40}
    mcap = next((tmp_path / 'out').glob('*.mcap'))
    fl = replay.wheels['fl']
    wrenches = [m for m in read_ros2_messages(str(mcap)) if m.channel.topic == f'{NS}/fl/wrench']
    assert [m.ros_msg.wrench.force.x for m in wrenches] == list(fl.column('fx'))
    assert [m.ros_msg.wrench.torque.z for m in wrenches] == list(fl.column('mz'))
    assert [m.ros_msg.header.stamp.sec * 10 ** 9 + m.ros_msg.header.stamp.nanosec
            for m in wrenches] == list(fl.t_ns)
    assert {m.ros_msg.header.frame_id for m in wrenches} == {'fl_contact'}
    patches = [m.ros_msg for m in read_ros2_messages(str(mcap))
               if m.channel.topic == f'{NS}/fl/patch']
    values = {kv.key: kv.value for kv in patches[25].status[0].values}
    assert float(values['adhesion_fraction']) == fl.column('adhesion_fraction')[25]
    assert values['model'] == 'brush' and patches[25].status[0].name == 'tyre_node: fl patch'
    rows = write_csv(replay, tmp_path / 'out.csv')
    assert rows == 80
    text = (tmp_path / 'out.csv').read_text().splitlines()
    assert text[0].startswith('t,wheel,segment,speed,slip,alpha,fz,camber,status,fx,fy,mz')


def test_cdr_encoder_matches_rclpy() -> None:
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import deserialize_message

    from tyre_ros.bag.cdr_write import wrench_stamped_batch
    for frame in ('fl_contact', 'a', 'abcd', '', 'x' * 13):
        t = [T0 + 123, 5]
        cols = [[1.5, -2.0], [2.5, 3.0], [3.0, 4.0], [4.0, 5.0], [5.0, 6.0], [6.0, 7.0]]
        for i, raw in enumerate(wrench_stamped_batch(t, frame, cols)):
            msg = deserialize_message(raw, WrenchStamped)
            assert msg.header.frame_id == frame
            assert msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec == t[i]
            f, m = msg.wrench.force, msg.wrench.torque
            assert [f.x, f.y, f.z, m.x, m.y, m.z] == [c[i] for c in cols]
            assert len(raw) == len(serialize_message(msg))


def test_map_inputs_from_a_foreign_bag() -> None:
    bag_dir = REFBAGS / 'rosbag2parquet_base_msgs'
    if not bag_dir.is_dir():
        pytest.skip('shared/refdata/bags not present')
    with open_bag(bag_dir) as bag:
        layout = resolve(bag, ['speed=/one_shot/twist:linear.x', 'slip=0.05',
                               'alpha=/one_shot/vector3:x', 'fz=4000'], wheels=['front'])
        replay = run_replay(bag, layout, overrides={'publish_on': 'any_input',
                                                    'input_timeout': 3600.0})
    w = replay.wheels['front']
    assert w.t_ns.size == 1
    ref = evaluate_brush(BrushParams(), vx=1.2, slip=0.05, alpha=1.1, fz=4000.0)
    assert w.column('fx')[0] == float(ref.fx) and w.inputs['alpha'][0] == 1.1


def test_missing_topic_and_field_errors_list_the_bag(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    bag_dir = REFBAGS / 'rosbag2parquet_base_msgs'
    if not bag_dir.is_dir():
        pytest.skip('shared/refdata/bags not present')
    with open_bag(bag_dir) as bag:
        with pytest.raises(BagError, match='no tyre_node wheel inputs.*one_shot/twist'):
            resolve(bag)
        with pytest.raises(BagError, match='no topic /nope'):
            resolve(bag, ['speed=/nope', 'slip=0', 'alpha=0', 'fz=1'])
        with pytest.raises(BagError, match='linear'):
            resolve(bag, ['speed=/one_shot/twist:linear.q', 'slip=0', 'alpha=0', 'fz=1'])
    assert main(['replay', str(bag_dir), '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err
    assert 'error:' in err and '/one_shot/string' in err and 'Traceback' not in err


def test_truncated_and_corrupt_recordings(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    write_recording(tmp_path / 'rec', n=400, change_at=200)
    mcap = next((tmp_path / 'rec').glob('*.mcap'))
    cut = tmp_path / 'cut'
    cut.mkdir()
    data = mcap.read_bytes()
    (cut / 'cut_0.mcap').write_bytes(data[: len(data) * 2 // 3])
    assert main(['replay', str(cut), '--out', str(tmp_path / 'o1')]) == 0
    err = capsys.readouterr().err
    assert 'warning' in err and 'wheel samples' in err
    with open_bag(cut) as bag:
        partial = run_replay(bag, resolve(bag))
    assert 0 < partial.samples < 800
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(b'\x89MCAP0\r\n' + b'garbage' * 20)
    assert main(['replay', str(bad), '--out', str(tmp_path / 'o2')]) == 2
    err = capsys.readouterr().err
    assert 'error:' in err and 'Traceback' not in err
    shutil.rmtree(tmp_path / 'o1')


def test_reference_diagnostic_array_encoder_matches_rclpy() -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.serialization import deserialize_message

    from cdr_reference import diagnostic_array
    statuses = [(1, 'tyre_node: fl patch', 'partial_sliding', 'fl',
                 [('a', '0.1'), ('regime', 'rolling'), ('xyz', '')]),
                (2, 'n', '', 'hw' * 3, [])]
    raw = diagnostic_array(T0 + 7, 'fl_contact', statuses)
    msg = deserialize_message(raw, DiagnosticArray)
    assert msg.header.frame_id == 'fl_contact' and msg.header.stamp.nanosec == 7
    assert [(s.level, s.name, s.message, s.hardware_id, [(kv.key, kv.value) for kv in s.values])
            for s in msg.status] == [(bytes([lv]), n, m, h, v) for lv, n, m, h, v in statuses]
    ref = DiagnosticArray()
    ref.header.frame_id = 'fl_contact'
    ref.header.stamp.sec, ref.header.stamp.nanosec = T0 // 10 ** 9, 7
    ref.status = [DiagnosticStatus(level=bytes([lv]), name=n, message=m, hardware_id=h,
                                   values=[KeyValue(key=k, value=x) for k, x in v])
                  for lv, n, m, h, v in statuses]
    assert len(serialize_message(ref)) == len(raw)


_TEXT = st.text(alphabet=st.characters(codec='utf-8', exclude_characters='\x00'),
                max_size=13)


@settings(max_examples=300, deadline=None)
@given(name=_TEXT, hardware_id=_TEXT, frame=_TEXT, new_frame=st.none() | _TEXT,
       message=_TEXT, level=st.integers(0, 3), t_ns=st.integers(0, 2 ** 31 * 10 ** 9 - 1),
       pairs=st.lists(st.tuples(_TEXT, _TEXT), max_size=7))
def test_single_status_encoder_matches_the_generic_one_and_rclpy(
        name: str, hardware_id: str, frame: str, new_frame: str | None, message: str,
        level: int, t_ns: int, pairs: list[tuple[str, str]]) -> None:
    """The patch encoder's pre-encoded pieces give the very bytes of ``diagnostic_array``
    (which the test above checks against rclpy), for any string lengths (every alignment),
    multi-byte text and a frame id changed after construction."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    from cdr_reference import diagnostic_array

    from tyre_ros.bag.cdr_write import SingleStatusEncoder
    encoder = SingleStatusEncoder(name, hardware_id, [k for k, _ in pairs], frame)
    if new_frame is not None:
        encoder.frame_id = frame = new_frame
    raw = encoder.encode(t_ns, level, message, [v for _, v in pairs])
    assert raw == diagnostic_array(t_ns, frame, [(level, name, message, hardware_id, pairs)])
    msg = deserialize_message(raw, DiagnosticArray)
    assert msg.header.frame_id == frame and len(msg.status) == 1
    status = msg.status[0]
    assert (status.level, status.name, status.message, status.hardware_id) == (
        bytes([level]), name, message, hardware_id)
    assert [(kv.key, kv.value) for kv in status.values] == pairs


def test_comparison_pairs_repeated_stamps_in_order(tmp_path: Path) -> None:
    """Under a coarse or simulated clock several samples share a stamp: the comparison
    must pair them in order, and must still notice a difference."""
    states = _states(30)
    with BagWriter(tmp_path / 'rec') as writer:
        for wheel in states:
            for name in states[wheel]:
                writer.add_topic(f'{NS}/{wheel}/{name}', 'std_msgs/msg/Float64')
        for i in range(30):
            t = T0 + (i // 5) * TICK          # five ticks per clock value
            for wheel, inputs in states.items():
                for name, values in inputs.items():
                    writer.write(f'{NS}/{wheel}/{name}',
                                 serialize_message(Float64(data=float(values[i]))), t)
    from tyre_ros.replay.compare import compare_with_recorded
    with open_bag(tmp_path / 'rec') as bag:
        replay = run_replay(bag, resolve(bag))
    assert replay.wheels['fl'].t_ns.size == 30
    write_bag(replay, tmp_path / 'out')
    with open_bag(tmp_path / 'out') as out:
        same = compare_with_recorded(out, replay)
        assert same.identical, same.text()
        with open_bag(tmp_path / 'rec') as bag:
            other = run_replay(bag, resolve(bag), overrides={'brush.mu_x0': 0.5})
        assert not compare_with_recorded(out, other).identical


def test_single_message_encoders_match_rclpy() -> None:
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import deserialize_message

    from tyre_ros.bag.cdr_write import WrenchStampedEncoder, float64_value, wrench_stamped_batch
    for frame in ('fl_contact', 'a', '', 'x' * 13):
        enc = WrenchStampedEncoder(frame)
        raw = enc.encode(T0 + 99, 1.5, -2.0, 3.0, 0.0, -0.0, 7.25)
        assert raw == wrench_stamped_batch([T0 + 99], frame, [[1.5], [-2.0], [3.0], [0.0],
                                                              [-0.0], [7.25]])[0]
        msg = deserialize_message(raw, WrenchStamped)
        assert msg.header.frame_id == frame and msg.wrench.torque.z == 7.25
        assert msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec == T0 + 99
    for value in (0.0, -1.5, 1e300, float('inf')):
        assert float64_value(serialize_message(Float64(data=value))) == value
    assert np.isnan(float64_value(serialize_message(Float64(data=float('nan')))))
    big_endian = b'\x00\x00\x00\x00' + np.array([2.5], dtype='>f8').tobytes()
    assert float64_value(big_endian) == 2.5
    with pytest.raises(ValueError, match='12 bytes'):
        float64_value(b'\x00\x01\x00\x00')


def test_replay_options_go_through_the_core_validator(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    write_recording(tmp_path / 'rec', n=10, change_at=5)
    assert main(['replay', str(tmp_path / 'rec'), '--out', str(tmp_path / 'o1'),
                 '--set', 'mu_x=0.9']) == 2
    assert "did you mean 'mu_x0'" in capsys.readouterr().err
    assert main(['replay', str(tmp_path / 'rec'), '--out', str(tmp_path / 'o2'),
                 '--set', 'mu_x0=-1']) == 2
    err = capsys.readouterr().err
    assert 'mu_x0' in err and '(0, 5]' in err and 'Traceback' not in err


def test_wrench_fz_is_one_rule_for_the_node_and_the_replay() -> None:
    """The node's float path and the replay's array path of ``wrench_fz`` give the same
    Fz: the load, 0 (not -0) when airborne."""
    from tyre_ros.core.conventions import wrench_fz
    loads = [3000.0, 1e-300, 0.0, -0.0, -5.0, -np.inf]
    floats = [wrench_fz(x) for x in loads]
    assert floats == [3000.0, 1e-300, 0.0, 0.0, 0.0, 0.0]
    assert all(type(x) is float and math.copysign(1.0, x) == 1.0 for x in floats)
    array = wrench_fz(np.array(loads))
    assert array.tolist() == floats and not np.signbit(array).any()
