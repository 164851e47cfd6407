"""tyre_node start-up: bad configuration is one line naming the file or key (exit 2, never a
traceback), and a second node with the same fully qualified name is warned about."""

from __future__ import annotations

import os
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import yaml
from test_node_support import NODE_EXE, PARAMS, REPO, NodeProcess

TIMEOUT_S = 60.0  # per start: a hang guard, not a timing


def run_node(*args: str, cwd: Path = REPO) -> tuple[int, str]:
    """Start ``tyre_node`` with ``args`` and wait for it to exit (it must, on a bad start)."""
    if not NODE_EXE.exists():
        pytest.skip(f'{NODE_EXE} missing')
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    done = subprocess.run([str(NODE_EXE), *args], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=TIMEOUT_S, errors='replace')
    return done.returncode, done.stderr


def assert_one_line_error(rc: int, err: str, *names: str) -> None:
    assert rc == 2, (rc, err)
    assert 'Traceback' not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith('tyre_node: error: '), err
    for name in names:
        assert name in lines[0], (name, err)


def params_with(tmp_path: Path, name: str, **settings: object) -> Path:
    doc = yaml.safe_load(PARAMS.read_text())
    doc['/**/tyre_node']['ros__parameters'].update(settings)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(doc))
    return path


def bad_files(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    """Params files rcl (or the node) rejects, and the text the error must contain."""
    text = PARAMS.read_text()
    cases = {
        'tab indent': (text.replace('    model:', '\tmodel:', 1), 'line'),
        'unclosed [': (text.replace('[fl, fr, rl, rr]', '[fl, fr, rl, rr', 1), 'line'),
        'no ros__parameters': ('/**/tyre_node:\n  model: brush\n', 'ros__parameters'),
        'not UTF-8': (text.replace('model: brush', 'model: br\xfcsh'), 'rejected'),
    }
    out = {}
    for i, (label, (body, expect)) in enumerate(cases.items()):
        path = tmp_path / f'bad_{i}.yaml'
        path.write_bytes(body.encode('latin-1'))
        out[label] = (path, expect)
    (tmp_path / 'a_directory').mkdir()
    out['a directory'] = (tmp_path / 'a_directory', 'not a regular file')
    out['missing'] = (tmp_path / 'missing.yaml', 'does not exist')
    return out


def test_params_files_rcl_rejects_give_one_line(tmp_path: Path) -> None:
    cases = bad_files(tmp_path)
    with ThreadPoolExecutor(max_workers=3) as pool:
        results = dict(zip(cases, pool.map(
            lambda c: run_node('--ros-args', '--params-file', str(c[0])), cases.values()),
            strict=True))
    for label, (rc, err) in results.items():
        path, expect = cases[label]
        assert_one_line_error(rc, err, str(path), expect)


@pytest.mark.parametrize(('settings', 'names'), [
    ({'wheels': ['f l']}, ('wheels', "'f l'")),
    ({'wheels': ['fl', '1x']}, ('wheels', "'1x'")),
    ({'wheels': ['fl', 'fl']}, ('wheels', 'unique')),
    ({'frame_id_template': '{wheel:>100000000}'}, ('frame_id_template', 'only {wheel}')),
    ({'frame_id_template': ''}, ('frame_id_template', '{wheel}')),
    ({'frame_id_template': '{wheel.__class__.__name__}'}, ('frame_id_template',)),
    ({'record': {'path': '/tmp/' + 'x' * 300, 'fsync': False}}, ('record.path', '255')),
    ({'magic_formula': {'tir_file': 'y' * 5000}}, ('magic_formula.tir_file', '4096')),
])
def test_bad_settings_give_one_line_naming_the_key(tmp_path: Path, settings: dict[str, object],
                                                   names: tuple[str, ...]) -> None:
    path = params_with(tmp_path, 'bad.yaml', **settings)
    assert_one_line_error(*run_node('--ros-args', '--params-file', str(path)), *names)


def test_invalid_ros_arguments_give_one_line() -> None:
    assert_one_line_error(*run_node('--ros-args', '-r', 'foo'), 'invalid ROS arguments')


def test_a_recording_that_cannot_be_created_gives_one_line(tmp_path: Path) -> None:
    busy = tmp_path / 'busy'
    busy.mkdir()
    (busy / 'x').write_text('x')  # a bag directory must be new or empty
    rc, err = run_node('--ros-args', '--params-file', str(PARAMS), '-p',
                       f'record.path:={busy}')
    assert_one_line_error(rc, err, str(busy), 'not empty')


def test_two_nodes_with_the_same_name_are_warned_about(tmp_path: Path) -> None:
    ns = '/test_twins'
    for sub in 'abc':
        (tmp_path / sub).mkdir()
    a = NodeProcess(tmp_path / 'a', ns)
    b = NodeProcess(tmp_path / 'b', ns)
    alone = NodeProcess(tmp_path / 'c', '/test_twins_other')
    try:
        deadline = time.monotonic() + TIMEOUT_S
        while not ('nodes are named' in a.stderr() and 'nodes are named' in b.stderr()):
            assert time.monotonic() < deadline, (a.stderr(), b.stderr())
            assert a.proc.poll() is None and b.proc.poll() is None
            time.sleep(0.1)
        # the lone node has had as long to look at the graph
        while 'serving wheels' not in alone.stderr():
            assert time.monotonic() < deadline, alone.stderr()
            time.sleep(0.1)
    finally:
        codes = [p.stop() for p in (a, b, alone)]
    assert codes == [0, 0, 0], [p.stderr() for p in (a, b, alone)]
    warning = next(ln for ln in a.stderr().splitlines() if 'nodes are named' in ln)
    assert '2 nodes are named /test_twins/tyre_node' in warning and 'WARN' in warning
    assert 'nodes are named' not in alone.stderr()
