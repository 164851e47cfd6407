"""What the end-to-end node benchmarks share (``bench_node.py``, ``bench_vehicle_node.py``):
the ROS environment, the receiver's wait/spin/drain loops, the node's CPU share from
/proc, the publisher's figures, decoding the received wrenches and the percentiles."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / 'config' / 'tyre_node.yaml'
WHEELS = ('fl', 'fr', 'rl', 'rr')
FZ0 = 3000.0
CLK_TCK = os.sysconf('SC_CLK_TCK')
CPU_SAMPLE_NS = 50_000_000


def decode_wrenches(received: list[tuple[bytes, int]]) -> list[tuple[int, int, int]]:
    """(tick, receive time, stamp in ns) of received serialized WrenchStamped: the tick is
    ``force.z - FZ0``; decoded with the package's CDR field extractor."""
    from tyre_ros.bag.cdr import FieldExtractor
    from tyre_ros.bag.msgdefs import full_definition_text
    if not received:
        return []
    schema = 'geometry_msgs/msg/WrenchStamped'
    text = full_definition_text(schema)
    raws = [raw for raw, _ in received]
    fz, sec, nanosec = (FieldExtractor(schema, text, path).extract_many(raws)
                        for path in ('wrench.force.z', 'header.stamp.sec',
                                     'header.stamp.nanosec'))
    return [(int(round(z - FZ0)), t_rx, int(s) * 1_000_000_000 + int(n))
            for (_, t_rx), z, s, n in zip(received, fz.tolist(), sec.tolist(),
                                          nanosec.tolist(), strict=True)]


def percentiles(values: list[float]) -> tuple[float, float]:
    """(p50, p99) of ``values``; NaN for none."""
    values = sorted(values)
    if not values:
        return float('nan'), float('nan')
    return values[len(values) // 2], values[min(len(values) - 1, int(0.99 * len(values)))]


def ros_env() -> dict[str, str]:
    """The environment of this process (the receiver) and its children: localhost
    discovery, an own domain, this venv on AMENT_PREFIX_PATH, no field checks."""
    env = os.environ  # this process (the receiver) and the children share the settings
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))
    prefix = sys.prefix
    env['AMENT_PREFIX_PATH'] = prefix + (':' + env['AMENT_PREFIX_PATH']
                                         if env.get('AMENT_PREFIX_PATH') else '')
    env.pop('ROS_PYTHON_CHECK_FIELDS', None)  # measure the production path
    return dict(env)


def cpu_s(pid: int) -> float:
    """CPU time (user + system) of process ``pid`` so far [s]."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def wait_for_node(ex: Any, subs: list[Any], timeout_s: float = 30.0) -> None:
    """Spin until every subscription has a publisher: the node's outputs matched before any
    tick (a slow start lost the first ticks)."""
    deadline = time.monotonic() + timeout_s
    while any(sub.get_publisher_count() == 0 for sub in subs):
        if time.monotonic() > deadline:
            raise SystemExit('the node did not appear')
        ex.spin_once(timeout_sec=0.05)


def spin_while(ex: Any, pub: subprocess.Popen[Any], node_pid: int
               ) -> list[tuple[int, float]]:
    """Spin the receiver while the publisher process runs; returns the node's CPU time
    sampled every ``CPU_SAMPLE_NS`` as (ns, s) pairs."""
    cpu_samples = []
    next_cpu = 0
    while pub.poll() is None:
        ex.spin_once(timeout_sec=0.05)  # one event per call
        now = time.time_ns()
        if now >= next_cpu:  # not after every wrench: /proc reads delay the next one
            cpu_samples.append((now, cpu_s(node_pid)))
            next_cpu = now + CPU_SAMPLE_NS
    return cpu_samples


def drain(ex: Any, received: dict[str, list[tuple[bytes, int]]]) -> None:
    """Spin until nothing new arrives for 0.5 s (at most 3 s), so that wrenches still
    queued in the receiver are not counted as lost."""
    hard_end = time.monotonic() + 3.0
    quiet_end = time.monotonic() + 0.5
    count = sum(len(v) for v in received.values())
    while time.monotonic() < min(quiet_end, hard_end):
        ex.spin_once(timeout_sec=0.02)
        now_count = sum(len(v) for v in received.values())
        if now_count != count:
            count = now_count
            quiet_end = time.monotonic() + 0.5


def publisher_figures(pub: subprocess.Popen[Any], out: str) -> dict[str, Any]:
    """What the finished publisher process wrote to ``out`` (the file is removed)."""
    if pub.returncode != 0:
        raise SystemExit(f'publisher failed ({pub.returncode})')
    data: dict[str, Any] = json.loads(Path(out).read_text())
    os.unlink(out)
    return data


def measure_rate(ex: Any, script: str, ns: str, rate: float, duration: float,
                 env: dict[str, str], node_pid: int,
                 received: dict[str, list[tuple[bytes, int]]]
                 ) -> tuple[dict[str, Any], list[tuple[int, float]]]:
    """One rate: ``received`` emptied, the publisher role of ``script`` (``--role publish``)
    run as a process while the receiver spins, then drained. Returns the publisher's
    figures and the node's CPU samples."""
    for messages in received.values():
        messages.clear()
    with tempfile.NamedTemporaryFile(suffix='.json', delete=False) as f:
        out = f.name
    pub = subprocess.Popen(
        [sys.executable, script, '--role', 'publish', '--ns', ns, '--rate',
         str(rate), '--duration', str(duration), '--out', out], env=env)
    cpu_samples = spin_while(ex, pub, node_pid)
    drain(ex, received)
    return publisher_figures(pub, out), cpu_samples


def cpu_share(cpu_samples: list[tuple[int, float]], t0: int, t1: int) -> float:
    """The node's CPU share (1 = one core) between ``t0`` and ``t1`` [ns]; NaN with fewer
    than two samples inside."""
    inside = [(t, c) for t, c in cpu_samples if t0 <= t <= t1]
    return ((inside[-1][1] - inside[0][1]) / ((inside[-1][0] - inside[0][0]) * 1e-9)
            if len(inside) > 1 else float('nan'))


class Receiver:
    """The measuring process: rclpy initialised, node ``name`` with one reliable raw
    ``WrenchStamped`` subscription per ``topics`` entry (key -> topic name), on an
    EventsExecutor. ``received[key]``: (bytes, receive time [ns]) per message."""

    def __init__(self, name: str, topics: dict[str, str]) -> None:
        import rclpy
        from geometry_msgs.msg import WrenchStamped
        from rclpy.experimental import EventsExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        rclpy.init()
        self.node = rclpy.create_node(name)
        received: dict[str, list[tuple[bytes, int]]] = {key: [] for key in topics}
        self.received = received
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.subs = []
        for key, topic in topics.items():
            # raw: the receiver only takes its timestamp and keeps the bytes (it shares the
            # 2 cores, so its own work must add as little as possible); decoded after the run
            def cb(raw: bytes, key: str = key) -> None:
                received[key].append((raw, time.time_ns()))
            self.subs.append(self.node.create_subscription(WrenchStamped, topic, cb, qos,
                                                           raw=True))
        self.ex = EventsExecutor()
        self.ex.add_node(self.node)

    def wait_for_node(self) -> None:
        wait_for_node(self.ex, self.subs)

    def measure(self, script: str, ns: str, rate: float, duration: float,
                env: dict[str, str], node_pid: int
                ) -> tuple[dict[str, Any], list[tuple[int, float]]]:
        """``measure_rate`` on this receiver."""
        return measure_rate(self.ex, script, ns, rate, duration, env, node_pid, self.received)

    def close(self) -> None:
        import rclpy
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.shutdown()


def stop_node(node_proc: subprocess.Popen[Any]) -> None:
    """SIGINT to the node; killed when it has not stopped after 10 s."""
    node_proc.send_signal(2)
    try:
        node_proc.wait(10)
    except subprocess.TimeoutExpired:
        node_proc.kill()
