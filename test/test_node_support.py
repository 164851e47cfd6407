"""Helpers for the tyre_node tests (no tests here): the node as a child process, a tester.

The node runs from its console script with the shipped params file, in its own namespace;
the tester is an rclpy node in its own context. Every wait is bounded and waits for a
condition (discovery: matched counts; data: messages received), never a blind sleep.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, TypeVar

import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

REPO = Path(__file__).resolve().parents[1]
PARAMS = REPO / 'config' / 'tyre_node.yaml'
#: ``input_timeout`` of the shipped params file
SHIPPED_INPUT_TIMEOUT = float(
    yaml.safe_load(PARAMS.read_text())['/**/tyre_node']['ros__parameters']['input_timeout'])
#: The load of the warm-up tick: no test tick uses it, so its answers are recognisable.
WARM_UP_FZ = 2345.0
WARM_UP_INPUTS = {'speed': 10.0, 'slip': -0.1, 'alpha': 0.08, 'fz': WARM_UP_FZ}
NODE_EXE = Path(sys.prefix) / 'bin' / 'tyre_node'
INPUTS = ('speed', 'slip', 'alpha', 'fz')
WHEELS = ('fl', 'fr', 'rl', 'rr')
T = TypeVar('T')
RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST)
BEST_EFFORT = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT,
                         history=HistoryPolicy.KEEP_LAST)


class NodeProcess:
    """``tyre_node`` started from its console script; always stopped by ``stop``/``kill``."""

    def __init__(self, workdir: Path, namespace: str, extra: Sequence[str] = (),
                 params_file: Path = PARAMS, args: Sequence[str] = ()) -> None:
        if not NODE_EXE.exists():
            pytest.skip(f'{NODE_EXE} missing: pip install --no-deps --no-build-isolation -e .')
        self.namespace = namespace
        self.stdout_path = workdir / f'{namespace.strip("/")}.stdout'
        self.stderr_path = workdir / f'{namespace.strip("/")}.stderr'
        cmd = [str(NODE_EXE), *args, '--ros-args', '--params-file', str(params_file),
               '-r', f'__ns:={namespace}', *extra]
        env = dict(os.environ, PYTHONUNBUFFERED='1', RCUTILS_LOGGING_BUFFERED_STREAM='0')
        with open(self.stdout_path, 'wb') as out, open(self.stderr_path, 'wb') as err:
            self.proc = subprocess.Popen(cmd, stdout=out, stderr=err, env=env, cwd=REPO)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 15.0) -> int:
        """Send ``sig`` and wait; kill after ``timeout``. Returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        return self.proc.returncode

    def stop_clean(self, sig: int = signal.SIGINT) -> str:
        """``stop(sig)``, asserting exit code 0 and no traceback; returns the stderr."""
        rc = self.stop(sig)
        err = self.stderr()
        assert rc == 0, err
        assert 'Traceback' not in err, err
        return err

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)

    def stderr(self) -> str:
        return self.stderr_path.read_text(errors='replace')

    def stdout(self) -> str:
        return self.stdout_path.read_text(errors='replace')


class Tester:
    """An rclpy node in its own context that talks to the node under test."""

    __test__ = False

    def __init__(self, name: str = 'tester') -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.wrenches: dict[str, list[WrenchStamped]] = defaultdict(list)
        self.patches: dict[str, list[DiagnosticArray]] = defaultdict(list)
        self.diagnostics: list[DiagnosticArray] = []
        self.pubs: dict[tuple[str, str], Any] = {}
        self.subs: list[Any] = []
        self.warming_up = False
        #: stamps of the answers to warm-up ticks (recognised by their load, WARM_UP_FZ)
        self.warm_up_stamps: set[tuple[int, int]] = set()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def spin_until(self, predicate: Callable[[], bool], timeout: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout
        while True:
            if predicate():
                return True
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def publishers(self, ns: str, wheels: Iterable[str], qos: QoSProfile = RELIABLE,
                   inputs: Iterable[str] = INPUTS) -> None:
        for wheel in wheels:
            for name in inputs:
                self.pubs[(wheel, name)] = self.node.create_publisher(
                    Float64, f'{ns}/{wheel}/{name}', qos)

    def listen(self, ns: str, wheels: Iterable[str], diagnostics: bool = False) -> None:
        for wheel in wheels:
            self.subs.append(self.node.create_subscription(
                WrenchStamped, f'{ns}/{wheel}/wrench',
                lambda m, w=wheel: self._on_wrench(w, m), RELIABLE))
            self.subs.append(self.node.create_subscription(
                DiagnosticArray, f'{ns}/{wheel}/patch',
                lambda m, w=wheel: self._on_patch(w, m), RELIABLE))
        if diagnostics:
            self.subs.append(self.node.create_subscription(
                DiagnosticArray, '/diagnostics', self.diagnostics.append, RELIABLE))

    def _on_wrench(self, wheel: str, msg: WrenchStamped) -> None:
        if msg.wrench.force.z == WARM_UP_FZ:
            self.warm_up_stamps.add((msg.header.stamp.sec, msg.header.stamp.nanosec))
            if not self.warming_up:
                return  # a late answer to a resent warm-up tick: not the test's
        self.wrenches[wheel].append(msg)

    def _on_patch(self, wheel: str, msg: DiagnosticArray) -> None:
        stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        if self.warming_up or stamp not in self.warm_up_stamps:
            self.patches[wheel].append(msg)

    def wait_discovery(self, timeout: float = 20.0) -> None:
        """Every input publisher and every subscription matched."""
        ok = self.spin_until(lambda: all(p.get_subscription_count() > 0
                                         for p in self.pubs.values())
                             and all(s.get_publisher_count() > 0 for s in self.subs
                                     if 'diagnostics' not in s.topic_name), timeout)
        assert ok, 'discovery of tyre_node did not complete'

    def warm_up(self, wheels: Iterable[str], timeout: float = 20.0,
                input_timeout: float = SHIPPED_INPUT_TIMEOUT) -> None:
        """Resend one valid tick until every wheel answers (best-effort links need the
        subscriber side to have matched too), then forget those wrenches.

        A resent tick whose first copy was only late reaches the node twice. Late answers
        carry the warm-up load and are dropped, with their patches, when they arrive. The
        duplicated inputs matter too: under ``all_inputs`` an input received twice would
        pair with the next tick's other three inputs. So after a resend the warm-up waits
        out the node's ``input_timeout``; the duplicate is then stale, that pairing is
        withheld, and the test's first tick computes from its own four inputs (timer mode
        does not pair: pass 0)."""
        wheels = list(wheels)
        deadline = time.monotonic() + timeout
        self.warming_up = True
        sends = 0
        while not all(self.wrenches[w] for w in wheels):
            assert time.monotonic() < deadline, f'no wrench for {wheels} during warm-up'
            for w in wheels:
                if not self.wrenches[w]:
                    self.send(w, WARM_UP_INPUTS)
            sends += 1
            self.spin_until(lambda: all(self.wrenches[w] for w in wheels), 0.3)
        self.spin_for(0.05 if sends == 1 else input_timeout + 0.2)
        self.warming_up = False
        for w in wheels:
            self.wrenches[w].clear()
            self.patches[w].clear()

    def send(self, wheel: str, values: dict[str, float]) -> None:
        for name, value in values.items():
            self.pubs[(wheel, name)].publish(Float64(data=float(value)))

    def wheel_diagnostics(self, node_name: str, wheel: str) -> list[Any]:
        """Statuses ``<fully qualified node name>: <wheel>``; a ``node_name`` without a
        leading ``/`` matches that node in any namespace."""
        wanted = f'{node_name}: {wheel}'
        return [s for arr in self.diagnostics for s in arr.status
                if s.name == wanted or (not node_name.startswith('/')
                                        and s.name.endswith('/' + wanted))]

    def latest_level(self, wheel: str, node_name: str = 'tyre_node') -> int | None:
        statuses = self.wheel_diagnostics(node_name, wheel)
        return statuses[-1].level if statuses else None


def drive_and_stop(proc: NodeProcess, tester: Any, work: Callable[[], T]) -> tuple[T, str]:
    """``work()`` against the running node, then the tester closed and the node stopped
    cleanly (``stop_clean``); the node is killed when ``work`` fails. Returns what ``work``
    returned and the node's stderr."""
    try:
        result = work()
    except BaseException:
        proc.kill()
        raise
    finally:
        tester.close()
    return result, proc.stop_clean()


def kv(status: Any) -> dict[str, str]:
    return {v.key: v.value for v in status.values}


def stamp_ns(msg: Any) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def inputs_for(tick: int, wheel_index: int) -> dict[str, float]:
    """Distinct, valid inputs per tick and wheel (partial sliding, combined slip)."""
    return {'speed': 10.0 + 0.5 * tick + wheel_index, 'slip': -0.1 + 0.013 * tick,
            'alpha': 0.08 - 0.007 * tick + 0.01 * wheel_index,
            'fz': 3000.0 + 111.0 * tick + 250.0 * wheel_index}
