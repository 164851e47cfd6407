"""Entry point of the ``tyre_node`` executable (``ros2 run tyre_ros tyre_node``).

Usage::

    tyre_node [--executor {events,single_threaded}] --ros-args --params-file tyre_node.yaml

``--executor`` overrides the ``executor`` parameter. SIGINT and SIGTERM shut the node down
cleanly (exit code 0): the callback that is running finishes first, so a tick is never cut
in half (its wrench published and recorded but not its patch) and the recording is closed
with everything the node published. A second signal stops at once. A bad parameter at
start-up is reported on one line (exit code 1).
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Sequence
from types import FrameType

import rclpy
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.utilities import remove_ros_args

from tyre_ros.core.errors import TyreRosError
from tyre_ros.node.ros_params import EXECUTORS

STARTUP_ERRORS = (TyreRosError, InvalidParameterValueException, InvalidParameterTypeException,
                  ParameterException, ValueError)
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
SPIN_TIMEOUT_S = 0.1  # the longest a stop request waits for the spin loop to notice it


class StopRequest:
    """SIGINT/SIGTERM as a request to stop between two callbacks.

    rclpy's own handlers (and Python's default SIGINT handler) raise ``KeyboardInterrupt``
    wherever the main thread happens to be, which can be half-way through a tick. These
    handlers only note the signal; the spin loop stops when the running callback returns.
    A second signal raises ``KeyboardInterrupt`` at once, for a node that does not stop.
    """

    def __init__(self) -> None:
        self.signal: int | None = None

    def install(self) -> None:
        for sig in STOP_SIGNALS:
            signal.signal(sig, self._handle)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.signal is not None:
            raise KeyboardInterrupt
        self.signal = signum

    @property
    def requested(self) -> bool:
        return self.signal is not None


def make_executor(kind: str) -> Executor:
    """``events`` -> ``rclpy.experimental.EventsExecutor`` when available, else single-threaded."""
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            return SingleThreadedExecutor()
        return EventsExecutor()
    if kind == 'single_threaded':
        return SingleThreadedExecutor()
    raise ValueError(f'executor {kind!r} is not one of {", ".join(EXECUTORS)}')


def spin(executor: Executor, stop: StopRequest) -> None:
    """Spin until a stop is requested or the context is shut down.

    The loop looks at ``stop`` at least every ``SPIN_TIMEOUT_S``. The single-threaded
    executor runs one callback per ``spin_once``. The EventsExecutor's ``spin_once`` also
    runs one event, and going back to Python after each cost ~8 % of the node's time at
    8000 inputs/s; its ``spin_until_future_complete`` with a timeout runs every event for
    that long in C++ instead (a fresh future each time: it is never completed, and one
    reused for hours would collect a done-callback per call). Its ``spin()`` is not used:
    in rclpy 7.1.6 it takes no timeout, busy-waits when idle and does not return on SIGINT.
    """
    if isinstance(executor, SingleThreadedExecutor):
        while rclpy.ok() and not stop.requested:
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        return
    while rclpy.ok() and not stop.requested:
        executor.spin_until_future_complete(Future(), timeout_sec=SPIN_TIMEOUT_S)


def _parse(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='tyre_node', description=__doc__.split('\n')[0])
    parser.add_argument('--executor', choices=EXECUTORS, default=None,
                        help='executor (overrides the executor parameter)')
    return parser.parse_args(list(argv))


def main(args: Sequence[str] | None = None) -> int:
    """Run ``TyreNode`` until SIGINT/SIGTERM; return the process exit code."""
    argv = list(sys.argv if args is None else args)
    options = _parse(remove_ros_args(argv)[1:])
    stop = StopRequest()
    stop.install()
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        from tyre_ros.node.tyre_node import TyreNode
        try:
            node = TyreNode()
        except STARTUP_ERRORS as exc:
            print(f'tyre_node: error: {exc}', file=sys.stderr)
            return 1
        except Exception:
            if not rclpy.ok():  # SIGINT/SIGTERM during start-up: a clean stop, not a crash
                return 0
            raise
        kind = options.executor or str(node.get_parameter('executor').value)
        executor = make_executor(kind)
        executor.add_node(node)
        node.get_logger().info(f'executor: {type(executor).__name__}')
        spin(executor, stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
