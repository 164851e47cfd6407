"""Live parameters of tyre_node through the real parameter services (as ``ros2 param``).

The node starts from a copy of the shipped params file in which ``brush.mu_x0`` is written
as the integer ``1`` (and ``rate_hz`` as ``100``): start-up must accept it.
"""

from __future__ import annotations

import dataclasses
import importlib.util
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from test_node_support import PARAMS, NodeProcess, Tester, inputs_for

from tyre_ros.config import load_brush_params
from tyre_ros.core.brush import evaluate_brush
from tyre_ros.core.params import BrushParams

NS = '/test_params'
NODE = f'{NS}/tyre_node'
REFDATA_TIR = Path('/work/shared/refdata/mfeval/MagicFormula61_Parameters.tir')
HAVE_MF = (importlib.util.find_spec('tyre_ros.core.tir') is not None
           and importlib.util.find_spec('tyre_ros.core.magic_formula') is not None)


@pytest.fixture(scope='module')
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[NodeProcess, Tester,
                                                                    AsyncParameterClient]]:
    workdir = tmp_path_factory.mktemp('params')
    doc = yaml.safe_load(PARAMS.read_text())
    doc['/**/tyre_node']['ros__parameters']['brush']['mu_x0'] = 1
    doc['/**/tyre_node']['ros__parameters']['rate_hz'] = 100
    params_file = workdir / 'int_params.yaml'
    params_file.write_text(yaml.safe_dump(doc))
    assert 'mu_x0: 1\n' in params_file.read_text()
    # reliable inputs: a test here waits for the wrench of one message, which a best-effort
    # subscription may lose on a loaded machine (seen once under two benchmark jobs)
    proc = NodeProcess(workdir, NS, params_file=params_file,
                       extra=['-p', 'qos.reliability:=reliable'])
    tester = Tester()
    try:
        tester.publishers(NS, ['fl'])
        tester.listen(NS, ['fl'])
        tester.wait_discovery()
        tester.warm_up(['fl'])
        client = AsyncParameterClient(tester.node, NODE)
        assert tester.spin_until(client.services_are_ready, 20.0)
        yield proc, tester, client
    finally:
        tester.close()
        rc = proc.stop()
        assert rc == 0, proc.stderr()
        assert 'Traceback' not in proc.stderr()


def call(t: Tester, future: Any) -> Any:
    assert t.spin_until(future.done, 20.0), 'parameter service did not answer'
    return future.result()


def wrench_now(t: Tester, tick: int = 5) -> tuple[float, float, float]:
    count = len(t.wrenches['fl'])
    t.send('fl', inputs_for(tick, 0))
    assert t.spin_until(lambda: len(t.wrenches['fl']) > count)
    w = t.wrenches['fl'][-1].wrench
    return (w.force.x, w.force.y, w.torque.z)


def expected(params: BrushParams, tick: int = 5) -> tuple[float, float, float]:
    v = inputs_for(tick, 0)
    r = evaluate_brush(params, vx=v['speed'], slip=v['slip'], alpha=v['alpha'], fz=v['fz'])
    return (float(r.fx), float(r.fy), float(r.mz))


def current(t: Tester, client: AsyncParameterClient, *names: str) -> list[Any]:
    values = call(t, client.get_parameters(list(names))).values
    return [parameter_value_to_python(v) for v in values]


def set_one(t: Tester, client: AsyncParameterClient, name: str, value: Any) -> Any:
    (result,) = call(t, client.set_parameters([Parameter(name, value=value)])).results
    return result


def test_integer_in_params_file_is_accepted(rig: Any) -> None:
    _, t, client = rig
    (value,) = current(t, client, 'brush.mu_x0')
    assert value == 1 and isinstance(value, int)  # as written in the file
    (descriptor,) = call(t, client.describe_parameters(['brush.mu_x0'])).descriptors
    assert descriptor.type == ParameterType.PARAMETER_INTEGER
    (value,) = current(t, client, 'rate_hz')
    assert value == 100 and isinstance(value, int)
    assert wrench_now(t) == expected(load_brush_params(PARAMS))  # mu_x0 1 == 1.0


def test_accepted_change_changes_the_next_wrench(rig: Any) -> None:
    _, t, client = rig
    base = load_brush_params(PARAMS)
    result = set_one(t, client, 'brush.mu_x0', 0.8)
    assert result.successful, result.reason
    assert wrench_now(t) == expected(dataclasses.replace(base, mu_x0=0.8))
    result = set_one(t, client, 'brush.mu_x0', 1)  # an integer live, too
    assert result.successful, result.reason
    assert wrench_now(t) == expected(base)


@pytest.mark.parametrize('value, words', [
    (0.0, ['brush.mu_x0', '0', '(0, 5]']),        # exclusive bound: the core validator
    (7.5, ['brush.mu_x0', '7.5']),                # beyond the ROS range
    ('abc', ['brush.mu_x0', 'abc', 'not a number']),
])
def test_rejected_change_keeps_the_model(rig: Any, value: Any, words: list[str]) -> None:
    _, t, client = rig
    before = wrench_now(t)
    result = set_one(t, client, 'brush.mu_x0', value)
    assert not result.successful
    for word in words:
        assert word in result.reason, result.reason
    assert wrench_now(t) == before
    assert current(t, client, 'brush.mu_x0') == [1]


def test_atomic_set_is_all_or_nothing(rig: Any) -> None:
    _, t, client = rig
    base = load_brush_params(PARAMS)
    before = wrench_now(t)
    result = call(t, client.set_parameters_atomically([
        Parameter('brush.mu_y0', value=0.7), Parameter('brush.cpx', value=-1.0)])).result
    assert not result.successful
    assert 'brush.cpx' in result.reason
    assert current(t, client, 'brush.mu_y0', 'brush.cpx') == [0.95, 5.0e6]
    assert wrench_now(t) == before
    result = call(t, client.set_parameters_atomically([
        Parameter('brush.mu_y0', value=0.7), Parameter('brush.cpx', value=4.0e6)])).result
    assert result.successful, result.reason
    assert wrench_now(t) == expected(dataclasses.replace(base, mu_y0=0.7, cpx=4.0e6))
    result = call(t, client.set_parameters_atomically([
        Parameter('brush.mu_y0', value=0.95), Parameter('brush.cpx', value=5.0e6)])).result
    assert result.successful, result.reason


def test_describe_shows_descriptions_ranges_and_read_only(rig: Any) -> None:
    _, t, client = rig
    cpx, mu, wheels, timeout = call(t, client.describe_parameters(
        ['brush.cpx', 'brush.mu_x0', 'wheels', 'input_timeout'])).descriptors
    assert 'N/m^2' in cpx.description and '(0, 1e+10]' in cpx.description
    assert (cpx.floating_point_range[0].from_value,
            cpx.floating_point_range[0].to_value) == (0.0, 1.0e10)
    assert '0 itself is rejected' in mu.description
    assert mu.type == ParameterType.PARAMETER_INTEGER  # as written in the file
    assert wheels.read_only and not timeout.read_only
    result = set_one(t, client, 'wheels', ['fl'])
    assert not result.successful and 'read-only' in result.reason


def test_model_switch_without_tir_is_rejected(rig: Any) -> None:
    _, t, client = rig
    before = wrench_now(t)
    result = set_one(t, client, 'model', 'magic_formula')
    assert not result.successful
    assert 'magic_formula.tir_file' in result.reason
    result = set_one(t, client, 'model', 'pacejka')
    assert not result.successful and 'pacejka' in result.reason
    assert wrench_now(t) == before


def test_bad_tir_file_is_rejected(rig: Any, tmp_path: Path) -> None:
    _, t, client = rig
    before = wrench_now(t)
    missing = str(tmp_path / 'missing.tir')
    result = set_one(t, client, 'magic_formula.tir_file', missing)
    assert not result.successful and 'missing.tir' in result.reason, result.reason
    garbage = tmp_path / 'garbage.tir'
    garbage.write_text('[MODEL]\nFITTYP = what\n$ not a tyre\n')
    result = set_one(t, client, 'magic_formula.tir_file', str(garbage))
    assert not result.successful and 'magic_formula.tir_file' in result.reason, result.reason
    assert current(t, client, 'magic_formula.tir_file') == ['']
    assert wrench_now(t) == before


@pytest.mark.skipif(not HAVE_MF, reason='tyre_ros.core.tir / magic_formula not written yet')
def test_tir_and_model_switch_live(rig: Any) -> None:
    _, t, client = rig
    before = wrench_now(t)
    tir = sorted(Path(__file__).resolve().parents[1].glob('config/tyres/*.tir'))
    path = str(tir[0] if tir else REFDATA_TIR)
    result = call(t, client.set_parameters_atomically([
        Parameter('magic_formula.tir_file', value=path),
        Parameter('model', value='magic_formula')])).result
    assert result.successful, result.reason
    mf = wrench_now(t)
    assert mf != before
    result = set_one(t, client, 'model', 'brush')
    assert result.successful, result.reason
    assert wrench_now(t) == before


def test_live_node_settings(rig: Any) -> None:
    _, t, client = rig
    assert set_one(t, client, 'frame_id_template', 'tyre_{wheel}').successful
    wrench_now(t)
    assert t.wrenches['fl'][-1].header.frame_id == 'tyre_fl'
    assert not set_one(t, client, 'frame_id_template', '{axle}').successful
    assert not set_one(t, client, 'input_timeout', 0.0).successful
    assert set_one(t, client, 'input_timeout', 2).successful
    assert set_one(t, client, 'frame_id_template', '{wheel}_contact').successful


def test_dynamics_switch_live(rig: Any) -> None:
    """``dynamics`` through the real parameter service: a bad value is rejected with a
    reason naming it and the choices; ``relaxation`` is accepted and its first wrench is
    the steady one (each wheel starts from the steady state of its inputs); and back."""
    _, t, client = rig
    pytest.importorskip('tyre_ros.core.transient')
    before = wrench_now(t)
    for bad in ('transient', 'RELAXATION', 1.0):
        result = set_one(t, client, 'dynamics', bad)
        assert not result.successful
        if isinstance(bad, str):  # our validator; a number is refused by rclpy's type check
            assert 'dynamics' in result.reason and repr(bad) in result.reason
            assert 'steady, relaxation' in result.reason, result.reason
        else:
            assert 'STRING' in result.reason, result.reason
    assert current(t, client, 'dynamics') == ['steady']
    result = set_one(t, client, 'dynamics', 'relaxation')
    assert result.successful, result.reason
    first = wrench_now(t)
    assert first == pytest.approx(before, rel=1e-12, abs=1e-9)
    other = wrench_now(t, tick=9)                     # a step of the inputs: it lags
    assert abs(other[1] - expected(load_brush_params(PARAMS), tick=9)[1]) > 1.0
    result = set_one(t, client, 'dynamics', 'steady')
    assert result.successful, result.reason
    assert wrench_now(t) == before
