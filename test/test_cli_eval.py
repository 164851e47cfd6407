"""``tyre-ros eval`` end to end, through real files."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tyre_ros.cli import main
from tyre_ros.config import load_brush_params
from tyre_ros.core import BrushParams, evaluate_brush


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding='utf-8')
    return path


def _read(path: Path) -> list[dict[str, str]]:
    with open(path, newline='', encoding='utf-8') as handle:
        return list(csv.DictReader(handle))


def test_eval_round_trip_matches_the_core(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                          ) -> None:
    rng = np.random.default_rng(3)
    n = 200
    data = {'vx': rng.uniform(0, 40, n), 'slip': rng.uniform(-1, 1, n),
            'alpha': rng.uniform(-0.3, 0.3, n), 'fz': rng.uniform(0, 8000, n)}
    lines = ['alpha,fz,slip,vx']  # any column order
    lines += [f'{data["alpha"][i]!r},{data["fz"][i]!r},{data["slip"][i]!r},{data["vx"][i]!r}'
              for i in range(n)]
    src = _write(tmp_path / 'in.csv', '\n'.join(lines) + '\n')
    out = tmp_path / 'out.csv'
    assert main(['eval', '--model', 'brush', '--set', 'mu_x0=0.8', '--input', str(src),
                 '--output', str(out)]) == 0
    rows = _read(out)
    ref = evaluate_brush(BrushParams(mu_x0=0.8), **data)
    assert len(rows) == n
    for name in ('fx', 'fy', 'mz', 'transition_x', 'adhesion_fraction', 'mu_sliding'):
        np.testing.assert_array_equal([float(r[name]) for r in rows], getattr(ref, name))
    assert {r['status'] for r in rows} == {'ok'}
    assert set(r['regime'] for r in rows) <= {'rolling', 'partial_sliding', 'total_sliding',
                                               'airborne'}
    assert f'{n} rows, {n} valid, 0 invalid' in capsys.readouterr().err


def test_malformed_rows_are_reported_not_fatal(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    src = _write(tmp_path / 'in.csv', 'vx,slip,alpha,fz\n20,0.01,0,4000\n20,abc,0,4000\n'
                                      '20,-3,0,4000\n20,0.02,2.0,4000\n20,0.01,0,\n')
    out = tmp_path / 'out.csv'
    assert main(['eval', '--input', str(src), '--output', str(out)]) == 0
    rows = _read(out)
    assert [r['status'] for r in rows][0] == 'ok'
    assert "line 3: column slip: 'abc' is not a number" == rows[1]['status']
    assert 'slip below -1' in rows[2]['status'] and '90 deg' in rows[3]['status']
    assert "column fz: '' is not a number" in rows[4]['status']
    assert rows[1]['fx'] == 'nan' and float(rows[0]['fx']) > 0
    err = capsys.readouterr().err
    assert '5 rows, 1 valid, 4 invalid' in err
    # --strict turns invalid rows into a failing exit status
    assert main(['eval', '--strict', '--input', str(src), '--output', str(out)]) == 1


def test_unreadable_inputs_fail_with_a_clear_message(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['eval', '--input', str(tmp_path / 'nope.csv'), '--output', '-']) == 2
    assert 'nope.csv: cannot read' in capsys.readouterr().err
    src = _write(tmp_path / 'in.csv', 'vx,slip,fz\n1,2,3\n')
    assert main(['eval', '--input', str(src), '--output', '-']) == 2
    assert 'missing column(s) alpha' in capsys.readouterr().err


def test_malformed_yaml_names_file_and_line(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    bad = _write(tmp_path / 'bad.yaml', 'brush:\n  mu_x0: 1.0\n  cpx: [1, 2\n  cpy0: 3\n')
    src = _write(tmp_path / 'in.csv', 'vx,slip,alpha,fz\n20,0.01,0,4000\n')
    assert main(['eval', '--params', str(bad), '--input', str(src), '--output', '-']) == 2
    err = capsys.readouterr().err
    assert f'{bad}:4' in err and 'malformed YAML' in err
    wrong = _write(tmp_path / 'wrong.yaml', 'brush:\n  mu_x0: -1\n')
    assert main(['eval', '--params', str(wrong), '--input', str(src), '--output', '-']) == 2
    err = capsys.readouterr().err
    assert str(wrong) in err and 'mu_x0' in err and '-1' in err and '(0, 5]' in err


def test_params_files_in_every_layout(tmp_path: Path) -> None:
    shipped = Path(__file__).resolve().parents[1] / 'config' / 'tyre_node.yaml'
    assert load_brush_params(shipped) == BrushParams()
    plain = _write(tmp_path / 'plain.yaml', 'mu_x0: 1   # an integer is fine\ncpx: 4.0e6\n')
    assert load_brush_params(plain) == BrushParams(mu_x0=1.0, cpx=4.0e6)
    wild = _write(tmp_path / 'ros.yaml', '/**:\n  ros__parameters:\n    brush:\n'
                                         '      mu_y0: 0.7\n')
    assert load_brush_params(wild, ['mu_x0=0.9']) == BrushParams(mu_y0=0.7, mu_x0=0.9)


def test_console_script_help_documents_units() -> None:
    exe = Path(sys.executable).with_name('tyre-ros')
    if not exe.exists():
        pytest.skip('tyre-ros console script not installed in this environment')
    out = subprocess.run([str(exe), 'eval', '--help'], capture_output=True, text=True,
                         check=True).stdout
    assert 'slip' in out and 'ISO 8855' in out and 'alpha > 0 gives Fy < 0' in out
