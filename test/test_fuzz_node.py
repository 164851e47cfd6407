"""Fuzzing tyre_node as a hostile user would (issue 13): generated cases, a time limit each.

What must hold for every case: never a traceback, never a hang, never a non-finite value
published as valid, never data dropped without a trace (a rejection with a reason, a
counter, a warning). Cases come from seeded generators (hypothesis for the pure
validator), so a failure is reproducible from its seed and index.
"""

from __future__ import annotations

import math
import os
import random
import re
import signal
import struct
import subprocess
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters, SetParametersAtomically
from rclpy.exceptions import InvalidTopicNameException
from rclpy.validate_topic_name import validate_topic_name
from std_msgs.msg import Float64
from test_node_support import (
    NODE_EXE,
    PARAMS,
    REPO,
    WHEELS,
    NodeProcess,
    Tester,
    kv,
)

from tyre_ros.core.errors import TyreModelError
from tyre_ros.node import ros_params

SEED = 13
CASE_TIMEOUT_S = 30.0  #: a hang guard per case, never a timing assertion
FRAME_RE = re.compile(r'[A-Za-z0-9_.-][A-Za-z0-9_./-]*\Z')
STRING_SETTINGS = [s.name for s in ros_params.SETTINGS if isinstance(s.default, str)]
#: characters that matter to templates, names, paths and C strings
HOSTILE = st.sampled_from(list('{}[]:!._/-\\ \t\n\x00%$~') + ['wheel', 'fl', 'é', '\u202e',
                                                                 '\ud7ff', 'x' * 50])


@contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Fail (instead of hanging) when the block runs longer than ``seconds``."""
    def expire(signum: int, frame: object) -> None:
        raise TimeoutError(f'case did not finish within {seconds} s')
    old = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


# -- the one validator ------------------------------------------------------------------------

@settings(max_examples=400, deadline=None, derandomize=True)
@given(name=st.sampled_from(STRING_SETTINGS + ['', 'x', 'wheels']),
       text=st.lists(HOSTILE | st.text(max_size=8), max_size=12).map(''.join))
def test_validator_accepts_only_safe_strings(name: str, text: str) -> None:
    value: Any = [text, 'fl'] if name == 'wheels' else text
    with time_limit(5.0):
        try:
            checked = ros_params.check_setting(name, value)
        except TyreModelError as exc:
            assert str(exc) and (exc.key or name)
            return
    assert name  # an empty name is never accepted
    strings = checked if isinstance(checked, list) else [checked]
    assert all('\x00' not in s and len(s) <= ros_params.MAX_STRING_LENGTH
               for s in strings if isinstance(s, str))
    if name == 'frame_id_template':
        frames = [checked.format(wheel=w) for w in (*WHEELS, 'a' * ros_params.MAX_WHEEL_NAME)]
        assert len(set(frames)) == len(frames)
        assert all(FRAME_RE.match(f) and len(f) <= ros_params.MAX_FRAME_ID for f in frames)
    if name == 'wheels':
        for wheel in checked:  # rclpy's own validator is the truth
            validate_topic_name(f'{wheel}/speed')


@settings(max_examples=200, deadline=None, derandomize=True)
@given(wheel=st.text(alphabet='ab_1/ -.{}~', min_size=1, max_size=12))
def test_validator_wheel_names_are_ros_names(wheel: str) -> None:
    try:
        ros_params.check_setting('wheels', [wheel])
    except TyreModelError:
        return
    try:
        validate_topic_name(f'{wheel}/speed')
    except InvalidTopicNameException as exc:
        pytest.fail(f'{wheel!r} accepted but rclpy rejects it: {exc}')


# -- parameter attacks on a running node --------------------------------------------------------

def _value(v: Any) -> ParameterValue:
    pv = ParameterValue()
    if v is None:
        pv.type = ParameterType.PARAMETER_NOT_SET
    elif isinstance(v, bool):
        pv.type, pv.bool_value = ParameterType.PARAMETER_BOOL, v
    elif isinstance(v, int):
        pv.type, pv.integer_value = ParameterType.PARAMETER_INTEGER, v
    elif isinstance(v, float):
        pv.type, pv.double_value = ParameterType.PARAMETER_DOUBLE, v
    elif isinstance(v, str):
        pv.type, pv.string_value = ParameterType.PARAMETER_STRING, v
    elif isinstance(v, list) and all(isinstance(x, str) for x in v):
        pv.type, pv.string_array_value = ParameterType.PARAMETER_STRING_ARRAY, v
    else:
        pv.type, pv.double_array_value = ParameterType.PARAMETER_DOUBLE_ARRAY, [
            float(x) for x in v]
    return pv


def random_string(rng: random.Random) -> str:
    pieces = ['{wheel}', '{', '}', '{wheel:>9}', '{wheel!r}', '{0}', '{wheel.real}', '/',
              'tyre_', '_contact', ' ', '\t', 'é', '..', '-', 'x' * rng.choice([1, 300, 5000])]
    return ''.join(rng.choice(pieces) for _ in range(rng.randint(0, 5)))


def random_parameter(rng: random.Random) -> tuple[str, Any]:
    names = [s.name for s in ros_params.SETTINGS] + [
        'brush.mu_x0', 'brush.cpx', '', ' ', 'brush.', 'no_such', 'brush.nope', 'x' * 300]
    name = rng.choice(names)
    value = rng.choice([
        None, True, 0, -1, 2**62, 1e308, -0.0, float('nan'), float('inf'), 0.5, 3.0,
        random_string(rng), [random_string(rng)], ['fl', 'fl'], [], [1.0, float('nan')],
        rng.choice(['brush', 'magic_formula', 'timer', 'reliable', ''])])
    return name, value


@pytest.fixture(scope='module')
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[NodeProcess, Tester]]:
    ns = '/test_fuzz_params'
    proc = NodeProcess(tmp_path_factory.mktemp('fuzz_params'), ns)
    tester = Tester('fuzzer')
    try:
        tester.publishers(ns, ['fl'])
        tester.listen(ns, ['fl'], diagnostics=True)
        tester.wait_discovery()
        tester.warm_up(['fl'])
        yield proc, tester
    finally:
        tester.close()
        rc = proc.stop()
        assert rc == 0 and 'Traceback' not in proc.stderr(), proc.stderr()


def _call(t: Tester, client: Any, request: Any) -> Any:
    future = client.call_async(request)
    assert t.spin_until(future.done, CASE_TIMEOUT_S), 'no answer: the node hangs'
    return future.result()


def test_parameter_attacks_never_break_the_node(live: tuple[NodeProcess, Tester]) -> None:
    proc, t = live
    ns = proc.namespace
    set_one = t.node.create_client(SetParameters, f'{ns}/tyre_node/set_parameters')
    set_all = t.node.create_client(SetParametersAtomically,
                                   f'{ns}/tyre_node/set_parameters_atomically')
    get = t.node.create_client(GetParameters, f'{ns}/tyre_node/get_parameters')
    assert t.spin_until(lambda: set_one.service_is_ready() and set_all.service_is_ready()
                        and get.service_is_ready(), 30.0)
    rng = random.Random(SEED)
    accepted = rejected = 0
    for case in range(150):
        params = [random_parameter(rng) for _ in range(rng.choice([1, 1, 2, 3]))]
        msgs = [ParameterMsg(name=n, value=_value(v)) for n, v in params]
        atomic = rng.random() < 0.4
        with time_limit(CASE_TIMEOUT_S):
            if atomic:
                results = [_call(t, set_all,
                                 SetParametersAtomically.Request(parameters=msgs)).result]
            else:
                results = _call(t, set_one, SetParameters.Request(parameters=msgs)).results
        for (name, _), result in zip(params if not atomic else params[:1], results,
                                     strict=False):
            if result.successful:
                accepted += 1
                assert name.strip(), (case, params)
            else:
                rejected += 1
                assert result.reason, (case, params)  # never a silent refusal
        assert proc.proc.poll() is None, f'node died at case {case}: {params}'
    assert accepted and rejected
    # the node still answers with finite forces in a valid, per-wheel frame
    got = _call(t, get, GetParameters.Request(names=['frame_id_template', 'wheels']))
    template = got.values[0].string_value
    ros_params.check_setting('frame_id_template', template)
    n = len(t.wrenches['fl'])
    t.send('fl', {'speed': 10.0, 'slip': 0.01, 'alpha': 0.02, 'fz': 3000.0})
    assert t.spin_until(lambda: len(t.wrenches['fl']) > n, CASE_TIMEOUT_S)
    msg = t.wrenches['fl'][-1]
    assert msg.header.frame_id == template.format(wheel='fl')
    assert FRAME_RE.match(msg.header.frame_id)
    assert 'Traceback' not in proc.stderr()


# -- hostile inputs -----------------------------------------------------------------------------

CDR_HEADER = b'\x00\x01\x00\x00'  # rmw publishes only a CDR header and <= 12 bytes
HOSTILE_FLOATS = [math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0, 0.0, 1e-300,
                  1e200, -1e200, 1.0, 40.0, 3000.0, 1e9, -5.0]


def hostile_value(rng: random.Random, name: str) -> float:
    if rng.random() < 0.5:
        return rng.choice(HOSTILE_FLOATS)
    valid = {'speed': (-60.0, 60.0), 'slip': (-1.0, 1.0), 'alpha': (-0.5, 0.5),
             'fz': (-100.0, 9000.0), 'camber': (-0.2, 0.2)}[name]
    return rng.uniform(*valid)


def reported(t: Tester, node: str, wheel: str) -> int:
    """``wrenches published`` in the latest report of ``wheel`` (-1 before any)."""
    statuses = t.wheel_diagnostics(node, wheel)
    return int(kv(statuses[-1])['wrenches published']) if statuses else -1


def finite_wrench(msg: Any) -> bool:
    w = msg.wrench
    return all(math.isfinite(v) for v in (w.force.x, w.force.y, w.force.z, w.torque.x,
                                          w.torque.y, w.torque.z))


@pytest.mark.parametrize('policy', ['all_inputs', 'timer'])
def test_hostile_inputs_never_give_non_finite_wrenches(tmp_path: Path, policy: str) -> None:
    """Random and extreme values and raw garbage bytes on every input of four wheels
    (the timer policy evaluates all wheels in one call: the array path)."""
    ns = f'/test_fuzz_inputs_{policy}'
    node = f'fuzz_{policy}'  # its own status names: other nodes report on /diagnostics too
    proc = NodeProcess(tmp_path, ns, extra=('-p', f'publish_on:={policy}', '-p',
                                            'rate_hz:=200.0', '-p', 'input_timeout:=5.0',
                                            '-r', f'__node:={node}'))
    t = Tester('input_fuzzer')
    rng = random.Random(SEED)
    try:
        t.publishers(ns, WHEELS, inputs=('speed', 'slip', 'alpha', 'fz', 'camber'))
        t.listen(ns, WHEELS, diagnostics=True)
        t.wait_discovery()
        t.warm_up(WHEELS, input_timeout=0.0 if policy == 'timer' else 5.0)
        garbage = 0
        with time_limit(120.0):
            for tick in range(600):
                for wheel in WHEELS:
                    for name in ('speed', 'slip', 'alpha', 'fz', 'camber'):
                        pub = t.pubs[(wheel, name)]
                        if rng.random() < 0.02:  # not a Float64 at all
                            pub.publish(CDR_HEADER + bytes(
                                rng.getrandbits(8) for _ in range(rng.choice([0, 3, 5, 7]))))
                            garbage += 1
                        else:
                            pub.publish(Float64(data=float(hostile_value(rng, name))))
                t.executor.spin_once(timeout_sec=0.0)
                if tick % 20 == 19:
                    t.spin_for(0.01)
            t.spin_for(2.5)  # the last reports
            if policy != 'timer':  # (the timer goes on computing from the last inputs)
                assert t.spin_until(lambda: all(reported(t, node, w) >= len(t.wrenches[w])
                                                for w in WHEELS), CASE_TIMEOUT_S)
        received = {w: len(t.wrenches[w]) for w in WHEELS}
        bad = [m for w in WHEELS for m in t.wrenches[w] if not finite_wrench(m)]
        assert not bad, f'{len(bad)} non-finite wrenches, e.g. {bad[0]}'
        assert sum(received.values()) > 0
        last = {w: kv(t.wheel_diagnostics(node, w)[-1]) for w in WHEELS}
    finally:
        t.close()
        rc = proc.stop()
    err = proc.stderr()
    assert rc == 0 and 'Traceback' not in err, err
    assert garbage == 0 or 'taken as NaN' in err  # garbage is warned about
    for w in WHEELS:  # every computation is either published or counted invalid
        v = last[w]
        assert int(v['computations']) == int(v['wrenches published']) + int(
            v['invalid inputs']), (w, v)
        assert int(v['invalid inputs']) > 0, (w, v)


# -- params files ---------------------------------------------------------------------------

def mutate(text: str, rng: random.Random) -> bytes:
    """One hostile edit of the shipped params file."""
    lines = text.splitlines(keepends=True)
    i = rng.randrange(len(lines))
    kind = rng.randrange(9)
    if kind == 0:
        lines[i] = '\t' + lines[i].lstrip(' ')
    elif kind == 1:
        lines[i] = lines[i].replace(':', ': [', 1)
    elif kind == 2:
        del lines[i]
    elif kind == 3:
        lines.insert(i, lines[rng.randrange(len(lines))])
    elif kind == 4:
        lines[i] = lines[i].replace(lines[i].strip()[:1] or 'x', '\x00', 1)
    elif kind == 5:
        return ('[' * 5000).encode() + text.encode()
    elif kind == 6:
        return text.encode('utf-16')
    elif kind == 7:
        key = rng.choice(['wheels: [fl, fr, rl, rr]', "frame_id_template: '{wheel}_contact'",
                          'depth: 10', 'rate_hz: 100.0'])
        bad = rng.choice(["wheels: ['f l']", "frame_id_template: '{wheel:>99999999}'",
                          'depth: 1e999', 'rate_hz: .nan', "wheels: ['']",
                          "frame_id_template: ''", 'depth: -1', 'rate_hz: "fast"'])
        return text.replace(key, bad).encode()
    else:
        data = bytearray(text.encode())
        for _ in range(rng.randint(1, 4)):
            data[rng.randrange(len(data))] = rng.getrandbits(8)
        return bytes(data)
    return ''.join(lines).encode()


def start_with(path: Path) -> tuple[int | None, str]:
    """Start the node on ``path``: its exit code and stderr, or (None, stderr) if it started
    (then stopped with SIGINT, which must give 0)."""
    if not NODE_EXE.exists():
        pytest.skip(f'{NODE_EXE} missing')
    err_path = path.with_suffix('.stderr')
    ns = f'/fuzz_{path.stem}'
    with open(err_path, 'wb') as err:
        proc = subprocess.Popen([str(NODE_EXE), '--ros-args', '--params-file', str(path),
                                 '-r', f'__ns:={ns}'], stdout=subprocess.DEVNULL,
                                stderr=err, cwd=REPO, env=dict(os.environ,
                                                               PYTHONUNBUFFERED='1'))
    deadline = time.monotonic() + CASE_TIMEOUT_S
    started = False
    while proc.poll() is None and time.monotonic() < deadline:
        if 'serving wheels' in err_path.read_text(errors='replace'):
            started = True
            break
        time.sleep(0.05)
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            rc = proc.wait(CASE_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            pytest.fail(f'{path}: the node hangs')
        assert started, f'{path}: neither started nor exited: {err_path.read_text()}'
        assert rc == 0, err_path.read_text()
        return None, err_path.read_text(errors='replace')
    return proc.returncode, err_path.read_text(errors='replace')


def test_mutated_params_files_start_or_fail_in_one_line(tmp_path: Path) -> None:
    rng = random.Random(SEED)
    text = PARAMS.read_text()
    paths = []
    for case in range(18):
        path = tmp_path / f'case{case:02d}.yaml'
        path.write_bytes(mutate(text, rng))
        paths.append(path)
    run: Callable[[Path], tuple[int | None, str]] = start_with
    with ThreadPoolExecutor(max_workers=3) as pool:
        results = list(pool.map(run, paths))
    failed = 0
    for path, (rc, err) in zip(paths, results, strict=True):
        assert 'Traceback' not in err, (path, err)
        if rc is None:
            continue  # a harmless mutation: it started and stopped cleanly
        failed += 1
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert rc == 2 and len(lines) == 1 and lines[0].startswith('tyre_node: error: '), (
            path, rc, err)
    assert failed >= len(paths) // 2  # most mutations break the file


def test_raw_garbage_is_decoded_as_nan(tmp_path: Path) -> None:
    """Bytes that are no Float64 on an input topic are one throttled warning, not a crash."""
    ns = '/test_fuzz_garbage'
    proc = NodeProcess(tmp_path, ns)
    t = Tester('garbage')
    try:
        t.publishers(ns, ['fl'])
        t.listen(ns, ['fl'], diagnostics=True)
        t.wait_discovery()
        t.warm_up(['fl'])
        for raw in (b'', CDR_HEADER, CDR_HEADER + struct.pack('<d', 1.0)[:5],
                    CDR_HEADER + os.urandom(3)):
            t.pubs[('fl', 'slip')].publish(raw)
        n = len(t.wrenches['fl'])
        t.send('fl', {'speed': 10.0, 'slip': 0.01, 'alpha': 0.02, 'fz': 3000.0})
        assert t.spin_until(lambda: len(t.wrenches['fl']) > n, CASE_TIMEOUT_S)
    finally:
        t.close()
        rc = proc.stop()
    assert rc == 0 and 'Traceback' not in proc.stderr()
    assert 'taken as NaN' in proc.stderr()
