"""ROS conventions of tyre_node (issue 12), through real node processes.

* ``/diagnostics``: status names and hardware ids carry the fully qualified node name, so
  two vehicles (``/car1``, ``/car2``) never collide.
* a mistyped parameter (``-p`` or params file) warns at start-up, naming the closest one.
"""

from __future__ import annotations

import time
from pathlib import Path

import yaml
from diagnostic_msgs.msg import DiagnosticArray
from test_node_support import PARAMS, WHEELS, NodeProcess, Tester

from tyre_ros.node.ros_params import unknown_parameters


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
