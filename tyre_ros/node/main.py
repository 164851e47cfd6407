"""Entry point of the ``tyre_node`` executable (``ros2 run tyre_ros tyre_node``).

Usage::

    tyre_node [--executor {events,single_threaded}] --ros-args --params-file tyre_node.yaml

``--executor`` overrides the ``executor`` parameter. SIGINT and SIGTERM shut the node down
cleanly (exit code 0): the callback that is running finishes first, so a tick is never cut
in half (its wrench published and recorded but not its patch) and the recording is closed
with everything the node published. A second signal stops at once.

A start-up error is one line on stderr, ``tyre_node: error: <file or key>: <reason>``, and
exit code 2, never a traceback: a params file that is missing, not a regular file, or that
rcl rejects (its reason, with PyYAML's line and column when PyYAML sees the problem too),
other invalid ROS arguments, a parameter value the validator rejects (it names the key), a
recording directory that cannot be created.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence
from pathlib import Path

import rclpy
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    NameValidationException,
    ParameterException,
)
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.utilities import remove_ros_args

from tyre_ros.core.errors import TyreRosError
from tyre_ros.node.ros_params import EXECUTORS
from tyre_ros.node.stop import StopRequest

STARTUP_ERRORS = (TyreRosError, InvalidParameterValueException, InvalidParameterTypeException,
                  ParameterException, NameValidationException, ValueError, OSError)
EXIT_STARTUP_ERROR = 2
SPIN_TIMEOUT_S = 0.1  # the longest a stop request waits for the spin loop to notice it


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


def params_files(argv: Sequence[str]) -> list[str]:
    """The ``--params-file`` arguments inside ``--ros-args`` sections of ``argv``."""
    files: list[str] = []
    in_ros = False
    tokens = iter(argv)
    for token in tokens:
        if token == '--ros-args':
            in_ros = True
        elif token == '--':
            in_ros = False
        elif in_ros and token == '--params-file':
            path = next(tokens, None)
            if path is not None:
                files.append(path)
    return files


def check_params_files(argv: Sequence[str]) -> None:
    """Every params file exists, is a regular file and can be read; else ``TyreRosError``."""
    for name in params_files(argv):
        path = Path(name)
        try:
            if not path.exists():
                raise TyreRosError('params file does not exist', source=name)
            if not path.is_file():
                raise TyreRosError('params file is not a regular file (a directory?)',
                                   source=name)
            with path.open('rb'):
                pass
        except OSError as exc:
            raise TyreRosError(f'params file cannot be read: {exc.strerror or exc}',
                               source=name) from None


def _yaml_problem(path: str) -> str:
    """PyYAML's view of a file rcl rejected: the problem with line and column, or ''."""
    try:
        import yaml
        text = Path(path).read_text(encoding='utf-8')
        yaml.safe_load(text)
    except ImportError:
        return ''
    except UnicodeDecodeError as exc:
        return f'not UTF-8 text ({exc.reason} at byte {exc.start})'
    except OSError as exc:
        return str(exc.strerror or exc)
    except RecursionError:
        return 'nested too deeply'
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = '' if mark is None else f' at line {mark.line + 1}, column {mark.column + 1}'
        return f'YAML: {exc.problem or exc.context}{where}'
    except yaml.YAMLError as exc:
        return f'YAML: {exc}'.replace('\n', ' ')
    return ''


def ros_args_error(exc: BaseException) -> str:
    """One line for an ``RCLInvalidROSArgsError``: the params file and rcl's reason."""
    text = re.sub(r',? at /[^,]*?\.c:\d+', '', str(exc)).replace('\n', ' ').strip()
    found = re.search(r"Couldn't parse params file: '--params-file (.*?)'\. Error: (.*)", text)
    if found is None:
        return f'invalid ROS arguments: {text}'
    path, reason = found.group(1), found.group(2).strip()
    detail = _yaml_problem(path)
    return f'{path}: params file rejected by rcl: {reason}' + (f' ({detail})' if detail else '')


def _parse(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='tyre_node', description=__doc__.split('\n')[0])
    parser.add_argument('--executor', choices=EXECUTORS, default=None,
                        help='executor (overrides the executor parameter)')
    return parser.parse_args(list(argv))


def main(args: Sequence[str] | None = None) -> int:
    """Run ``TyreNode`` until SIGINT/SIGTERM; return the process exit code."""
    argv = list(sys.argv if args is None else args)
    try:
        check_params_files(argv)
        options = _parse(remove_ros_args(argv)[1:])
        stop = StopRequest()
        stop.install()
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except TyreRosError as exc:
        return startup_error(str(exc))
    except _rclpy.RCLInvalidROSArgsError as exc:
        return startup_error(ros_args_error(exc))
    node = None
    try:
        from tyre_ros.node.tyre_node import TyreNode
        try:
            node = TyreNode()
        except STARTUP_ERRORS as exc:
            return startup_error(str(exc))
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


def startup_error(text: str) -> int:
    """Print ``tyre_node: error: <text>`` on one line; the start-up error exit code."""
    print('tyre_node: error: ' + ' '.join(text.split()), file=sys.stderr)
    return EXIT_STARTUP_ERROR


if __name__ == '__main__':
    sys.exit(main())
