"""BagWriter output read back by rosbags and mcap_ros2, SIGKILL recovery, CDR extraction."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip('rclpy')
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402
from geometry_msgs.msg import WrenchStamped  # noqa: E402
from mcap_ros2.reader import read_ros2_messages  # noqa: E402
from rcl_interfaces.msg import Parameter, ParameterEvent, ParameterValue  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from tyre_ros.bag import BagError, BagWriter, FieldExtractor, open_bag  # noqa: E402
from tyre_ros.bag.msgdefs import message_definition  # noqa: E402

T0 = 1_700_000_000_000_000_000
N = 50


def _wrench(i: int) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.stamp.sec = 1_700_000_000 + i
    msg.header.stamp.nanosec = 1000 * i
    msg.header.frame_id = 'wheel_' + 'x' * (i % 5)
    msg.wrench.force.x = float(100.0 * i)
    msg.wrench.force.y = float(-2.5 * i)
    msg.wrench.torque.z = float(0.125 * i)
    return msg


def _diag(i: int) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.frame_id = 'base'
    msg.status = [DiagnosticStatus(level=b'\x01', name=f'tyre{i}', message='ok',
                                   hardware_id='hw', values=[KeyValue(key='k', value=str(i))])]
    return msg


def _param_event(i: int) -> ParameterEvent:
    msg = ParameterEvent()
    msg.node = '/tyre'
    msg.changed_parameters = [Parameter(name='mu', value=ParameterValue(
        type=3, double_value=float(0.9 + i)))]
    return msg


MAKERS = {
    '/float': ('std_msgs/msg/Float64', lambda i: Float64(data=float(i) * 0.5)),
    '/wrench': ('geometry_msgs/msg/WrenchStamped', _wrench),
    '/diag': ('diagnostic_msgs/msg/DiagnosticArray', _diag),
    '/params': ('rcl_interfaces/msg/ParameterEvent', _param_event),
}


@pytest.fixture(params=['zstd', 'none'])
def written_bag(tmp_path: Path, request: pytest.FixtureRequest) -> Path:
    path = tmp_path / 'rec'
    with BagWriter(path, compression=request.param, chunk_size=4096) as writer:
        for topic, (msg_type, _) in MAKERS.items():
            writer.add_topic(topic, msg_type)
        for i in range(N):
            for k, (topic, (_, make)) in enumerate(MAKERS.items()):
                writer.write(topic, serialize_message(make(i)), T0 + i * 10_000_000 + k)
    assert writer.dropped == 0
    return path


def _check_values(topic: str, i: int, msg: object) -> None:
    if topic == '/float':
        assert msg.data == i * 0.5
    elif topic == '/wrench':
        ref = _wrench(i)
        assert msg.header.stamp.sec == ref.header.stamp.sec
        assert msg.header.stamp.nanosec == ref.header.stamp.nanosec
        assert msg.header.frame_id == ref.header.frame_id
        assert msg.wrench.force.x == ref.wrench.force.x
        assert msg.wrench.force.y == ref.wrench.force.y
        assert msg.wrench.torque.z == ref.wrench.torque.z
    elif topic == '/diag':
        assert msg.status[0].name == f'tyre{i}'
        assert msg.status[0].values[0].value == str(i)
    else:
        assert msg.node == '/tyre'
        assert msg.changed_parameters[0].value.double_value == 0.9 + i


def test_layout_and_metadata(written_bag: Path) -> None:
    files = sorted(p.name for p in written_bag.iterdir())
    assert files == ['metadata.yaml', 'rec_0.mcap']
    text = (written_bag / 'metadata.yaml').read_text()
    info = yaml.safe_load(text)['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy' and info['message_count'] == 4 * N
    assert info['relative_file_paths'] == ['rec_0.mcap']
    assert info['starting_time']['nanoseconds_since_epoch'] == T0
    topic = info['topics_with_message_count'][0]['topic_metadata']
    assert topic['offered_qos_profiles'][0]['reliability'] == 'reliable'
    assert topic['type_description_hash'].startswith('RIHS01_')
    bag = open_bag(written_bag)
    assert not bag.disagreements and not bag.truncated and not bag.warnings
    assert bag.topics['/wrench'].schema_text == message_definition(
        'geometry_msgs/msg/WrenchStamped').text


def test_rosbags_reads_directory_and_file(written_bag: Path) -> None:
    for target in (written_bag, written_bag / 'rec_0.mcap'):
        seen: dict[str, int] = {}
        with AnyReader([target]) as reader:
            for conn, _, raw in reader.messages():
                i = seen.get(conn.topic, 0)
                if conn.topic != '/params':  # rosbags 0.11.9 rejects rclpy's ParameterEvent
                    _check_values(conn.topic, i, reader.deserialize(raw, conn.msgtype))
                seen[conn.topic] = i + 1
        assert seen == {topic: N for topic in MAKERS}


def test_mcap_ros2_reads_file(written_bag: Path) -> None:
    seen: dict[str, int] = {}
    for item in read_ros2_messages(str(written_bag / 'rec_0.mcap')):
        topic = item.channel.topic
        i = seen.get(topic, 0)
        _check_values(topic, i, item.ros_msg)
        assert item.log_time_ns == T0 + i * 10_000_000 + list(MAKERS).index(topic)
        seen[topic] = i + 1
    assert seen == {topic: N for topic in MAKERS}


def test_own_reader_order_filter_and_extract(written_bag: Path) -> None:
    with open_bag(written_bag) as bag:
        times = [m.log_time_ns for m in bag.messages()]
        assert times == sorted(times) and len(times) == 4 * N
        wrenches = [m.data for m in bag.messages(['/wrench'])]
        schema = bag.topics['/wrench'].schema_text
        floats = [m.data for m in bag.messages(['/float'])]
        fschema = bag.topics['/float'].schema_text
    fx = FieldExtractor('geometry_msgs/msg/WrenchStamped', schema, 'wrench.force.x')
    assert fx.fixed_offsets is None  # after the frame_id string
    np.testing.assert_array_equal(fx.extract_many(wrenches), 100.0 * np.arange(N))
    sec = FieldExtractor('geometry_msgs/msg/WrenchStamped', schema, 'header.stamp.sec')
    assert sec.fixed_offsets == [(0, 'int32')]
    np.testing.assert_array_equal(sec.extract_many(wrenches), 1_700_000_000 + np.arange(N))
    data = FieldExtractor('std_msgs/msg/Float64', fschema, 'data')
    assert data.fixed_offsets == [(0, 'float64')]
    np.testing.assert_array_equal(data.extract_many(floats), 0.5 * np.arange(N))
    with pytest.raises(BagError, match='wrench.force.x'):
        FieldExtractor('geometry_msgs/msg/WrenchStamped', schema, 'wrench.force.w')


def test_big_endian_cdr() -> None:
    schema = message_definition('std_msgs/msg/Float64').text
    import struct
    big = b'\x00\x00\x00\x00' + struct.pack('>d', 2.5)
    little = b'\x00\x01\x00\x00' + struct.pack('<d', -1.25)
    ex = FieldExtractor('std_msgs/msg/Float64', schema, 'data')
    np.testing.assert_array_equal(ex.extract_many([big, little]), [2.5, -1.25])
    assert ex.extract(big) == 2.5


def test_bad_inputs(tmp_path: Path) -> None:
    (tmp_path / 'full').mkdir()
    (tmp_path / 'full' / 'x').write_text('x')
    with pytest.raises(BagError, match='not empty'):
        BagWriter(tmp_path / 'full')
    garbage = tmp_path / 'garbage.mcap'
    garbage.write_bytes(os.urandom(200))
    with pytest.raises(BagError, match='not an MCAP'):
        open_bag(garbage)
    with BagWriter(tmp_path / 'w') as writer:
        with pytest.raises(BagError, match='add_topic'):
            writer.write('/nope', b'\x00\x01\x00\x00', 1)


def test_truncated_file_recovers_complete_chunks(written_bag: Path, tmp_path: Path) -> None:
    raw = (written_bag / 'rec_0.mcap').read_bytes()
    with open_bag(written_bag) as bag:
        chunks = sorted(c.offset for mf, _ in bag._mcaps for c in mf.chunks)
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(raw[:chunks[3] + 40])  # mid-way into the 4th chunk
    with open_bag(cut) as bag:
        assert bag.truncated and 'truncated' in bag.warnings[0]
        got = list(bag.messages())
        assert 0 < len(got) == bag.message_count < 4 * N


RECORDER = textwrap.dedent('''
    import sys, time
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64
    from tyre_ros.bag import BagWriter
    w = BagWriter(sys.argv[1], flush_interval_s=0.1)
    w.add_topic('/f', 'std_msgs/msg/Float64')
    i = 0
    while True:
        w.write('/f', serialize_message(Float64(data=float(i))), 1_000 + i)
        if i % 20 == 19:
            w.flush()
            print(i + 1, flush=True)
        i += 1
        time.sleep(0.001)
''')


def test_sigkill_keeps_flushed_chunks(tmp_path: Path) -> None:
    path = tmp_path / 'killed'
    proc = subprocess.Popen([sys.executable, '-c', RECORDER, str(path)],
                            stdout=subprocess.PIPE, text=True, env=os.environ.copy())
    flushed = 0
    assert proc.stdout is not None
    deadline = time.monotonic() + 20
    while flushed < 100 and time.monotonic() < deadline:
        flushed = int(proc.stdout.readline() or 0)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert flushed >= 100
    assert not (path / 'metadata.yaml').exists()
    with open_bag(path) as bag:
        assert bag.truncated
        assert any('metadata.yaml' in w for w in bag.warnings)
        values = [FieldExtractor('std_msgs/msg/Float64', bag.topics['/f'].schema_text, 'data')
                  .extract(m.data) for m in bag.messages()]
    assert len(values) >= flushed
    assert values == [float(i) for i in range(len(values))]


def test_time_based_flush_is_readable_while_open(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / 'live', flush_interval_s=0.1)
    writer.add_topic('/f', 'std_msgs/msg/Float64')
    for i in range(5):
        writer.write('/f', serialize_message(Float64(data=float(i))), 100 + i)
    deadline = time.monotonic() + 5
    count = 0
    while count < 5 and time.monotonic() < deadline:
        time.sleep(0.05)
        with open_bag(tmp_path / 'live') as bag:
            count = bag.message_count
            assert bag.truncated
    writer.close()
    assert count == 5


def test_full_queue_drops_instead_of_blocking(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                               ) -> None:
    writer = BagWriter(tmp_path / 'slow', max_queue_bytes=240)
    writer.add_topic('/f', 'std_msgs/msg/Float64')
    original = writer._write_one

    def slow(*args: object) -> None:
        time.sleep(0.02)
        original(*args)  # type: ignore[arg-type]
    monkeypatch.setattr(writer, '_write_one', slow)
    payload = serialize_message(Float64(data=1.0))
    t = time.perf_counter()
    accepted = sum(writer.write('/f', payload, 1 + i) for i in range(200))
    assert time.perf_counter() - t < 0.5  # never waited for the disk
    writer.close()
    assert writer.dropped == 200 - accepted > 0
    with open_bag(tmp_path / 'slow') as bag:
        assert bag.message_count == accepted == writer.written
