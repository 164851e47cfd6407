"""``tyre-ros demo`` end to end: a real tyre_node process, a live change, offline replay.

The demo exits 0 only if the replay reproduces the recorded and the live wrenches bit for
bit (a steady run with a live friction change, then a steering step under ``dynamics:
relaxation``); these tests run it as a user would (its own process, bounded by a timeout)
and check what it leaves behind.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

from tyre_ros.bag import open_bag  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'
PLOTS = ('forces_vs_time.png', 'forces_vs_slip.png', 'contact_patch.png', 'dynamics_step.png')


def run_demo(out: Path, *extra: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONUNBUFFERED='1', MPLBACKEND='Agg')
    cmd = [sys.executable, '-m', 'tyre_ros.cli', 'demo', '--out', str(out), '--duration', '2',
           *extra]
    # its own process group: on a timeout the demo's tyre_node child is killed with it
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=REPO, start_new_session=True)
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        stdout, stderr = proc.communicate()
        pytest.fail(f'demo did not finish within {timeout} s\nstdout:\n{stdout}\n'
                    f'stderr:\n{stderr}')
    return subprocess.CompletedProcess(cmd, proc.returncode, stdout, stderr)


def check_run(out: Path, proc: subprocess.CompletedProcess) -> None:
    detail = f'stdout:\n{proc.stdout}\nstderr:\n{proc.stderr}'
    log = out / 'tyre_node.log'
    if log.exists():
        detail += f'\ntyre_node.log:\n{log.read_text(errors="replace")}'
    assert proc.returncode == 0, detail
    assert 'bit for bit' in proc.stdout and 'DIFFERS' not in proc.stdout, detail
    assert 'Traceback' not in proc.stderr, detail
    record = out / 'recording'
    assert (record / 'metadata.yaml').is_file(), detail   # the node closed its bag
    assert (out / 'replay' / 'metadata.yaml').is_file(), detail
    with open_bag(record) as bag:
        assert not bag.truncated
        wrench = bag.topics['/demo/fl/wrench'].message_count
        assert wrench > 100                                 # 2 s at 100 Hz, less discovery
        # snapshot, the live friction change, the live switch to dynamics: relaxation
        assert bag.topics['/parameter_events'].message_count == 3
    with open_bag(out / 'replay') as replay:
        assert replay.topics['/demo/fl/wrench'].message_count == wrench
        assert set(replay.topics) >= {f'/demo/{w}/wrench' for w in ('fl', 'fr', 'rl', 'rr')}
    assert '3 parameter segment(s)' in proc.stdout, detail
    # the steering step under relaxation. The brush sigma_y falls from its zero-slip value
    # as alpha' grows, so tan(alpha') passes 63.2 % of its step between one final and one
    # initial sigma_y of travel; Fy, concave in alpha', passes it no later.
    lines = [ln for ln in proc.stdout.splitlines() if 'steering step, ' in ln]
    assert len(lines) == 2, detail
    for line in lines:
        numbers = re.findall(r'(\d+\.\d+) m', line.replace(' -> ', ' m -> '))
        sigma_0, sigma_end, x_alpha, x_fy = map(float, numbers)
        # the linear interpolation is good to one sample spacing: 0.04 m per 10 ms tick at
        # 4 m/s, allowing for a late tick or two
        step = 0.1
        assert sigma_end - step < x_alpha < sigma_0 + step, line
        assert 0.0 < x_fy <= x_alpha + step, line


def test_demo_without_plots(tmp_path: Path) -> None:
    out = tmp_path / 'demo'
    proc = run_demo(out, '--no-plots')
    check_run(out, proc)
    assert not list(out.glob('*.png'))
    assert 'plot:' not in proc.stdout


def test_demo_with_plots(tmp_path: Path) -> None:
    pytest.importorskip('matplotlib')
    out = tmp_path / 'demo'
    proc = run_demo(out)
    check_run(out, proc)
    printed = [line.split('plot:', 1)[1].strip() for line in proc.stdout.splitlines()
               if line.strip().startswith('plot:')]
    assert sorted(Path(p).name for p in printed) == sorted(PLOTS), proc.stdout
    for name in PLOTS:
        png = out / name
        assert png.is_file() and str(png) in printed
        data = png.read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 1000, name


def test_demo_refuses_an_existing_recording(tmp_path: Path) -> None:
    out = tmp_path / 'demo'
    (out / 'recording').mkdir(parents=True)
    proc = run_demo(out, '--no-plots', timeout=60.0)
    assert proc.returncode == 2
    assert 'exists' in proc.stderr and 'Traceback' not in proc.stderr
