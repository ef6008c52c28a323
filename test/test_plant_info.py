"""``ehservo plant-info``: linearisation and envelope, text and JSON."""

import json
import subprocess
import sys

from ehservo_ros.cli import main
from ehservo_ros.rosenv import child_env
import pytest


def test_plant_info_json_subprocess():
    proc = subprocess.run([sys.executable, '-m', 'ehservo_ros.cli', 'plant-info', '--json'],
                          capture_output=True, text=True, env=child_env(), timeout=120)
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info['wh2'] == pytest.approx(5852.0, rel=0.005)
    assert info['two_xi_wh'] == pytest.approx(30.0, rel=0.005)
    assert info['b'] == pytest.approx(13.49e3, rel=0.005)
    assert info['wh_hz'] == pytest.approx(12.2, abs=0.05)
    assert info['xi_h'] == pytest.approx(0.196, abs=0.001)
    assert info['f_limit_hz'] == pytest.approx(22.0, abs=0.8)


def test_plant_info_text_amplitude_and_config(tmp_path, capsys):
    assert main(['plant-info', '--amplitude-deg', '2']) == 0
    out = capsys.readouterr().out
    assert 'w_h^2' in out and '5852.0' in out and 'f_limit' in out
    path = tmp_path / 'plant.yaml'
    path.write_text('plant_node:\n  ros__parameters:\n    hydraulics:\n'
                    '      supply_pressure: 28.0e+6\n')
    assert main(['plant-info', '--config', str(path), '--json']) == 0
    info = json.loads(capsys.readouterr().out)
    assert info['f_limit_hz'] > 23.0
    assert info['b'] > 13.49e3 * 1.1


def test_plant_info_bad_input(tmp_path, capsys):
    path = tmp_path / 'bad.yaml'
    path.write_text('plant_node:\n  ros__parameters:\n    hydraulics:\n      inertia: -1.0\n')
    assert main(['plant-info', '--config', str(path)]) == 2
    err = capsys.readouterr().err
    assert 'hydraulics.inertia' in err and '-1.0' in err
    assert main(['plant-info', '--amplitude-deg', '0']) == 2
    assert 'amplitude_deg' in capsys.readouterr().err
