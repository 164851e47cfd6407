"""Fuzzed bags and hostile files through the command-line tools (issue 13, items 7-10, 12).

A recording in tyre_node's layout (written by ``BagWriter``) is corrupted as in
test_fuzz_bags.py and fed to ``bag-info`` and ``replay``: the exit status is 0, 1 or 2, an
error is one line, and whenever data is lost (fewer messages listed, fewer wheel samples
replayed than from the intact bag) the tool says it skipped something, and ``--strict``
fails. Then: output paths that cannot be written fail before the replay runs; ``eval``
on latin-1, UTF-16 and 20,000-deep params files; ``bag-info`` into a closed pipe; ``play``
on a damaged bag, with ``--strict``, and stopped by SIGTERM (also at ``--rate 1e-9``).
Subprocesses run with timeouts; in-process cases under a faulthandler timeout.
"""

from __future__ import annotations

import os
import random
import re
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_fuzz_bags import deadline, f64, mutations, records

from tyre_ros.bag import BagWriter, open_bag
from tyre_ros.cli import main

REPO = Path(__file__).resolve().parents[1]
NS = '/fz'
WHEELS = ('fl', 'rr')
INPUTS = ('speed', 'slip', 'alpha', 'fz')
TICKS = 150
TICK_NS = 10_000_000
T0 = 1_700_000_000_000_000_000
CASES = 40
TOTAL = TICKS * len(WHEELS) * len(INPUTS)


def write_recording(path: Path) -> Path:
    rng = random.Random(3)
    with BagWriter(path, chunk_size=2048) as writer:
        for w in WHEELS:
            for name in INPUTS:
                writer.add_topic(f'{NS}/{w}/{name}', 'std_msgs/msg/Float64')
        for i in range(TICKS):
            for j, w in enumerate(WHEELS):
                values = {'speed': rng.uniform(5, 30), 'slip': rng.uniform(-0.2, 0.2),
                          'alpha': rng.uniform(-0.1, 0.1), 'fz': rng.uniform(2000, 6000)}
                for k, name in enumerate(INPUTS):
                    writer.write(f'{NS}/{w}/{name}', f64(values[name]),
                                 T0 + i * TICK_NS + j * 100_000 + k * 1_000)
    return next(path.glob('*.mcap'))


@pytest.fixture(scope='module')
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_recording(tmp_path_factory.mktemp('tools') / 'rec')


def cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    with deadline():
        rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def errors_of(err: str) -> list[str]:
    return [line for line in err.splitlines() if ': error:' in line]


def samples_of(err: str) -> int:
    match = re.search(r'tyre-ros replay: (\d+) wheel samples', err)
    assert match, err
    return int(match.group(1))


def run_cli(*argv: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'tyre_ros.cli', *argv], capture_output=True,
                          text=True, timeout=timeout, cwd=REPO, env=dict(os.environ))


def test_fuzzed_recordings_through_bag_info_and_replay(recording: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    rc, _, err = cli(capsys, 'replay', str(recording), '--out', str(tmp_path / 'whole'))
    assert rc == 0 and 'skipped' not in err
    full = samples_of(err)
    assert full == TICKS * len(WHEELS)
    rng = random.Random(1215)
    path = tmp_path / 'fuzzed.mcap'
    tally = {'refused': 0, 'intact': 0, 'reported': 0}
    for n, (name, data) in enumerate(mutations(recording.read_bytes(), rng, CASES)):
        path.write_bytes(data)
        rc, out, err = cli(capsys, 'bag-info', str(path))
        assert rc in (0, 2), (name, err)
        if rc == 2:
            assert len(errors_of(err)) == 1 and err.count('\n') == 1, (name, err)
            tally['refused'] += 1
            continue
        listed = int(re.search(r'Messages:\s+(\d+)', out).group(1))  # type: ignore[union-attr]
        lost = listed < TOTAL
        if lost:
            assert 'Skipped:' in out and 'warning: skipped' in err, (name, out)
            rc, out, err = cli(capsys, 'bag-info', '--strict', str(path))
            assert rc == 1 and err.count('\n') == 1 and '--strict' in err, (name, err)
        rc, _, err = cli(capsys, 'replay', str(path), '--out', str(tmp_path / f'o{n}'))
        assert rc in (0, 2), (name, err)
        if rc == 0:
            samples = samples_of(err)
            if samples < full or lost:
                assert 'skipped' in err, (name, err)
        else:
            assert len(errors_of(err)) == 1, (name, err)
        if lost:
            rc, _, err = cli(capsys, 'replay', '--strict', str(path), '--out',
                             str(tmp_path / f's{n}'))
            assert rc in (1, 2) and len(errors_of(err)) == 1, (name, err)
            assert not (tmp_path / f's{n}').exists()       # nothing written
        tally['reported' if lost else 'intact'] += 1
    print(f'{CASES} fuzzed recordings through bag-info and replay: {tally}')
    assert tally['reported'] >= CASES // 5


def zero_crcs(data: bytes) -> bytes:
    """The same file with every chunk CRC and the summary CRC 0 ("not computed"), so that
    damage reaches the record parsers instead of being caught by a CRC."""
    out = bytearray(data)
    for pos, op, _ in records(data):
        if op == 0x06:
            struct.pack_into('<I', out, pos + 9 + 24, 0)
    struct.pack_into('<I', out, len(out) - 8 - 4, 0)
    return bytes(out)


def test_fuzzed_recordings_without_crcs(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                        ) -> None:
    """Uncompressed chunks without CRCs: flipped bytes reach every parser (and may change
    values, which no reader can notice), but never crash a tool."""
    with BagWriter(tmp_path / 'rec', chunk_size=2048, compression='none') as writer:
        for name in INPUTS:
            writer.add_topic(f'{NS}/fl/{name}', 'std_msgs/msg/Float64')
        for i in range(60):
            for k, name in enumerate(INPUTS):
                writer.write(f'{NS}/fl/{name}', f64(1.0 + i), T0 + i * TICK_NS + k)
    data = zero_crcs(next((tmp_path / 'rec').glob('*.mcap')).read_bytes())
    path = tmp_path / 'nocrc.mcap'
    rng = random.Random(4)
    for n, (name, mutated) in enumerate(mutations(data, rng, 30)):
        path.write_bytes(mutated)
        for argv in (['bag-info', str(path)],
                     ['replay', str(path), '--out', str(tmp_path / f'o{n}')]):
            rc, _, err = cli(capsys, *argv)
            assert rc in (0, 2) and len(errors_of(err)) == rc // 2, (name, argv, err)


def test_a_log_time_beyond_int64_is_a_skip_not_an_overflow(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]
                                                           ) -> None:
    """Found by the fuzzing above: a message log time >= 2^63 (MCAP stores uint64) made
    the replay's int64 arrays overflow."""
    with BagWriter(tmp_path / 'rec', chunk_size=256, compression='none') as writer:
        for name in INPUTS:
            writer.add_topic(f'{NS}/fl/{name}', 'std_msgs/msg/Float64')
        for i in range(40):
            for k, name in enumerate(INPUTS):
                writer.write(f'{NS}/fl/{name}', f64(1.0 + i), T0 + i * TICK_NS + k)
    mcap = next((tmp_path / 'rec').glob('*.mcap'))
    data = bytearray(zero_crcs(mcap.read_bytes()))
    at = data.index(struct.pack('<Q', T0 + 20 * TICK_NS + 2))
    data[at + 7] |= 0x80                      # that message's log time now >= 2^63
    mcap.write_bytes(bytes(data))
    rc, _, err = cli(capsys, 'replay', str(tmp_path / 'rec'), '--out', str(tmp_path / 'o'))
    assert rc == 0 and 'beyond the int64 range' in err and 'skipped' in err, err


def test_fuzzed_recordings_in_subprocesses_print_no_traceback(recording: Path,
                                                              tmp_path: Path) -> None:
    rng = random.Random(99)
    data = recording.read_bytes()
    for n, (name, mutated) in enumerate(mutations(data, rng, 5)):
        path = tmp_path / f'case{n}.mcap'
        path.write_bytes(mutated)
        for argv in (['bag-info', str(path)],
                     ['replay', '--strict', str(path), '--out', str(tmp_path / f'o{n}')]):
            proc = run_cli(*argv)
            assert proc.returncode in (0, 1, 2), (name, argv, proc.stderr)
            assert 'Traceback' not in proc.stderr, (name, argv, proc.stderr)
            assert len(errors_of(proc.stderr)) <= 1


def test_a_bit_flip_is_reported_by_every_tool(recording: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    data = bytearray(recording.read_bytes())
    pos = [p for p, op, _ in records(bytes(data)) if op == 0x06][2]
    data[pos + 100] ^= 0x01
    bad = tmp_path / 'flip.mcap'
    bad.write_bytes(bytes(data))
    rc, out, err = cli(capsys, 'bag-info', str(bad))
    assert rc == 0 and f'offset {pos}' in out and 'corrupt' in out
    listed = int(re.search(r'Messages:\s+(\d+)', out).group(1))  # type: ignore[union-attr]
    lost = int(re.search(r'Skipped:\s+(\d+) message', out).group(1))  # type: ignore[union-attr]
    assert listed + lost == TOTAL and lost > 0
    assert all(f'{NS}/' in line for line in out.splitlines() if line.startswith('Skipped:'))
    rc, _, err = cli(capsys, 'replay', str(bad), '--out', str(tmp_path / 'o'))
    assert rc == 0 and f'skipped {lost} message(s)' in err
    assert samples_of(err) < TICKS * len(WHEELS)


# -- output paths -------------------------------------------------------------------------
def _unwritable(kind: str, tmp_path: Path) -> str:
    if kind == 'read-only directory':
        if os.geteuid() == 0:
            pytest.skip('root writes into read-only directories')
        ro = tmp_path / 'ro'
        ro.mkdir()
        ro.chmod(0o500)
        return str(ro / 'x')
    if kind == '/proc':
        if not Path('/proc/version').is_file():
            pytest.skip('no /proc')
        return '/proc/version'
    return str(tmp_path / 'missing' / 'dir' / 'x')


@pytest.mark.parametrize('kind', ['read-only directory', '/proc', 'missing parent'])
@pytest.mark.parametrize('option', ['--csv', '--out'])
def test_replay_checks_its_outputs_before_the_replay(kind: str, option: str, recording: Path,
                                                     tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]
                                                     ) -> None:
    target = _unwritable(kind, tmp_path)
    if option == '--out' and kind == '/proc':
        target = '/proc/tyre_ros_out'
    out_dir = tmp_path / 'out'
    argv = ['replay', str(recording), '--out', str(out_dir), '--csv', str(tmp_path / 'x.csv')]
    argv[argv.index(option) + 1] = target
    if option == '--out' and kind == 'missing parent':
        # a missing parent is created by the bag writer: make it unwritable instead
        blocker = tmp_path / 'file'
        blocker.write_text('')
        argv[argv.index('--out') + 1] = str(blocker / 'sub')
    rc, _, err = cli(capsys, *argv)
    assert rc == 2 and err.count('\n') == 1 and option in err, err
    assert 'wheel samples' not in err and not out_dir.exists()
    ro = tmp_path / 'ro'
    if ro.exists():
        ro.chmod(0o700)


@pytest.mark.parametrize('content', ['latin-1', 'utf-16', 'nested'])
def test_eval_params_files_that_are_not_yaml_text(content: str, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    params = tmp_path / 'params.yaml'
    if content == 'latin-1':
        params.write_bytes('brush:\n  mu_x0: 1.0  # caf\u00e9\n'.encode('latin-1'))
    elif content == 'utf-16':
        params.write_text('brush:\n  mu_x0: 1.0\n', encoding='utf-16')
    else:
        params.write_text('brush: ' + '[' * 20_000)
    inputs = tmp_path / 'in.csv'
    inputs.write_text('vx,slip,alpha,fz\n10,0.05,0.01,4000\n')
    rc, _, err = cli(capsys, 'eval', '--params', str(params), '--input', str(inputs),
                     '--output', str(tmp_path / 'out.csv'))
    assert rc == 2 and err.count('\n') == 1 and str(params) in err, err
    assert not (tmp_path / 'out.csv').exists()


@pytest.mark.parametrize('kind', ['read-only directory', '/proc', 'missing parent'])
def test_eval_output_that_cannot_be_written(kind: str, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    inputs = tmp_path / 'in.csv'
    inputs.write_text('vx,slip,alpha,fz\n10,0.05,0.01,4000\n')
    rc, _, err = cli(capsys, 'eval', '--input', str(inputs), '--output',
                     _unwritable(kind, tmp_path))
    assert rc == 2 and err.count('\n') == 1 and '--output' in err, err
    ro = tmp_path / 'ro'
    if ro.exists():
        ro.chmod(0o700)


def test_bag_info_into_a_closed_pipe_exits_quietly(recording: Path) -> None:
    read_end, write_end = os.pipe()
    os.close(read_end)                       # nobody reads: the first write fails
    try:
        proc = subprocess.run([sys.executable, '-m', 'tyre_ros.cli', 'bag-info',
                               str(recording.parent)], stdout=write_end,
                              stderr=subprocess.PIPE, text=True, timeout=60, cwd=REPO)
    finally:
        os.close(write_end)
    assert proc.returncode == 0 and proc.stderr == '', proc.stderr


# -- play ---------------------------------------------------------------------------------
def _play(*argv: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, '-m', 'tyre_ros.cli', 'play', *argv,
                             '--delay', '0'], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, cwd=REPO,
                            env=dict(os.environ, PYTHONUNBUFFERED='1'))


def test_play_reports_and_strict_refuses_a_damaged_bag(recording: Path,
                                                       tmp_path: Path) -> None:
    pytest.importorskip('rclpy')
    data = bytearray(recording.read_bytes())
    pos = [p for p, op, _ in records(bytes(data)) if op == 0x06][1]
    data[pos + 120] ^= 0x02
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(bytes(data))
    with open_bag(bad) as bag:
        readable = len(list(bag.messages()))
        assert bag.skips and readable < TOTAL
    proc = _play(str(bad), '--rate', '1000')
    _, err = proc.communicate(timeout=90)
    assert proc.returncode == 0 and 'Traceback' not in err, err
    assert f'published {readable} messages' in err and 'skipped' in err
    proc = _play(str(bad), '--rate', '1000', '--strict')
    _, err = proc.communicate(timeout=90)
    assert proc.returncode == 1 and err.count('\n') == 1 and 'nothing published' in err, err


@pytest.mark.parametrize('rate', ['1e-9', '0.05'])
def test_play_stops_cleanly_on_sigterm(rate: str, recording: Path) -> None:
    pytest.importorskip('rclpy')
    proc = _play(str(recording), '--rate', rate)
    try:
        time.sleep(4.0)          # started, publishing or waiting for the next message
        assert proc.poll() is None
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)   # a hang fails here
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    assert proc.returncode == 0, err
    assert 'Traceback' not in err and 'RCLError' not in err
    assert 'stopped by SIGTERM' in err
    published = int(re.search(r'published (\d+) messages', err).group(1))  # type: ignore[union-attr]
    assert published < TOTAL
