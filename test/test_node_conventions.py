"""ROS conventions of tyre_node (issue 12), through real node processes.

* ``/diagnostics``: status names and hardware ids carry the fully qualified node name, so
  two vehicles (``/car1``, ``/car2``) never collide.
"""

from __future__ import annotations

from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from test_node_support import WHEELS, NodeProcess, Tester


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
