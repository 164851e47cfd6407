"""ROS conventions of tyre_node (issue 12), through real node processes.

* ``/diagnostics``: status names and hardware ids carry the fully qualified node name, so
  two vehicles (``/car1``, ``/car2``) never collide.
* a mistyped parameter (``-p`` or params file) warns at start-up, naming the closest one.
* ``qos_overrides./<topic>.{subscription,publisher}.<policy>`` changes the QoS the node
  requests and offers (seen from another node's graph queries).
* a relative ``magic_formula.tir_file`` is found next to the params file; a missing one is
  a start-up error listing every place looked at.
* ``patch.numeric``: ``<wheel>/patch_values`` (Float64MultiArray) carries the numbers of
  ``<wheel>/patch`` in the documented layout; ``patch.strings: false`` drops the strings.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from test_node_support import (
    PARAMS,
    RELIABLE,
    REPO,
    WHEELS,
    NodeProcess,
    Tester,
    inputs_for,
    kv,
    stamp_ns,
)

from tyre_ros.core.conventions import regime_text
from tyre_ros.node.messages import PatchValuesEncoder
from tyre_ros.node.ros_params import unknown_parameters

TIR = REPO / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir'


def _names(diagnostics: list[DiagnosticArray]) -> set[tuple[str, str]]:
    return {(s.name, s.hardware_id) for arr in diagnostics for s in arr.status}


def test_two_vehicles_have_distinct_diagnostics(tmp_path: Path) -> None:
    car1 = NodeProcess(tmp_path, '/car1', extra=('-p', f'record.path:={tmp_path / "rec1"}'))
    car2 = NodeProcess(tmp_path, '/car2')
    t = Tester()
    try:
        t.listen('/car1', (), diagnostics=True)
        expected = {(f'/{car}/tyre_node: {w}', f'/{car}/tyre_node/{w}')
                    for car in ('car1', 'car2') for w in WHEELS}
        expected.add(('/car1/tyre_node: recording', '/car1/tyre_node/recording'))
        assert t.spin_until(lambda: expected <= _names(t.diagnostics), 30.0), (
            sorted(_names(t.diagnostics)), car1.stderr(), car2.stderr())
    finally:
        t.close()
        rc1, rc2 = car1.stop(), car2.stop()
    assert (rc1, rc2) == (0, 0), (car1.stderr(), car2.stderr())
    seen = _names(t.diagnostics)
    # nothing without the namespace, and every hardware id belongs to one status name
    assert not [n for n, _ in seen if not n.startswith(('/car1/tyre_node: ',
                                                        '/car2/tyre_node: '))], seen
    hw = [h for _, h in seen]
    assert len(set(hw)) == len({n for n, _ in seen}), seen


def _wait_for(proc: NodeProcess, text: str, timeout: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in proc.stderr() + proc.stdout():
            return True
        time.sleep(0.1)
    return False


def test_mistyped_parameters_warn_with_the_closest_name(tmp_path: Path) -> None:
    doc = yaml.safe_load(PARAMS.read_text())
    doc['/**/tyre_node']['ros__parameters']['input_timeuot'] = 0.4  # typo in the file
    params = tmp_path / 'typo.yaml'
    params.write_text(yaml.safe_dump(doc))
    proc = NodeProcess(tmp_path, '/typo', params_file=params,
                       extra=('-p', 'brush.mu_x00:=0.5', '-p', 'zzzz_qqqq:=1'))
    try:
        assert _wait_for(proc, 'serving wheels'), proc.stderr()
    finally:
        rc = proc.stop()
    log = proc.stderr() + proc.stdout()
    assert rc == 0, log
    assert ("unknown parameter 'brush.mu_x00' ignored (not a tyre_node parameter; did you "
            "mean 'brush.mu_x0'?)") in log
    assert "unknown parameter 'input_timeuot' ignored" in log
    assert "did you mean 'input_timeout'?" in log
    assert "unknown parameter 'zzzz_qqqq' ignored (not a tyre_node parameter)" in log
    # the known parameters of the shipped file raise no warning
    assert log.count('unknown parameter') == 3, log


def test_unknown_parameters_pure() -> None:
    known = ['brush.mu_x0', 'brush.mu_y0', 'input_timeout']
    assert unknown_parameters(['brush.mu_x0', 'input_timeout'], known) == []
    assert unknown_parameters(['brush.mu_y00'], known) == [
        "unknown parameter 'brush.mu_y00' ignored (not a tyre_node parameter; did you mean "
        "'brush.mu_y0'?)"]


def test_qos_overrides_change_the_offered_and_requested_qos(tmp_path: Path) -> None:
    ns = '/qos_over'
    proc = NodeProcess(tmp_path, ns, extra=(
        '-p', f'qos_overrides.{ns}/fl/speed.subscription.reliability:=reliable',
        '-p', f'qos_overrides.{ns}/fl/speed.subscription.depth:=7',
        '-p', f'qos_overrides.{ns}/fl/wrench.publisher.durability:=transient_local',
        '-p', f'qos_overrides.{ns}/fl/patch.publisher.reliability:=best_effort',
        '-p', f'qos_overrides.{ns}/fl/sped.subscription.reliability:=reliable'))  # typo
    t = Tester()
    try:
        def info(kind: str, topic: str) -> list[Any]:
            get = (t.node.get_subscriptions_info_by_topic if kind == 'sub'
                   else t.node.get_publishers_info_by_topic)
            return [i for i in get(f'{ns}/{topic}') if i.node_name == 'tyre_node']

        topics = [('sub', 'fl/speed'), ('sub', 'fr/speed'), ('pub', 'fl/wrench'),
                  ('pub', 'fr/wrench'), ('pub', 'fl/patch')]
        assert t.spin_until(lambda: all(info(k, n) for k, n in topics), 30.0), proc.stderr()
        fl_speed, fr_speed = info('sub', 'fl/speed')[0].qos_profile, info(
            'sub', 'fr/speed')[0].qos_profile
        assert fl_speed.reliability == ReliabilityPolicy.RELIABLE
        assert fr_speed.reliability == ReliabilityPolicy.BEST_EFFORT  # qos.reliability
        fl_wrench, fr_wrench = info('pub', 'fl/wrench')[0].qos_profile, info(
            'pub', 'fr/wrench')[0].qos_profile
        assert fl_wrench.durability == DurabilityPolicy.TRANSIENT_LOCAL
        assert fr_wrench.durability == DurabilityPolicy.VOLATILE
        assert fl_wrench.reliability == ReliabilityPolicy.RELIABLE
        assert info('pub', 'fl/patch')[0].qos_profile.reliability == \
            ReliabilityPolicy.BEST_EFFORT
    finally:
        t.close()
        rc = proc.stop()
    log = proc.stderr() + proc.stdout()
    assert rc == 0, log
    assert log.count('unknown parameter') == 1, log
    assert (f"unknown parameter 'qos_overrides.{ns}/fl/sped.subscription.reliability' "
            f"ignored (not a tyre_node parameter; did you mean 'qos_overrides.{ns}/fl/speed."
            "subscription.reliability'?)") in log


def test_tir_file_relative_to_the_params_file(tmp_path: Path) -> None:
    (tmp_path / 'tyres').mkdir()
    shutil.copy(TIR, tmp_path / 'tyres' / 'next_to_params.tir')
    doc = yaml.safe_load(PARAMS.read_text())
    doc['/**/tyre_node']['ros__parameters']['model'] = 'magic_formula'
    doc['/**/tyre_node']['ros__parameters']['magic_formula']['tir_file'] = \
        'tyres/next_to_params.tir'
    params = tmp_path / 'mf.yaml'
    params.write_text(yaml.safe_dump(doc))
    proc = NodeProcess(tmp_path, '/tir_rel', params_file=params)  # cwd: the repository
    try:
        assert _wait_for(proc, 'serving wheels'), proc.stderr()
    finally:
        rc = proc.stop()
    assert rc == 0, proc.stderr()
    assert 'magic_formula (tyres/next_to_params.tir) model' in proc.stderr() + proc.stdout()

    doc['/**/tyre_node']['ros__parameters']['magic_formula']['tir_file'] = 'tyres/none.tir'
    params.write_text(yaml.safe_dump(doc))
    bad = NodeProcess(tmp_path, '/tir_missing', params_file=params)
    rc = bad.proc.wait(60)
    assert rc == 2, bad.stderr()
    assert (f"tyre_node: error: magic_formula.tir_file: file 'tyres/none.tir' not found; "
            f"looked in: {tmp_path / 'tyres/none.tir'}; {REPO / 'tyres/none.tir'}"
            ) in bad.stderr(), bad.stderr()


def _raw_listener(t: Tester, topic: str, msg_type: Any, out: list[Any]) -> None:
    t.subs.append(t.node.create_subscription(msg_type, topic, out.append, RELIABLE))


def test_patch_values_equal_the_patch_strings(tmp_path: Path) -> None:
    ns = '/patch_num'
    bag = tmp_path / 'rec'
    proc = NodeProcess(tmp_path, ns, extra=('-p', 'patch.numeric:=true',
                                            '-p', f'record.path:={bag}'))
    t = Tester()
    values: list[Float64MultiArray] = []
    try:
        t.publishers(ns, ('fl',))
        t.listen(ns, ('fl',))
        _raw_listener(t, f'{ns}/fl/patch_values', Float64MultiArray, values)
        t.wait_discovery()
        t.warm_up(('fl',))
        values.clear()
        for tick in range(20):
            n = len(t.patches['fl'])
            t.send('fl', inputs_for(tick, 0))
            assert t.spin_until(lambda n=n: len(t.patches['fl']) > n), proc.stderr()
        assert t.spin_until(lambda: len(values) >= 20), (len(values), proc.stderr())
    finally:
        t.close()
        rc = proc.stop()
    assert rc == 0, proc.stderr()
    # data[0] is the stamp in s, computed as t_ns * 1e-9 from the patch's stamp
    by_stamp = {stamp_ns(p) * 1e-9: p.status[0] for p in t.patches['fl']}
    fields = values[0].layout.dim[0].label.split(',')
    compared = 0
    for msg in values:
        dim = msg.layout.dim[0]
        assert dim.label.split(',') == fields and dim.size == dim.stride == len(fields)
        assert msg.layout.data_offset == 0 and len(msg.data) == len(fields)
        status = by_stamp.get(msg.data[0])
        if status is None:  # a late answer to a warm-up tick (its patch was dropped)
            continue
        text = kv(status)
        # the documented layout: stamp, then the patch's keys in order, without model
        assert fields == ['stamp', *[v.key for v in status.values if v.key != 'model']]
        for name, number in zip(fields[1:], msg.data[1:], strict=True):
            if name == 'regime':
                assert regime_text(int(number)) == text[name] == status.message
            else:
                assert number == float(text[name]), name  # bit for bit (repr round trip)
        compared += 1
    assert compared >= 20
    assert fields[:3] == ['stamp', 'contact_half_length', 'transition_x']
    # recorded too, the bytes published
    from tyre_ros.bag import open_bag
    with open_bag(bag) as rec:
        recorded = [deserialize_message(bytes(m.data), Float64MultiArray)
                    for m in rec.messages([f'{ns}/fl/patch_values'])]
    assert [list(m.data) for m in values] == [list(m.data) for m in recorded[-len(values):]]
    # the replay writes the patch_values the node recorded, byte for byte
    from tyre_ros.cli import main
    assert main(['replay', str(bag), '--out', str(tmp_path / 'replayed')]) == 0
    topics = [f'{ns}/{w}/{kind}' for w in ('fl',) for kind in ('patch', 'patch_values')]
    with open_bag(bag) as rec, open_bag(tmp_path / 'replayed') as out:
        for topic in topics:
            mine = [bytes(m.data) for m in out.messages([topic])]
            theirs = [bytes(m.data) for m in rec.messages([topic])]
            assert len(mine) >= 20 and mine == theirs, topic


def test_patch_strings_off_removes_the_diagnostic_array(tmp_path: Path) -> None:
    ns = '/patch_off'
    proc = NodeProcess(tmp_path, ns, extra=('-p', 'patch.strings:=false',
                                            '-p', 'patch.numeric:=true'))
    t = Tester()
    try:
        assert t.spin_until(lambda: bool(t.node.get_publishers_info_by_topic(
            f'{ns}/fl/patch_values')), 30.0), proc.stderr()
        assert t.node.get_publishers_info_by_topic(f'{ns}/fl/patch') == []
    finally:
        t.close()
        assert proc.stop() == 0, proc.stderr()


def test_patch_values_encoder_matches_rclpy() -> None:
    columns = {'contact_half_length': np.array([0.05, 0.07]), 'regime': np.array([0.0, 2.0]),
               'x': [1.0, -2.5e-300]}
    raw = PatchValuesEncoder().encode(1_700_000_000_123_456_789, columns, 1)
    msg = deserialize_message(raw, Float64MultiArray)
    ref = Float64MultiArray(data=[1_700_000_000_123_456_789 * 1e-9, 0.07, 2.0, -2.5e-300])
    ref.layout.dim = [MultiArrayDimension(label='stamp,contact_half_length,regime,x', size=4,
                                          stride=4)]
    assert msg == ref
    assert len(raw) == len(serialize_message(ref))  # padding bytes aside, the same layout


def test_vehicle_mode_names_and_qos_overrides_in_process() -> None:
    import rclpy
    from rclpy.context import Context

    from tyre_ros.node.tyre_node import TyreNode
    context = Context()
    rclpy.init(context=context, args=[
        'tyre_node', '--ros-args', '--params-file', str(PARAMS), '-p', 'inputs:=vehicle',
        '-r', '__ns:=/car3',
        '-p', 'qos_overrides./car3/odom.subscription.reliability:=reliable',
        '-p', 'qos_overrides./car3/vehicle_wrench.publisher.durability:=transient_local'])
    node = TyreNode(context=context)
    try:
        front = node._vehicle
        assert front.subscriptions['odom'].qos_profile.reliability == \
            ReliabilityPolicy.RELIABLE
        assert front.subscriptions['joint_states'].qos_profile.reliability == \
            ReliabilityPolicy.BEST_EFFORT  # the others keep qos.reliability
        assert front.wrench_pub.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
        out: list[bytes] = []
        node._publish_raw = lambda pub, raw, t: out.append(bytes(raw))  # type: ignore
        node._report.due_ns = 0
        node._publish_diagnostics()
        (msg,) = [deserialize_message(r, DiagnosticArray) for r in out]
        names = {s.name: s.hardware_id for s in msg.status}
        assert names == {**{f'/car3/tyre_node: {w}': f'/car3/tyre_node/{w}'
                            for w in front.wheels},
                         '/car3/tyre_node: vehicle inputs': '/car3/tyre_node/vehicle_inputs'}
    finally:
        node.close()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
