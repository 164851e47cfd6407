"""``tyre_ros.paths.resolve_tir_path``: package://, absolute, relative to the params file
and the current directory; the error lists every place looked at. And the tools' ``--tir``.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tyre_ros.core.errors import TyreModelError
from tyre_ros.node.ros_params import ModelBuilder
from tyre_ros.paths import resolve_tir_path

REPO = Path(__file__).resolve().parents[1]
TIR = REPO / 'config' / 'tyres' / 'pacejka2012_205_60R15.tir'


def _prefix(tmp_path: Path, package: str = 'tyre_ros') -> Path:
    """An install prefix in the ament index holding ``package`` with TIR under tyres/."""
    prefix = tmp_path / 'install'
    index = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages'
    index.mkdir(parents=True)
    (index / package).write_text('')
    (prefix / 'share' / package / 'tyres').mkdir(parents=True)
    shutil.copy(TIR, prefix / 'share' / package / 'tyres' / 'installed.tir')
    return prefix


def test_package_url_resolves_through_the_ament_index(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    prefix = _prefix(tmp_path)
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(prefix))
    found = resolve_tir_path('package://tyre_ros/tyres/installed.tir')
    assert found == prefix / 'share' / 'tyre_ros' / 'tyres' / 'installed.tir'


def test_package_url_of_tyre_ros_falls_back_to_the_checkout(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))  # tyre_ros not installed there
    found = resolve_tir_path('package://tyre_ros/config/tyres/pacejka2012_205_60R15.tir')
    assert found == TIR


def test_unknown_package_lists_what_was_looked_at(monkeypatch: pytest.MonkeyPatch,
                                                  tmp_path: Path) -> None:
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    with pytest.raises(TyreModelError) as err:
        resolve_tir_path('package://no_such_pkg/x.tir')
    assert str(err.value) == (
        "magic_formula.tir_file: file 'package://no_such_pkg/x.tir' not found; looked in: "
        "package 'no_such_pkg' (not in the ament index, AMENT_PREFIX_PATH)")


def test_absolute_path(tmp_path: Path) -> None:
    assert resolve_tir_path(str(TIR), [str(tmp_path / 'p.yaml')], cwd=tmp_path) == TIR
    with pytest.raises(TyreModelError) as err:
        resolve_tir_path(str(tmp_path / 'gone.tir'), [str(tmp_path / 'p.yaml')])
    assert str(err.value).endswith(f"looked in: {tmp_path / 'gone.tir'}")


def test_relative_to_the_params_files_then_the_cwd(tmp_path: Path) -> None:
    a, b, cwd = tmp_path / 'a', tmp_path / 'b', tmp_path / 'cwd'
    for d in (a, b, cwd):
        (d / 'tyres').mkdir(parents=True)
    for d in (a, cwd):
        shutil.copy(TIR, d / 'tyres' / 'x.tir')
    files = [str(a / 'p.yaml'), 'b/p.yaml']  # a relative params file: against the cwd
    # the last params file first (b has none), then a, then the current directory
    assert resolve_tir_path('tyres/x.tir', files, cwd=tmp_path) == a / 'tyres' / 'x.tir'
    shutil.copy(TIR, b / 'tyres' / 'x.tir')
    assert resolve_tir_path('tyres/x.tir', files, cwd=tmp_path) == b / 'tyres' / 'x.tir'
    assert resolve_tir_path('tyres/x.tir', [], cwd=cwd) == cwd / 'tyres' / 'x.tir'
    with pytest.raises(TyreModelError) as err:
        resolve_tir_path('tyres/none.tir', files, cwd=cwd, key='--tir')
    assert str(err.value) == (
        "--tir: file 'tyres/none.tir' not found; looked in: "
        f"{cwd / 'b/tyres/none.tir'}; {a / 'tyres/none.tir'}; {cwd / 'tyres/none.tir'}")


def test_model_builder_resolves_next_to_its_params_files(tmp_path: Path) -> None:
    (tmp_path / 'tyres').mkdir()
    shutil.copy(TIR, tmp_path / 'tyres' / 'mine.tir')
    from tyre_ros.replay.engine import node_defaults
    values = dict(node_defaults(), model='magic_formula',
                  **{'magic_formula.tir_file': 'tyres/mine.tir'})
    model = ModelBuilder([str(tmp_path / 'node.yaml')]).candidate(
        values, changed=['magic_formula.tir_file'])
    assert model.kind == 'magic_formula' and model.tyre is not None
    with pytest.raises(TyreModelError, match=r'looked in: .*node_dir.*tyres/mine\.tir'):
        ModelBuilder([str(tmp_path / 'node_dir' / 'node.yaml')]).candidate(
            values, changed=['magic_formula.tir_file'])


def test_tools_take_package_urls(tmp_path: Path) -> None:
    url = 'package://tyre_ros/config/tyres/pacejka2012_205_60R15.tir'
    cli = [sys.executable, '-m', 'tyre_ros.cli']
    ok = subprocess.run([*cli, 'plot', '--tir', url, '--out', str(tmp_path / 'plots')],
                        capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert ok.returncode == 0, ok.stderr
    bad = subprocess.run([*cli, 'plot', '--tir', 'nowhere.tir', '--out', str(tmp_path)],
                         capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert bad.returncode != 0
    assert f"--tir: file 'nowhere.tir' not found; looked in: {tmp_path / 'nowhere.tir'}" in \
        bad.stderr, bad.stderr
