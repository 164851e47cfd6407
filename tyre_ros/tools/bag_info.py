"""``tyre-ros bag-info BAG``: what a rosbag2 bag (directory or .mcap) holds."""

from __future__ import annotations

import argparse
import datetime as dt
import sys
from typing import Any

from tyre_ros.bag.reader import open_bag
from tyre_ros.tools.common import add_strict_option, report_skips

NS_PER_S = 1_000_000_000


def _iso(ns: int | None) -> str:
    if ns is None:
        return '-'
    try:
        stamp = dt.datetime.fromtimestamp(ns // NS_PER_S, tz=dt.UTC)
    except (OverflowError, OSError, ValueError):
        return f'({ns} ns)'
    return f'{stamp:%Y-%m-%dT%H:%M:%S}.{ns % NS_PER_S:09d}Z ({ns} ns)'


def run(args: argparse.Namespace) -> int:
    out = sys.stdout
    with open_bag(args.bag) as bag:
        bag.verify()  # every chunk read and checked: the counts below are those of the data
        skips = bag.skips
        print(f'Path:          {bag.path}', file=out)
        print(f'Storage:       {bag.storage}'
              + (f' (ros_distro {bag.ros_distro})' if bag.ros_distro else ''), file=out)
        for file, library in zip(bag.files, bag.libraries, strict=True):
            print(f'File:          {file.name} ({file.stat().st_size} B, written by {library})',
                  file=out)
        if bag.metadata is not None:
            print(f'Metadata:      metadata.yaml version {bag.metadata.version}', file=out)
        print(f'Duration:      {bag.duration_ns / NS_PER_S:.9f} s', file=out)
        print(f'Start:         {_iso(bag.start_time_ns)}', file=out)
        print(f'End:           {_iso(bag.end_time_ns)}', file=out)
        print(f'Messages:      {bag.message_count}'
              + (' (readable ones; see Skipped)' if skips else ''), file=out)
        print(f'Topics:        {len(bag.topics)}', file=out)
        width = max((len(t.name) for t in bag.topics.values()), default=5)
        for topic in bag.topics.values():
            print(f'  {topic.name:<{width}}  {topic.msg_type}  count {topic.message_count}  '
                  f'{topic.serialization_format}  QoS: {topic.qos_summary}', file=out)
        print('Verified:      ' + (f'{len(skips)} damaged part(s), see Skipped' if skips
                                   else 'every chunk read (CRC, decompression)'), file=out)
        if skips:
            print(f'Skipped:       {bag.skip_summary()}', file=out)
            for item in skips:
                print(f'  {item.text()}', file=out)
        if bag.truncated and not skips:
            print('Warning:       truncated/recovered: the file was cut off; listed and '
                  'readable: every complete chunk', file=out)
        for warning in bag.warnings:
            print(f'Warning:       {warning}', file=out)
        for note in bag.disagreements:
            print(f'Disagreement:  {note}', file=out)
        out.flush()
        return report_skips(bag, 'bag-info', args.strict) if skips else 0


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        'bag-info', help='show what a rosbag2 bag (directory or .mcap) holds',
        description='List topics, types, counts, QoS and time span of a rosbag2 bag; reports '
                    'truncated files, damaged chunks (every chunk is read and checked first, '
                    'so the counts are those of the readable data) and metadata.yaml '
                    'disagreements. The MCAP file wins.')
    parser.add_argument('bag', help='bag directory or .mcap file')
    add_strict_option(parser)
    parser.set_defaults(func=run)
