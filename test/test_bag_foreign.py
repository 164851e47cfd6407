"""Bags written by another producer (rosbags 0.11.9: sqlite3 and MCAP, metadata version 9),
QoS enum values checked against rclpy, and metadata-less / version-4 directories."""

from __future__ import annotations

import shutil
import struct
from pathlib import Path

import pytest
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from tyre_ros.bag import FieldExtractor, open_bag
from tyre_ros.bag.qos import (
    DURABILITY_NAMES,
    HISTORY_NAMES,
    LIVELINESS_NAMES,
    RELIABILITY_NAMES,
    parse_qos_profiles,
    qos_yaml_text,
)

T0 = 1_600_000_000_000_000_000


def _rosbags_bag(path: Path, plugin: StoragePlugin) -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    qos = Qos(QosHistory.KEEP_LAST, 5, QosReliability.BEST_EFFORT, QosDurability.VOLATILE,
              QosTime(0, 0), QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conn = writer.add_connection('/f', 'std_msgs/msg/Float64', typestore=store,
                                     offered_qos_profiles=[qos])
        other = writer.add_connection('/s', 'std_msgs/msg/String', typestore=store)
        for i in range(30):
            writer.write(conn, T0 + 2 * i, b'\x00\x01\x00\x00' + struct.pack('<d', i / 4))
            writer.write(other, T0 + 2 * i + 1, b'\x00\x01\x00\x00\x02\x00\x00\x00a\x00')


@pytest.mark.parametrize('plugin', [StoragePlugin.SQLITE3, StoragePlugin.MCAP])
def test_reads_rosbags_output(tmp_path: Path, plugin: StoragePlugin) -> None:
    path = tmp_path / 'foreign'
    _rosbags_bag(path, plugin)
    for target in [path, *path.glob('*.*3'), *path.glob('*.mcap')]:
        with open_bag(target) as bag:
            assert bag.storage == ('sqlite3' if plugin == StoragePlugin.SQLITE3 else 'mcap')
            assert {t: i.message_count for t, i in bag.topics.items()} == {'/f': 30, '/s': 30}
            assert bag.start_time_ns == T0 and bag.duration_ns == 59
            assert bag.topics['/f'].qos_profiles[0].reliability == 'best_effort'
            assert bag.disagreements == []
            raw = [m.data for m in bag.messages(['/f'])]
            info = bag.topics['/f']
        assert len(raw) == 30
        if info.schema_text:
            ex = FieldExtractor(info.msg_type, info.schema_text, 'data')
            assert list(ex.extract_many(raw)) == [i / 4 for i in range(30)]


def test_qos_enums_match_rclpy() -> None:
    from rclpy.qos import (
        DurabilityPolicy,
        HistoryPolicy,
        LivelinessPolicy,
        ReliabilityPolicy,
    )
    for enum, names in ((HistoryPolicy, HISTORY_NAMES), (ReliabilityPolicy, RELIABILITY_NAMES),
                        (DurabilityPolicy, DURABILITY_NAMES),
                        (LivelinessPolicy, LIVELINESS_NAMES)):
        for member in enum:
            assert names[int(member.value)] == member.name.lower(), member


def test_qos_text_roundtrip() -> None:
    text = ('- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n'
            '    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 10\n    nsec: 0\n'
            '  liveliness: 1\n  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n'
            '  avoid_ros_namespace_conventions: false')
    (profile,) = parse_qos_profiles(text)
    assert profile.deadline == (9223372036, 854775807) and profile.lifespan == (10, 0)
    assert profile.history == 'unknown' and profile.durability == 'volatile'
    assert parse_qos_profiles(qos_yaml_text([profile])) == [profile]
    assert qos_yaml_text([profile]).startswith('- history: unknown\n  depth: 0\n')


BAGS = Path(__file__).resolve().parents[1].parent / 'shared' / 'refdata' / 'bags'


@pytest.mark.skipif(not BAGS.is_dir(), reason='shared/refdata/bags not present')
def test_directory_without_metadata_and_missing_file(tmp_path: Path) -> None:
    bag_dir = tmp_path / 'copy'
    bag_dir.mkdir()
    shutil.copy(BAGS / 'rosbag2_py_talker' / 'talker.mcap', bag_dir / 'talker.mcap')
    with open_bag(bag_dir) as bag:
        assert bag.message_count == 20 and bag.metadata is None
        assert any('no metadata.yaml' in w for w in bag.warnings)
    text = (BAGS / 'rosbag2_py_talker' / 'metadata.yaml').read_text()
    (bag_dir / 'metadata.yaml').write_text(text.replace('- talker.mcap', '- copy_0.mcap'))
    with open_bag(bag_dir) as bag:
        assert bag.metadata is not None and bag.metadata.version == 4
        assert bag.message_count == 20
        assert any('copy_0.mcap, which does not exist' in d for d in bag.disagreements)
        assert any('does not list talker.mcap' in d for d in bag.disagreements)
