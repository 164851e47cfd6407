"""Test-wide environment: ROS 2 isolation and field type checks.

Set before anything imports rclpy: every message field is type-checked, discovery stays on
localhost, and this test process gets its own ROS_DOMAIN_ID (child processes inherit it)
so parallel runs cannot hear each other.
"""

from __future__ import annotations

import os
import subprocess
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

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


@pytest.fixture
def small_tmpfs(tmp_path: Path) -> Iterator[Path]:
    """A 600 KiB tmpfs, a really full disk (needs root and mount); skipped where it cannot
    be mounted."""
    mnt = tmp_path / f'tmpfs_{uuid.uuid4().hex[:8]}'
    mnt.mkdir()
    try:
        done = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=600k', 'tmpfs', str(mnt)],
                              capture_output=True, timeout=10)
    except (OSError, subprocess.SubprocessError) as exc:
        pytest.skip(f'cannot mount a tmpfs: {exc}')
    if done.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs: {done.stderr.decode(errors="replace").strip()}')
    try:
        yield mnt
    finally:
        subprocess.run(['umount', '-l', str(mnt)], capture_output=True, timeout=10)
