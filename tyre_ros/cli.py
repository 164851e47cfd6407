"""``tyre-ros``: the command-line front end. Each subcommand lives in its own module under
``tyre_ros.tools`` and exposes ``register(subparsers)``, which adds its parser and sets
``func`` (called with the parsed arguments, returns the exit status)."""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from tyre_ros.core.conventions import SIGN_CONVENTION_TEXT
from tyre_ros.core.errors import TyreRosError

#: subcommand modules, in the order ``--help`` lists them
COMMAND_MODULES = (
    'tyre_ros.tools.eval_cmd',
    'tyre_ros.tools.bag_info',
    'tyre_ros.tools.replay',
    'tyre_ros.tools.play',
    'tyre_ros.tools.demo',
    'tyre_ros.tools.fit_cmd',
    'tyre_ros.tools.plot_cmd',
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='tyre-ros', description='Tyre models for ROS 2: evaluate, replay, record.',
        epilog=SIGN_CONVENTION_TEXT, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    sub.required = True
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:
                raise
            continue
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except TyreRosError as exc:
        print(f'tyre-ros {args.command}: error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # the reader of the output went away (tyre-ros bag-info BAG | head): stop quietly,
        # as Unix tools do; stdout to /dev/null so the flush at exit does not complain
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):
            pass
        return 0


if __name__ == '__main__':
    sys.exit(main())
