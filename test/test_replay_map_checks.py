"""``tyre-ros replay --map``: a mapped series outside the input's plausible range is warned
about, naming the topic and field; the one wheel of unprefixed maps is named ``wheel``."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rclpy')
from rclpy.serialization import serialize_message  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from tyre_ros.bag import BagWriter, open_bag  # noqa: E402
from tyre_ros.cli import main  # noqa: E402
from tyre_ros.core.conventions import PLAUSIBLE_RANGES, implausible  # noqa: E402
from tyre_ros.replay.inputs import Layout, Source, plausibility_warnings  # noqa: E402

T0 = 1_700_000_000_000_000_000


def _foreign_bag(path: Path, n: int = 50) -> None:
    """A bag of another stack: vehicle speed [m/s], wheel spin [rad/s], a load [N]."""
    series = {'/car_speed': np.full(n, 20.0), '/spin_rate': np.full(n, 63.3),
              '/load_cell': np.linspace(3000.0, 5000.0, n)}
    with BagWriter(path) as writer:
        for topic in series:
            writer.add_topic(topic, 'std_msgs/msg/Float64')
        for i in range(n):
            for topic, values in series.items():
                writer.write(topic, serialize_message(Float64(data=float(values[i]))),
                             T0 + i * 10_000_000)


def test_plausible_ranges_in_one_place() -> None:
    assert PLAUSIBLE_RANGES['slip'][:2] == (-5.0, 5.0)
    assert PLAUSIBLE_RANGES['alpha'][:2] == (-math.pi / 2, math.pi / 2)
    assert PLAUSIBLE_RANGES['speed'][:2] == (-150.0, 150.0)
    assert PLAUSIBLE_RANGES['fz'][:2] == (0.0, 1e5)
    assert implausible('slip', [0.1, -0.5, 5.0, math.nan]) is None  # bounds inclusive
    assert implausible('slip', [0.1, 63.0, -6.0, math.inf]) == (2, 3, -6.0, 63.0)
    assert implausible('fz', [-1.0, 4000.0]) == (1, 2, -1.0, 4000.0)
    assert implausible('speed', [151.0]) == (1, 1, 151.0, 151.0)
    assert implausible('alpha', [1.6]) == (1, 1, 1.6, 1.6)


def test_only_mapped_series_are_judged() -> None:
    mapped = Source('fl', 'slip', '/spin_rate', 'data', mapped=True)
    found = Source('fr', 'slip', '/veh/fr/slip')
    layout = Layout('', ('fl', 'fr'), (mapped, found))
    series = {('fl', 'slip'): np.array([63.0, 0.0]), ('fr', 'slip'): np.array([63.0])}
    assert plausibility_warnings(layout, series) == [
        '--map fl.slip <- /spin_rate:data: 1 of 2 values outside the plausible slip range '
        '[-5, 5] - (min 0, max 63); is this the right topic, field and scale?']


def test_replay_warns_about_a_wheel_spin_mapped_as_slip(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _foreign_bag(tmp_path / 'foreign')
    args = ['replay', str(tmp_path / 'foreign'), '--publish-on', 'any_input',
            '--map', 'speed=/car_speed', '--map', 'alpha=0', '--map', 'fz=/load_cell']
    assert main([*args, '--map', 'slip=/spin_rate', '--out', str(tmp_path / 'bad')]) == 0
    err = capsys.readouterr().err
    assert 'tyre-ros replay: warning: --map wheel.slip <- /spin_rate:data: ' in err, err
    assert (' values outside the plausible slip range [-5, 5] - (min 63.3, max 63.3); is this '
            'the right topic, field and scale?') in err, err
    assert err.count('warning: --map') == 1  # speed and load are plausible
    # the one wheel of unprefixed maps is called 'wheel' (as --help says)
    with open_bag(tmp_path / 'bad') as out:
        assert '/wheel/wrench' in out.topics
    # scaled into a slip-like range (and a negative load): the load is named instead
    assert main([*args[:-2], '--map', 'fz=/load_cell*-1', '--map',
                 'slip=/spin_rate*0.001', '--out', str(tmp_path / 'ok')]) == 0
    err = capsys.readouterr().err
    assert 'slip range' not in err
    assert '--map wheel.fz <- /load_cell:data*-1: ' in err, err
    assert 'values outside the plausible fz range [0, 100000] N (min -5000, max -3000)' in err


def test_help_says_how_the_wheel_is_named(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(['replay', '--help'])
    out = ' '.join(capsys.readouterr().out.split())
    assert "one wheel named 'wheel'" in out and 'plausible range' in out
