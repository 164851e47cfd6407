"""A failing disk under a recording: full (ENOSPC), EIO, the directory removed.

The writer must stop recording, never its caller: ``write`` returns False and counts the
loss, ``error`` names the reason, the file stays a valid MCAP up to its last complete chunk
(read back with the package's reader and with the ``mcap`` library), and ``close`` reports
the failure as a ``BagError`` instead of a traceback from the writer thread.
"""

from __future__ import annotations

import errno
import os
import shutil
import time
from pathlib import Path

import pytest

pytest.importorskip('rclpy')
from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402
from test_node_support import WHEELS, NodeProcess, Tester, inputs_for, kv  # noqa: E402

from tyre_ros.bag import BagError, BagWriter, FieldExtractor, open_bag  # noqa: E402

TOPIC = '/f'


class FailingSink:
    """A real unbuffered file that fails with ``err`` once ``budget`` bytes are written.

    The failing write first writes what still fits (a chunk cut part-way, as a full disk
    does). ``recover``: the writes after the first failure succeed again (the space held
    back for the summary was released, or a transient EIO); else every write fails.
    """

    def __init__(self, path: Path, budget: int, err: int, recover: bool) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self.budget = budget
        self.err = err
        self.recover = recover
        self.failures = 0
        self.size = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        if self.failures and self.recover:
            return self._put(bytes(data))
        room = self.budget - self.size
        if self.failures or len(data) > room:
            if not self.failures:
                self._put(bytes(data)[:max(room, 0)])
            self.failures += 1
            raise OSError(self.err, os.strerror(self.err))
        return self._put(bytes(data))

    def _put(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            view = view[os.write(self._fd, view):]
        self.size = os.lseek(self._fd, 0, os.SEEK_CUR)
        return len(data)

    def flush(self) -> None:
        return None

    def fsync(self) -> None:
        os.fsync(self._fd)

    def truncate(self, size: int) -> None:
        os.ftruncate(self._fd, size)
        os.lseek(self._fd, size, os.SEEK_SET)
        self.size = size

    def close(self) -> None:
        os.close(self._fd)


def payload(i: int) -> bytes:
    return bytes(serialize_message(Float64(data=float(i))))


def values_of(bag_path: Path) -> list[float]:
    """The /f values of a bag, read with the package's reader."""
    with open_bag(bag_path) as bag:
        if TOPIC not in bag.topics:
            return []
        ex = FieldExtractor('std_msgs/msg/Float64', bag.topics[TOPIC].schema_text, 'data')
        return [ex.extract(m.data) for m in bag.messages([TOPIC])]


def mcap_count(file_path: Path) -> int:
    """Messages of the .mcap as the ``mcap`` library reads them (needs a valid summary)."""
    with open(file_path, 'rb') as f:
        reader = make_reader(f)
        return sum(1 for _ in reader.iter_messages())


def wait_for(predicate: object, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():  # type: ignore[operator]
            return True
        time.sleep(0.01)
    return False


def feed_until_failed(writer: BagWriter, limit: int = 200_000) -> int:
    """Write /f messages (values 0, 1, ...) until the writer reports its failure."""
    i = 0
    while writer.error is None and i < limit:
        writer.write(TOPIC, payload(i), 1_000 + i)
        i += 1
        if i % 50 == 0:
            time.sleep(0.002)  # let the writer thread run
    assert wait_for(lambda: writer.error is not None), 'the failure was never reported'
    return i


@pytest.mark.parametrize(('err', 'recover'), [
    (errno.ENOSPC, True), (errno.EIO, True), (errno.ENOSPC, False), (errno.EIO, False)])
def test_a_failing_write_stops_the_recording_not_the_caller(tmp_path: Path, err: int,
                                                            recover: bool) -> None:
    sinks: list[FailingSink] = []

    def open_sink(path: Path) -> FailingSink:
        sinks.append(FailingSink(path, 20_000, err, recover))
        return sinks[0]

    bag = tmp_path / 'rec'
    writer = BagWriter(bag, chunk_size=2048, flush_interval_s=0.05, open_sink=open_sink)
    writer.add_topic(TOPIC, 'std_msgs/msg/Float64')
    sent = feed_until_failed(writer)
    assert os.strerror(err) in (writer.error or '')
    assert writer.write(TOPIC, payload(0), 1) is False  # never raises
    with pytest.raises(BagError) as info:
        writer.close()
    text = str(info.value)
    assert 'recording failed' in text and os.strerror(err) in text and '\n' not in text
    values = values_of(bag)
    # a prefix of what was sent, nothing after the failure, every loss counted
    assert 0 < len(values) < sent
    assert values == [float(i) for i in range(len(values))]
    assert len(values) + writer.lost + writer.dropped == sent + 1
    assert writer.complete is recover
    if recover:  # the open chunk saved after all (there was room), a finished file
        assert len(values) == writer.written
        assert mcap_count(writer.file_path) == len(values)
        with open_bag(bag) as b:
            assert not b.truncated
    assert not list(bag.glob('.*.reserve'))


def test_close_after_a_failure_never_hangs_and_flush_reports(tmp_path: Path) -> None:
    writer = BagWriter(tmp_path / 'r', chunk_size=1024, flush_interval_s=0.05,
                       open_sink=lambda p: FailingSink(p, 6_000, errno.EIO, False))
    writer.add_topic(TOPIC, 'std_msgs/msg/Float64')
    feed_until_failed(writer)
    with pytest.raises(BagError, match='Input/output error'):
        writer.flush()
    with pytest.raises(BagError):
        writer.close()
    writer.close()  # a second close is a no-op


def test_the_directory_removed_while_recording(tmp_path: Path) -> None:
    bag = tmp_path / 'gone'
    writer = BagWriter(bag, chunk_size=1024, flush_interval_s=0.05)
    writer.add_topic(TOPIC, 'std_msgs/msg/Float64')
    for i in range(100):
        writer.write(TOPIC, payload(i), 1_000 + i)
    writer.flush()
    shutil.rmtree(bag)
    feed_until_failed(writer)
    assert 'removed' in (writer.error or '')
    with pytest.raises(BagError, match='removed'):
        writer.close()
    assert not bag.exists()


def test_mcap_writer_drops_or_keeps_the_open_chunk_on_request() -> None:
    """The two steps of a failed write: the open chunk written only if it fits, or dropped;
    then a summary of what was written before it."""
    import io

    from tyre_ros.bag.mcap_write import McapWriter
    buf = io.BytesIO()
    w = McapWriter(buf, chunk_size=10_000)
    w.start('ros2')
    channel = w.register_channel('/f', 'cdr', w.register_schema('x', 'ros2msg', b'float64 d'))
    for i in range(10):
        w.add_message(channel, i, payload(i), i)
    w.flush()
    for i in range(10, 15):
        w.add_message(channel, i, payload(i), i)
    position = w.position
    sizes: list[int] = []
    assert not w.close_chunk_if(lambda n: bool(sizes.append(n)))
    assert w.position == position and sizes and sizes[0] > 5 * 12
    assert w.discard_open_chunk() == 5 and w.message_count == w.closed_message_count == 10
    assert w.summary_size() > 0
    before = w.position
    w.finish()
    assert w.position - before == w.summary_size()
    reader = make_reader(io.BytesIO(buf.getvalue()))
    assert [m.log_time for _, _, m in reader.iter_messages()] == list(range(10))


def test_a_real_full_disk_leaves_a_valid_mcap(small_tmpfs: Path) -> None:
    bag = small_tmpfs / 'rec'
    writer = BagWriter(bag, compression='none', chunk_size=8192, flush_interval_s=0.05)
    writer.add_topic(TOPIC, 'std_msgs/msg/Float64')
    sent = feed_until_failed(writer)
    assert 'No space left on device' in (writer.error or '')
    with pytest.raises(BagError, match='No space left'):
        writer.close()
    values = values_of(bag)
    assert len(values) > 1000 and values == [float(i) for i in range(len(values))]
    assert mcap_count(writer.file_path) == len(values)
    assert len(values) + writer.lost + writer.dropped == sent
    assert (bag / 'metadata.yaml').exists()  # the held-back space was enough for it too
    with open_bag(bag) as b:
        assert not b.truncated and b.message_count == len(values)


# -- the node: the forces go on --------------------------------------------------------------

NODE_NS = '/test_rec_faults'


def recording_status(tester: Tester) -> DiagnosticStatus | None:
    """The latest ``<ns>/tyre_node: recording`` status received on /diagnostics."""
    found = [s for arr in tester.diagnostics for s in arr.status
             if s.name == f'{NODE_NS}/tyre_node: recording']
    return found[-1] if found else None


def stream_until_recording_fails(tester: Tester, wheels: tuple[str, ...],
                                 timeout: float = 60.0) -> DiagnosticStatus:
    """Send ticks on every wheel until /diagnostics says the recording failed."""
    t = tester
    deadline = time.monotonic() + timeout
    tick = 0
    while True:
        status = recording_status(t)
        if status is not None and status.level == DiagnosticStatus.ERROR:
            return status
        assert time.monotonic() < deadline, f'recording never failed: {status}'
        for i, wheel in enumerate(wheels):
            t.send(wheel, inputs_for(tick % 20, i))
        t.executor.spin_once(timeout_sec=0.002)
        tick += 1


def every_tick_still_answered(tester: Tester, wheels: tuple[str, ...], ticks: int = 20) -> None:
    t = tester
    for tick in range(ticks):
        n = {w: len(t.wrenches[w]) for w in wheels}
        for i, wheel in enumerate(wheels):
            t.send(wheel, inputs_for(tick, i))
        assert t.spin_until(lambda n=n: all(
            len(t.wrenches[w]) > n[w] for w in wheels)), f'tick {tick} not answered'


def start_recording_node(workdir: Path, bag: Path, wheels: tuple[str, ...]
                         ) -> tuple[NodeProcess, Tester]:
    proc = NodeProcess(workdir, NODE_NS, extra=('-p', f'record.path:={bag}',
                                                '-p', 'qos.reliability:=reliable'))
    tester = Tester()
    try:
        tester.publishers(NODE_NS, wheels)
        tester.listen(NODE_NS, wheels, diagnostics=True)
        tester.wait_discovery()
        tester.warm_up(wheels)
    except BaseException:
        tester.close()
        proc.kill()
        raise
    return proc, tester


def stop_node(proc: NodeProcess) -> str:
    rc = proc.stop()
    err = proc.stderr()
    assert rc == 0 and 'Traceback' not in err, err
    return str(err)


def test_node_goes_on_when_its_recording_disk_fills(small_tmpfs: Path, tmp_path: Path) -> None:
    bag = small_tmpfs / 'run'
    proc, t = start_recording_node(tmp_path, bag, WHEELS)
    try:
        status = stream_until_recording_fails(t, WHEELS)
        values = kv(status)
        assert str(bag) in status.message and 'No space left' in status.message
        assert values['path'] == str(bag) and 'No space left' in values['reason']
        assert values['state'] == 'stopped'
        every_tick_still_answered(t, WHEELS)
    finally:
        t.close()
        err = stop_node(proc)
    assert err.count('recording stopped') == 1, err  # logged once, as an error
    with open_bag(bag) as b:
        assert not b.truncated and b.message_count > 100
        wrenches = b.topics[f'{NODE_NS}/fl/wrench'].message_count
        assert wrenches > 10
    assert mcap_count(bag / 'run_0.mcap') == b.message_count


def test_node_goes_on_when_its_recording_directory_is_removed(tmp_path: Path) -> None:
    wheels = ('fl', 'fr')
    bag = tmp_path / 'run'
    proc, t = start_recording_node(tmp_path, bag, wheels)
    try:
        every_tick_still_answered(t, wheels, 5)
        shutil.rmtree(bag)
        status = stream_until_recording_fails(t, wheels, 30.0)
        assert 'removed' in kv(status)['reason']
        every_tick_still_answered(t, wheels)
    finally:
        t.close()
        err = stop_node(proc)
    assert 'removed' in err
