"""launch/tyre_node.launch.py: checked without importing launch; run fully where it imports."""

from __future__ import annotations

import ast
import importlib.util
import re
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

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
    assert 'namespace' in _declared(tree)
    # the launch file is installed with the package
    assert "glob('launch/*.launch.py')" in (REPO / 'setup.py').read_text()


def _declared(tree: ast.AST) -> set[str]:
    return {ast.literal_eval(n.args[0]) for n in ast.walk(tree) if isinstance(n, ast.Call)
            and getattr(n.func, 'id', '') == 'DeclareLaunchArgument'}


class _Recorder:
    """Stand-in for a launch class: keeps its arguments."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


class _LaunchConfiguration:
    def __init__(self, name: str) -> None:
        self.name = name

    def perform(self, context: dict[str, str]) -> str:
        return context[self.name]


def _stand_in_launch(monkeypatch: pytest.MonkeyPatch) -> ModuleType:
    """The launch file executed against stand-ins of launch and launch_ros (which have no
    wheels here): what it declares and what Node it would start can then be checked."""
    modules = {name: ModuleType(name) for name in (
        'launch', 'launch.actions', 'launch.substitutions', 'launch_ros',
        'launch_ros.actions')}
    modules['launch'].LaunchDescription = _Recorder  # type: ignore[attr-defined]
    modules['launch.actions'].DeclareLaunchArgument = _Recorder  # type: ignore[attr-defined]
    modules['launch.actions'].OpaqueFunction = _Recorder  # type: ignore[attr-defined]
    modules['launch.substitutions'].LaunchConfiguration = (  # type: ignore[attr-defined]
        _LaunchConfiguration)
    modules['launch_ros.actions'].Node = _Recorder  # type: ignore[attr-defined]
    for name, module in modules.items():
        monkeypatch.setitem(sys.modules, name, module)
    import ament_index_python.packages as packages
    monkeypatch.setattr(packages, 'get_package_share_directory',
                        lambda name: str(REPO) if name == 'tyre_ros' else '/nowhere')
    spec = importlib.util.spec_from_file_location('tyre_node_launch_stand_in', LAUNCH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _launch(module: ModuleType, **given: str) -> _Recorder:
    description = module.generate_launch_description()
    entities = description.args[0]
    defaults = {e.args[0]: e.kwargs['default_value'] for e in entities
                if e.args and isinstance(e.args[0], str)}
    assert set(given) <= set(defaults), set(given) - set(defaults)
    opaque = [e for e in entities if 'function' in e.kwargs]
    assert len(opaque) == 1
    nodes = opaque[0].kwargs['function']({**defaults, **given})
    assert len(nodes) == 1
    node: _Recorder = nodes[0]
    return node


def test_launch_arguments_override_real_parameters_only_when_given(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from tyre_ros.node import ros_params
    module = _stand_in_launch(monkeypatch)
    node = _launch(module)
    assert node.kwargs['package'] == 'tyre_ros' and node.kwargs['executable'] == 'tyre_node'
    params = node.kwargs['parameters']
    assert params[0] == str(REPO / 'config' / 'tyre_node.yaml')
    assert params[-1] == {'use_sim_time': False}  # empty arguments leave the params file
    assert node.kwargs['ros_arguments'] == ['--log-level', 'info']
    assert node.kwargs['namespace'] == ''

    given = {'model': 'magic_formula', 'tir_file': 'config/tyres/pacejka2012_205_60R15.tir',
             'dynamics': 'relaxation', 'inputs': 'vehicle', 'record_path': '/tmp/run1',
             'use_sim_time': 'true', 'log_level': 'debug', 'namespace': 'car2',
             'vehicle_file': str(REPO / 'config' / 'vehicle.yaml')}
    node = _launch(module, **given)
    params = node.kwargs['parameters']
    assert params[1] == given['vehicle_file'] and Path(params[1]).is_file()
    overrides = params[-1]
    assert overrides.pop('use_sim_time') is True
    assert set(overrides) == {param for _, param in module.OVERRIDES}
    for name, value in overrides.items():  # each is a real setting that takes the value
        assert name in ros_params.SETTINGS_BY_NAME, name
        assert ros_params.check_setting(name, value) == value
    assert node.kwargs['ros_arguments'] == ['--log-level', 'debug']
    assert node.kwargs['namespace'] == 'car2'


@pytest.mark.skipif(importlib.util.find_spec('launch_ros') is None,
                    reason='launch_ros is not installed here')
def test_launch_description_builds() -> None:  # pragma: no cover - needs launch_ros
    spec = importlib.util.spec_from_file_location('tyre_node_launch', LAUNCH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    names = {e.name for e in description.entities if isinstance(e, DeclareLaunchArgument)}
    assert {'namespace', 'params_file', 'model', 'tir_file', 'log_level', 'inputs'} <= names
    assert any(isinstance(e, OpaqueFunction) for e in description.entities)
