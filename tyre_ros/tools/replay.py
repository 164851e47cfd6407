"""``tyre-ros replay``: push a recorded bag through the tyre model, offline."""

from __future__ import annotations

import argparse
import shutil
import sys
from collections.abc import Mapping
from typing import Any

import numpy as np

from tyre_ros.bag import open_bag
from tyre_ros.config import brush_mapping, read_yaml
from tyre_ros.core.conventions import SIGN_CONVENTION_TEXT
from tyre_ros.core.dynamics_state import DYNAMICS_MODES
from tyre_ros.core.errors import TyreRosError
from tyre_ros.core.params import BrushParams, parse_overrides
from tyre_ros.core.sync import POLICIES
from tyre_ros.replay.compare import compare_with_recorded
from tyre_ros.replay.engine import Replay, run_replay
from tyre_ros.replay.fast_output import parse_patches, write_bag
from tyre_ros.replay.inputs import plausibility_warnings, resolve
from tyre_ros.replay.output import write_csv
from tyre_ros.replay.stream import stream_replay
from tyre_ros.replay.vehicle import (
    add_vehicle_options,
    compare_vehicle_wrench,
    replay_from_args,
    wants_vehicle,
)
from tyre_ros.tools.common import (add_model_options, add_strict_option, check_writable_dir,
                                   check_writable_file, guarded_file, report_skips)
from tyre_ros.tools.progress import Progress

EPILOG = '''\
Inputs: by default the tyre_node topics <ns>/<wheel>/{speed,slip,alpha,fz[,camber]}
(std_msgs/Float64) found in the bag. Bags from other stacks: --map NAME=TOPIC[:field.path]
takes any numeric field of any message (speed=/odom:twist.twist.linear.x), --map NAME=NUMBER
fixes one (fz=4000); NAME may be prefixed by a wheel (fl.fz=4200); --wheels names them
(without either, the one wheel is named 'wheel'). A mapped series outside the input's
plausible range (|slip| > 5, |alpha| > pi/2, |speed| > 150 m/s, fz < 0 or > 1e5 N,
|camber| > pi/2) is warned about, naming the topic and field.
A JointState element by joint name, scaled: speed=/joint_states:velocity[fl_wheel_joint]*0.31.

Vehicle bags (nav_msgs/Odometry + sensor_msgs/JointState [+ sensor_msgs/Imu], or a
recording of tyre_node with inputs: vehicle): --vehicle FILE (default: the recorded
vehicle.* parameters) and the topic options; chosen by itself for a bag with odometry and
joint states and no wheel topics. Outputs then include <ns>/vehicle_wrench.

Parameters: those the node recorded on /parameter_events (start-up values and every live
change, applied where they happened), then --model/--params/--set/--tir on top; without
recorded parameters, the node defaults and the options.

Memory: a run with one parameter set, publish_on all_inputs or any_input and no --csv or
--compare streams window by window (the report says "streamed"; memory stays flat); live
changes, timer, recorded resets, vehicle bags, .db3, --csv and --compare hold the whole run
in memory (~0.3 GiB per million wheel samples).

'''


def register(sub: Any) -> None:
    parser = sub.add_parser('replay', help='replay a bag through the model offline',
                            description=__doc__, epilog=EPILOG + SIGN_CONVENTION_TEXT,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('bag', nargs='+',
                        help='rosbag2 directory, .mcap or .db3 file; several, or a directory '
                             'of bags: one output bag each under --out')
    parser.add_argument('--out', required=True, help='output bag directory (rosbag2 MCAP)')
    parser.add_argument('--csv', metavar='FILE', help='also write a flat CSV table')
    parser.add_argument('--patches', nargs='+', metavar='all|none|every N',
                        help='patch messages: all (as the node, default), none, or every '
                             'N-th valid sample')
    parser.add_argument('--jobs', type=int, default=1,
                        help='bags replayed at once (several bags; 0 = one per core)')
    add_model_options(parser)
    parser.set_defaults(model=None)
    parser.add_argument('--map', dest='maps', action='append', default=[],
                        metavar='NAME=SOURCE', help='input source (repeatable), see below')
    parser.add_argument('--wheels', nargs='+',
                        help='wheel names (default: from the bag, else the WHEEL. prefixes of '
                             "--map; --map without prefixes and without --wheels: one wheel "
                             "named 'wheel', outputs <ns>/wheel/wrench)")
    parser.add_argument('--namespace', help='topic prefix of the wheel topics (default: the '
                                            'one with most wheel inputs)')
    parser.add_argument('--publish-on', choices=POLICIES,
                        help='alignment policy (default: recorded, else all_inputs)')
    parser.add_argument('--input-timeout', type=float, help='stale input age [s]')
    parser.add_argument('--dynamics', choices=DYNAMICS_MODES,
                        help='tyre dynamics for the whole run (default: as recorded, else '
                             'steady); relaxation runs a steady recording through the '
                             'relaxation lengths')
    parser.add_argument('--ignore-recorded-params', action='store_true',
                        help='do not apply the parameters recorded in the bag')
    parser.add_argument('--fast', action='store_true',
                        help='numpy path (agrees to ~1e-12 relative, not bit for bit, with '
                             'what the node computes)')
    parser.add_argument('--compare', action='store_true',
                        help='compare with the wrenches recorded in the bag and report')
    add_strict_option(parser)
    add_vehicle_options(parser)
    parser.set_defaults(func=run)


def _brush(mapping: Mapping[str, Any], source: str) -> dict[str, Any]:
    """Only the given brush keys, each through the core validator (named errors)."""
    checked = BrushParams.from_mapping(mapping, source=source)
    return {f'brush.{key}': getattr(checked, str(key)) for key in mapping}


def overrides_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """The node parameters the options set explicitly (validated by the model builder)."""
    out: dict[str, Any] = {}
    if args.params:
        document = guarded_file(args.params, lambda: read_yaml(args.params))
        out.update(_brush(brush_mapping(document, source=args.params), args.params))
    out.update(_brush(parse_overrides(args.overrides), '--set'))
    if args.model:
        out['model'] = args.model
    if args.tir:
        out['magic_formula.tir_file'] = args.tir
    if args.publish_on:
        out['publish_on'] = args.publish_on
    if args.input_timeout is not None:
        out['input_timeout'] = float(args.input_timeout)
    if args.dynamics:
        out['dynamics'] = args.dynamics
    return out


def run(args: argparse.Namespace) -> int:
    from tyre_ros.replay.many import run_many
    return run_many(args, run_one)


def _streamed(args: argparse.Namespace, bag: Any, layout: Any, report: Any) -> int:
    """The report of a streamed replay (``replay.stream``), as ``run_one`` prints it."""
    for warning in report.warnings:
        print(f'tyre-ros replay: warning: {warning}', file=sys.stderr)
    if report_skips(bag, 'replay', args.strict):
        shutil.rmtree(args.out, ignore_errors=True)   # --strict: nothing written
        return 1
    skipped = bag.skip_summary()
    if isinstance(getattr(args, 'summary', None), dict):   # several bags: the totals
        args.summary.update(samples=report.samples, messages=sum(report.counts.values()))
    print(f'tyre-ros replay: {report.samples} wheel samples from {args.bag} '
          f'({", ".join(layout.wheels)}; publish_on={report.policy}; '
          f'1 parameter segment(s); streamed in {report.windows} window(s)) -> {args.out}',
          file=sys.stderr)
    for note in report.notes:
        print(f'  {note}', file=sys.stderr)
    for topic, count in sorted(report.counts.items()):
        print(f'  {topic}: {count}', file=sys.stderr)
    if skipped:
        print(f'  warning: input incomplete: skipped {skipped}', file=sys.stderr)
    if report.invalid:
        print(f'  {report.invalid} invalid sample(s) published no wrench (see --csv status)',
              file=sys.stderr)
    return 0


def run_one(args: argparse.Namespace) -> int:
    """One bag (``args.bag``, a path) to ``args.out``."""
    try:
        patches = parse_patches(args.patches)
    except ValueError as exc:
        raise TyreRosError(str(exc)) from None
    overrides = overrides_from_args(args)
    check_writable_dir(args.out, '--out')  # now, not after the whole replay
    if args.csv:
        check_writable_file(args.csv, '--csv')
    with open_bag(args.bag) as bag:
        for warning in bag.warnings:
            print(f'tyre-ros replay: warning: {warning}', file=sys.stderr)
        progress = Progress(bag.message_count, 'reading')
        replay: Replay
        if wants_vehicle(bag, args):
            replay = replay_from_args(bag, args, overrides, progress)
            layout = replay.layout
        else:
            layout = resolve(bag, args.maps, args.wheels, args.namespace)
            if not (args.csv or args.compare):   # window by window, when the run allows
                streamed = stream_replay(bag, layout, args.out, overrides=overrides,
                                         use_recorded=not args.ignore_recorded_params,
                                         exact=not args.fast, patches=patches,
                                         progress=progress)
                if streamed is not None:
                    progress.done()
                    return _streamed(args, bag, layout, streamed)
            replay = run_replay(bag, layout, overrides=overrides,
                                use_recorded=not args.ignore_recorded_params,
                                exact=not args.fast, progress=progress)
            for warning in plausibility_warnings(layout, {
                    (w, n): v for w, data in replay.wheels.items()
                    for n, v in data.inputs.items()}):
                print(f'tyre-ros replay: warning: {warning}', file=sys.stderr)
        progress.done()
        if report_skips(bag, 'replay', args.strict):
            return 1  # --strict: part of the bag was unreadable; nothing written
        skipped = bag.skip_summary()
        report = compare_with_recorded(bag, replay) if args.compare else None
        vehicle_report = compare_vehicle_wrench(bag, replay) if args.compare else None
    counts = write_bag(replay, args.out, patches=patches)
    if isinstance(getattr(args, 'summary', None), dict):   # several bags: the totals
        args.summary.update(samples=replay.samples, messages=sum(counts.values()))
    print(f'tyre-ros replay: {replay.samples} wheel samples from {args.bag} '
          f'({", ".join(layout.wheels)}; publish_on={replay.policy}; '
          f'{len(replay.segments)} parameter segment(s)) -> {args.out}', file=sys.stderr)
    for note in replay.notes:
        print(f'  {note}', file=sys.stderr)
    for topic, count in sorted(counts.items()):
        print(f'  {topic}: {count}', file=sys.stderr)
    if skipped:
        print(f'  warning: input incomplete: skipped {skipped}', file=sys.stderr)
    if args.csv:
        rows = write_csv(replay, args.csv)
        print(f'  {rows} rows -> {args.csv}', file=sys.stderr)
    invalid = sum(int(np.count_nonzero(w.column('status'))) for w in replay.wheels.values())
    if invalid:
        print(f'  {invalid} invalid sample(s) published no wrench (see --csv status)',
              file=sys.stderr)
    if report is not None:
        print(report.text(), file=sys.stderr)
        if vehicle_report is not None:
            print(vehicle_report.text(), file=sys.stderr)
        return 0 if report.identical and (vehicle_report is None or vehicle_report.same) \
            else 1
    return 0
