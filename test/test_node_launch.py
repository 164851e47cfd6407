"""launch/tyre_node.launch.py: checked without importing launch; run fully where it imports."""

from __future__ import annotations

import ast
import importlib.util
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LAUNCH = REPO / 'launch' / 'tyre_node.launch.py'


def _node_call() -> ast.Call:
    tree = ast.parse(LAUNCH.read_text(), filename=str(LAUNCH))
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
             and isinstance(n.func, ast.Name) and n.func.id == 'Node']
    assert len(calls) == 1, 'one launch_ros Node'
    assert any(isinstance(n, ast.FunctionDef) and n.name == 'generate_launch_description'
               for n in tree.body)
    return calls[0]


def _kw(call: ast.Call, name: str) -> ast.expr:
    return next(k.value for k in call.keywords if k.arg == name)


def test_launch_names_the_real_executable_and_package() -> None:
    call = _node_call()
    package = ast.literal_eval(_kw(call, 'package'))
    executable = ast.literal_eval(_kw(call, 'executable'))
    setup = (REPO / 'setup.py').read_text()
    assert f'{executable} = tyre_ros.node.main:main' in setup
    assert re.search(rf'<name>{package}</name>', (REPO / 'package.xml').read_text())


def test_launch_uses_an_existing_params_file_and_namespace_argument() -> None:
    text = LAUNCH.read_text()
    tree = ast.parse(text)
    joins = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
             and getattr(n.func, 'attr', '') == 'join']
    parts = [ast.literal_eval(a) for j in joins for a in j.args[1:]]
    assert parts == ['config', 'tyre_node.yaml']
    assert (REPO / 'config' / 'tyre_node.yaml').is_file()
    assert "get_package_share_directory('tyre_ros')" in text
    declared = [ast.literal_eval(n.args[0]) for n in ast.walk(tree)
                if isinstance(n, ast.Call) and getattr(n.func, 'id', '') ==
                'DeclareLaunchArgument']
    assert 'namespace' in declared
    assert "namespace=LaunchConfiguration('namespace')" in text
    # the launch file is installed with the package
    assert "glob('launch/*.launch.py')" in (REPO / 'setup.py').read_text()


@pytest.mark.skipif(importlib.util.find_spec('launch_ros') is None,
                    reason='launch_ros is not installed here')
def test_launch_description_builds() -> None:  # pragma: no cover - needs launch_ros
    spec = importlib.util.spec_from_file_location('tyre_node_launch', LAUNCH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    from launch_ros.actions import Node
    assert any(isinstance(e, Node) for e in description.entities)
