"""Test-wide environment: ROS 2 isolation and field type checks.

Set before anything imports rclpy: every message field is type-checked, discovery stays on
localhost, and this test process gets its own ROS_DOMAIN_ID (child processes inherit it)
so parallel runs cannot hear each other.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / 'shared'
REFDATA = SHARED / 'refdata'

os.environ['ROS_PYTHON_CHECK_FIELDS'] = '1'
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
os.environ.setdefault('MPLBACKEND', 'Agg')
_prefix = str(Path(sys.prefix))
if _prefix not in os.environ.get('AMENT_PREFIX_PATH', '').split(':'):
    os.environ['AMENT_PREFIX_PATH'] = ':'.join(
        p for p in (_prefix, os.environ.get('AMENT_PREFIX_PATH', '')) if p)
