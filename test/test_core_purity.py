"""The core imports numpy and the standard library only."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

CORE = Path(__file__).resolve().parents[1] / 'tyre_ros' / 'core'
ALLOWED = set(sys.stdlib_module_names) | {'numpy'}


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
        if isinstance(node, ast.Import):
            names.update(alias.name.split('.')[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split('.')[0])
    return names


def test_core_imports_only_numpy_and_stdlib() -> None:
    files = sorted(CORE.glob('*.py'))
    assert len(files) >= 5
    for path in files:
        foreign = _imports(path) - ALLOWED
        assert not foreign, f'{path.name} imports {sorted(foreign)}'


def test_the_check_itself_catches_a_foreign_import(tmp_path: Path) -> None:
    bad = tmp_path / 'bad.py'
    bad.write_text('import yaml\nfrom rclpy.node import Node\nimport numpy as np\n')
    assert _imports(bad) - ALLOWED == {'yaml', 'rclpy'}
