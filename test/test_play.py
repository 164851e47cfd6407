"""``tyre-ros play`` into a real tyre_node with ``use_sim_time``, against the offline replay.

A synthetic recording in tyre_node's topic layout (Float64 inputs, as ``write_recording`` in
test_replay.py) is played with ``--clock`` to a tyre_node process that uses the sim time:
the node must publish exactly what the offline replay of the same bag computes, stamped with
the bag's log times of the inputs that completed each tick. Also: topics of uninstalled
types are skipped with a warning, ``--rate`` scales the timing, unknown topics are refused.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')

from rclpy.serialization import serialize_message  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402
from test_node_support import PARAMS, REPO, NodeProcess, Tester, stamp_ns  # noqa: E402

from tyre_ros.bag import BagWriter, QosProfile, open_bag  # noqa: E402
from tyre_ros.config import load_brush_params  # noqa: E402
from tyre_ros.core.conventions import Status  # noqa: E402
from tyre_ros.replay.compare import compare_with_recorded  # noqa: E402
from tyre_ros.replay.engine import run_replay  # noqa: E402
from tyre_ros.replay.inputs import resolve  # noqa: E402
from tyre_ros.tools.play import play  # noqa: E402

REFBAGS = REPO.parent / 'shared' / 'refdata' / 'bags'
NS = '/test_play'
WHEELS = ('fl', 'rr')
INPUTS = ('speed', 'slip', 'alpha', 'fz')
T0 = 1_700_000_000_000_000_000
N_TICKS = 100
TICK = 20_000_000           #: ns between ticks (the bag plays for ~2 s)
WHEEL_GAP = 8_000_000       #: ns between the first inputs of two wheels in a tick
INPUT_GAP = 100_000         #: ns between the inputs of one wheel
INVALID_TICK = 37           #: fl gets slip = -2 there: computed, not published
DRY = load_brush_params(PARAMS)


def input_topics() -> list[str]:
    return [f'{NS}/{w}/{name}' for w in WHEELS for name in INPUTS]


def write_recording(path: Path) -> dict[str, list[int]]:
    """Inputs only, reliable, as tyre_node records them; returns each wheel's fz log times."""
    rng = np.random.default_rng(7)
    fz_times: dict[str, list[int]] = {w: [] for w in WHEELS}
    with BagWriter(path, chunk_size=8192) as writer:
        for topic in input_topics():
            writer.add_topic(topic, 'std_msgs/msg/Float64',
                             QosProfile(depth=10, reliability='reliable'))
        for i in range(N_TICKS):
            for j, w in enumerate(WHEELS):
                values = {'speed': rng.uniform(5, 30), 'slip': rng.uniform(-0.3, 0.2),
                          'alpha': rng.uniform(-0.1, 0.1), 'fz': rng.uniform(2000, 6000)}
                if w == 'fl' and i == INVALID_TICK:
                    values['slip'] = -2.0
                for k, name in enumerate(INPUTS):
                    t = T0 + i * TICK + j * WHEEL_GAP + k * INPUT_GAP
                    writer.write(f'{NS}/{w}/{name}',
                                 serialize_message(Float64(data=float(values[name]))), t)
                fz_times[w].append(t)
    return fz_times


def offline(bag_path: Path):  # noqa: ANN201 - a Replay
    overrides = {f'brush.{f.name}': getattr(DRY, f.name) for f in dataclasses.fields(DRY)}
    with open_bag(bag_path) as bag:
        return run_replay(bag, resolve(bag), overrides=overrides)


def node_counts(bag_path: Path) -> dict[str, int]:
    with open_bag(bag_path) as bag:
        return {t: i.message_count for t, i in bag.topics.items() if t.startswith(NS)
                and i.message_count}


@pytest.fixture(scope='module')
def recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, list[int]]]:
    path = tmp_path_factory.mktemp('play') / 'rec'
    return path, write_recording(path)


def test_play_with_clock_into_a_sim_time_node_matches_the_replay(
        recording: tuple[Path, dict[str, list[int]]], tmp_path: Path) -> None:
    bag_path, fz_times = recording
    replay = offline(bag_path)
    ok = {w: replay.wheels[w].column('status') == Status.OK for w in WHEELS}
    assert int((~ok['fl']).sum()) == 1 and bool(ok['rr'].all())
    # the node records too: on a failure, its bag tells which link lost what
    proc = NodeProcess(tmp_path, NS, extra=['-p', 'use_sim_time:=true',
                                            '-p', 'qos.reliability:=reliable',
                                            '-p', f'record.path:={tmp_path / "node_rec"}'])
    t = Tester('play_listener')
    player = None
    try:
        t.publishers(NS, WHEELS)
        t.listen(NS, WHEELS)
        t.wait_discovery()
        # one tick end to end per wheel (stamped 0: no /clock yet): both sides of the
        # node -> listener links are matched before play starts; play itself waits (up to
        # --delay) for its publishers to be matched
        t.warm_up(WHEELS)
        env = dict(os.environ, PYTHONUNBUFFERED='1')
        with open(tmp_path / 'play.stderr', 'wb') as err:
            player = subprocess.Popen(
                [sys.executable, '-m', 'tyre_ros.cli', 'play', str(bag_path), '--clock',
                 '--delay', '20', '--topics', *input_topics()],
                stdout=subprocess.DEVNULL, stderr=err, env=env, cwd=REPO)
            assert t.spin_until(lambda: player.poll() is not None, 60.0), 'play hung'
        want = {w: int(ok[w].sum()) for w in WHEELS}
        t.spin_until(lambda: all(len(t.wrenches[w]) >= want[w] for w in WHEELS), 10.0)
        t.spin_for(0.2)   # nothing more may come
    finally:
        if player is not None and player.poll() is None:
            player.kill()
            player.wait(5)
        t.close()
        rc = proc.stop()
    play_err = (tmp_path / 'play.stderr').read_text()
    assert player.returncode == 0, play_err
    assert f'published {len(input_topics()) * N_TICKS} messages' in play_err
    assert rc == 0 and 'Traceback' not in proc.stderr(), proc.stderr()
    with open_bag(bag_path) as bag:
        log_times = {m.log_time_ns for m in bag.messages()}
    exact = 0
    for w in WHEELS:
        data = replay.wheels[w]
        live = t.wrenches[w]
        # no DDS loss is allowed for: reliable inputs, the node up before play starts
        assert len(live) == want[w], (w, len(live), want[w], node_counts(tmp_path / 'node_rec'))
        # same samples, same order: the forces equal the offline replay's bit for bit
        got = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z,
                         m.wrench.torque.z] for m in live])
        mine = np.column_stack([data.column('fx')[ok[w]], data.column('fy')[ok[w]],
                                data.inputs['fz'][ok[w]], data.column('mz')[ok[w]]])
        assert np.array_equal(got, mine)
        # use_sim_time + --clock: every stamp is a bag time from /clock (never wall time),
        # in order; it is the log time of the input that completed the tick (fz), as the
        # offline replay decides, whenever the node keeps up with the player. Not asserted
        # per sample: rclpy's /clock subscription keeps only the latest message (depth 1,
        # best effort), so a node that falls a few ms behind reads a later bag time.
        stamps = [stamp_ns(m) for m in live]
        assert set(stamps) <= log_times
        assert stamps == sorted(stamps)
        completing = [fz_times[w][i] for i in range(N_TICKS)
                      if not (w == 'fl' and i == INVALID_TICK)]
        assert completing == data.t_ns[ok[w]].tolist()
        exact += sum(a == b for a, b in zip(stamps, completing, strict=True))
    assert exact > 0
    # what the node saw under sim time (its own recording, sim receive times) replays to
    # exactly the wrenches it published live, stamps included
    with open_bag(tmp_path / 'node_rec') as bag:
        node_replay = run_replay(bag, resolve(bag, wheels=WHEELS, namespace=NS))
        comparison = compare_with_recorded(bag, node_replay)
    assert comparison.identical, comparison.text()
    for w in WHEELS:
        wheel = node_replay.wheels[w]
        mine_t = wheel.t_ns[wheel.column('status') == Status.OK].tolist()
        assert mine_t[-len(t.wrenches[w]):] == [stamp_ns(m) for m in t.wrenches[w]]


def test_rate_two_plays_in_about_half_the_time(
        recording: tuple[Path, dict[str, list[int]]]) -> None:
    bag_path, _ = recording
    with open_bag(bag_path) as bag:
        duration = bag.duration_ns * 1e-9
        total = bag.message_count
    assert duration > 1.5
    start = time.monotonic()
    count = play(str(bag_path), rate=2.0, delay=0.0, log=lambda _: None)
    elapsed = time.monotonic() - start - 0.2   # play waits 0.2 s after the last message
    assert count == total
    # loose: half the recorded time plus overhead; only an upper bound would be flaky
    assert elapsed < 0.8 * duration, (elapsed, duration)
    assert elapsed > 0.4 * duration, (elapsed, duration)


def test_uninstalled_message_types_are_skipped_with_a_warning() -> None:
    bag_dir = REFBAGS / 'rosbag2parquet_array_msgs'
    if not bag_dir.is_dir():
        pytest.skip('shared/refdata/bags not present')
    try:
        import sensor_msgs  # noqa: F401
        pytest.skip('sensor_msgs is installed here')
    except ImportError:
        pass
    logs: list[str] = []
    assert play(str(bag_dir), delay=0.0, log=logs.append) == 0
    assert any('skipping /one_shot/imu' in line and 'sensor_msgs/msg/Imu' in line
               and 'not installed' in line for line in logs), logs
    assert any('skipping /one_shot/joint_state' in line for line in logs), logs


def test_unknown_topic_is_refused(recording: tuple[Path, dict[str, list[int]]]) -> None:
    bag_path, _ = recording
    proc = subprocess.run([sys.executable, '-m', 'tyre_ros.cli', 'play', str(bag_path),
                           '--topics', '/nope', '--delay', '0'], capture_output=True,
                          text=True, timeout=60, cwd=REPO)
    assert proc.returncode == 2
    assert 'no topic /nope' in proc.stderr and 'Traceback' not in proc.stderr
