"""The third-party rosbag2 bags in shared/refdata/bags open, list and decode correctly."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap_ros2.reader import read_ros2_messages

from tyre_ros.bag import FieldExtractor, open_bag
from tyre_ros.cli import main

BAGS = Path(__file__).resolve().parents[1].parent / 'shared' / 'refdata' / 'bags'
pytestmark = pytest.mark.skipif(not BAGS.is_dir(), reason='shared/refdata/bags not present')
EXPECTED = {
    'rosbag2parquet_base_msgs': {'/one_shot/twist': 1, '/one_shot/vector3': 1,
                                 '/one_shot/string': 1},
    'rosbag2parquet_array_msgs': {'/one_shot/imu': 1, '/one_shot/joint_state': 1},
    'rosbag2_py_talker': {'/topic': 10, '/rosout': 10, '/parameter_events': 0},
}
FIELDS = {
    '/one_shot/twist': [('linear.x', lambda m: m.linear.x), ('angular.z', lambda m: m.angular.z)],
    '/one_shot/vector3': [('x', lambda m: m.x), ('z', lambda m: m.z)],
    '/one_shot/imu': [('orientation_covariance[4]', lambda m: m.orientation_covariance[4]),
                      ('linear_acceleration.y', lambda m: m.linear_acceleration.y),
                      ('header.stamp.sec', lambda m: m.header.stamp.sec)],
    '/one_shot/joint_state': [('position[1]', lambda m: m.position[1]),
                              ('effort[2]', lambda m: m.effort[2])],
    '/rosout': [('line', lambda m: m.line), ('level', lambda m: m.level),
                ('stamp.nanosec', lambda m: m.stamp.nanosec)],
}


@pytest.mark.parametrize('name', sorted(EXPECTED))
@pytest.mark.parametrize('bare', [False, True])
def test_lists_and_iterates(name: str, bare: bool) -> None:
    directory = BAGS / name
    target = next(directory.glob('*.mcap')) if bare else directory
    with open_bag(target) as bag:
        assert {t: i.message_count for t, i in bag.topics.items()} == EXPECTED[name]
        assert not bag.truncated
        messages = list(bag.messages())
        assert len(messages) == bag.message_count == sum(EXPECTED[name].values())
        times = [m.log_time_ns for m in messages]
        assert times == sorted(times) and bag.start_time_ns == times[0]
        if not bare and name == 'rosbag2_py_talker':
            assert len(bag.disagreements) == 3 and 'deadline' in bag.disagreements[0]
            assert bag.topics['/topic'].qos_profiles[0].deadline == (9223372036, 854775807)
        elif not bare:
            assert bag.disagreements == []


def test_twist_values_and_filter() -> None:
    with open_bag(BAGS / 'rosbag2parquet_base_msgs') as bag:
        (msg,) = list(bag.messages(['/one_shot/twist']))
        info = bag.topics['/one_shot/twist']
    ex = FieldExtractor(info.msg_type, info.schema_text, 'linear.x')
    assert ex.fixed_offsets is not None and ex.extract_many([msg.data])[0] == 1.2


@pytest.mark.parametrize('name', sorted(EXPECTED))
def test_extractor_matches_mcap_ros2(name: str) -> None:
    mcap = next((BAGS / name).glob('*.mcap'))
    decoded = {}
    for item in read_ros2_messages(str(mcap)):
        decoded.setdefault(item.channel.topic, []).append(item.ros_msg)
    with open_bag(mcap) as bag:
        for topic, fields in FIELDS.items():
            if topic not in bag.topics:
                continue
            info = bag.topics[topic]
            raw = [m.data for m in bag.messages([topic])]
            for path, get in fields:
                got = FieldExtractor(info.msg_type, info.schema_text, path).extract_many(raw)
                assert list(got) == [float(get(m)) for m in decoded[topic]], (topic, path)


def test_cli_bag_info(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(['bag-info', str(BAGS / 'rosbag2_py_talker')]) == 0
    out = capsys.readouterr().out
    assert 'talker.mcap' in out and 'Messages:      20' in out and 'Disagreement:' in out
    assert '2020-04-02T22:23:55.112411371Z' in out
    broken = tmp_path / 'broken.mcap'
    broken.write_bytes(b'not an mcap at all')
    assert main(['bag-info', str(broken)]) != 0
    err = capsys.readouterr().err
    assert 'error:' in err and 'not an MCAP' in err and 'Traceback' not in err
