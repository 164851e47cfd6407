"""The package is a proper ament_python package: metadata agrees, and colcon builds it into
the layout that `ros2 run` and `ros2 launch` look in."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_package_xml_declares_what_the_code_imports() -> None:
    root = ET.parse(REPO / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'tyre_ros'
    assert root.findtext('export/build_type') == 'ament_python'
    deps = {e.text for e in root.findall('exec_depend')}
    assert {'rclpy', 'geometry_msgs', 'std_msgs', 'diagnostic_msgs', 'rcl_interfaces',
            'python3-numpy', 'python3-yaml'} <= deps
    tests = {e.text for e in root.findall('test_depend')}
    assert {'python3-pytest', 'python3-hypothesis'} <= tests
    assert (REPO / 'resource' / 'tyre_ros').exists()
    assert (REPO / 'LICENSE').is_file() and root.findtext('license') == 'Apache-2.0'
    assert 'Apache License' in (REPO / 'LICENSE').read_text(encoding='utf-8')[:200]


ROSDEP = REPO.parent / 'shared' / 'refdata' / 'rosdep'


def _keys(*names: str) -> set[str]:
    keys: set[str] = set()
    for name in names:
        for line in (ROSDEP / name).read_text(encoding='utf-8').splitlines():
            if line.strip() and not line.startswith('#'):
                keys.add(line.strip())
    return keys


def test_every_package_xml_dependency_is_a_rosdep_key_or_a_jazzy_package() -> None:
    if not (ROSDEP / 'jazzy-packages.txt').is_file():
        pytest.skip(f'{ROSDEP} is not here')
    known = _keys('base-keys.txt', 'python-keys.txt', 'jazzy-packages.txt')
    assert {'rclpy', 'python3-numpy', 'mcap-ros2-support'} <= known  # the lists are real
    assert 'python3-zstandard' not in known
    root = ET.parse(REPO / 'package.xml').getroot()
    deps = [(e.tag, e.text) for e in root.iter() if e.tag.endswith('depend')]
    assert deps
    unknown = [(tag, text) for tag, text in deps if text not in known]
    assert not unknown, f'rosdep install would fail on {unknown}'


def _sources(dest: Path) -> None:
    skip = {'.venv', '.git', 'build', 'install', 'log', '.pytest_cache', '.mypy_cache',
            '.ruff_cache', '.hypothesis', '__pycache__'}
    shutil.copytree(REPO, dest, ignore=lambda d, names: [
        n for n in names if n in skip or n.endswith('.egg-info')])


@pytest.mark.slow
def test_colcon_build_installs_scripts_and_share_files(tmp_path: Path) -> None:
    colcon = Path(sys.executable).with_name('colcon')
    if not colcon.exists():
        pytest.skip('colcon is not installed in this environment')
    _sources(tmp_path / 'src' / 'tyre_ros')
    env = dict(os.environ, COLCON_HOME=str(tmp_path / '.colcon'))
    proc = subprocess.run([str(colcon), 'build', '--base-paths', 'src', '--event-handlers',
                           'console_direct-'], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    prefix = tmp_path / 'install' / 'tyre_ros'
    # `ros2 run tyre_ros <exe>` looks in <prefix>/lib/<package>/
    for exe in ('tyre_node', 'tyre-ros'):
        assert os.access(prefix / 'lib' / 'tyre_ros' / exe, os.X_OK), exe
    # `ros2 launch` and get_package_share_directory look in <prefix>/share/<package>/
    share = prefix / 'share' / 'tyre_ros'
    for rel in ('package.xml', 'config/tyre_node.yaml', 'launch/tyre_node.launch.py'):
        assert (share / rel).is_file(), rel
    assert list((share / 'config' / 'tyres').glob('*.tir')), 'shipped .tir files'
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' /
            'tyre_ros').is_file()
    site = next(prefix.glob('lib/python3*/site-packages'))
    for rel in ('tyre_ros/core/brush.py', 'tyre_ros/node/main.py', 'tyre_ros/bag/__init__.py'):
        assert (site / rel).is_file(), rel
    # the installed console script runs from the install space
    env['PYTHONPATH'] = str(site)
    out = subprocess.run([str(prefix / 'lib' / 'tyre_ros' / 'tyre-ros'), '--help'], env=env,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and 'eval' in out.stdout, out.stderr
    # and ament_index finds the package's share directory
    env['AMENT_PREFIX_PATH'] = f'{prefix}:{os.environ.get("AMENT_PREFIX_PATH", "")}'
    code = ('from ament_index_python.packages import get_package_share_directory as g; '
            'print(g("tyre_ros"))')
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         timeout=60)
    assert out.stdout.strip() == str(share), out.stderr
