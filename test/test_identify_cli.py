"""``ehservo identify``: arguments, JSON, the parameter file it writes, the plot, bad input."""

import json
import os
from pathlib import Path
import subprocess
import sys

from ehservo_ros.cli import main
from ehservo_ros.core.friction import FrictionParams
from ehservo_ros.core.paramspec import from_mapping, load_ros_parameters
from ehservo_ros.rosenv import child_env
import pytest

TABLE2 = '/work/shared/data/friction_table2.csv'
ROOT = Path(__file__).resolve().parents[1]


def _json(capsys, *argv):
    assert main(['identify', '--csv', TABLE2, '--json', *argv]) == 0
    return json.loads(capsys.readouterr().out)


def test_json_keys_and_target(capsys):
    data = _json(capsys)
    for key in ('params', 'rmse_nm', 'max_abs_error_nm', 'method', 'runs', 'per_run',
                'ga_best', 'ga_mean', 'lsq', 'paper_table1'):
        assert key in data
    assert sorted(data['params']) == ['k1', 'k2', 'k3', 'k4', 'k5', 'k6']
    assert data['method'] == 'ga+lsq' and data['runs'] == 10 and len(data['per_run']) == 10
    assert data['n_points'] == 9
    assert data['rmse_nm'] <= data['paper_table1']['rmse_nm']
    assert data['paper_table1']['rmse_nm'] == pytest.approx(0.0330, abs=5e-4)


def test_options_reach_the_core(capsys):
    data = _json(capsys, '--method', 'ga', '--runs', '3', '--seed', '5', '--generations', '20',
                 '--include-zero')
    assert data['method'] == 'ga' and data['runs'] == 3 and data['seed'] == 5
    assert data['n_points'] == 10 and data['settings']['generations'] == 20
    assert data['lsq'] is None and data['params'] == data['ga_best']['params']
    capped = _json(capsys, '--runs', '2', '--rate-span', '5')
    assert capped['settings']['rate_span'] == 5.0
    assert capped['params']['k5'] <= 5 / 0.027 + 1e-9
    again = _json(capsys, '--method', 'ga', '--runs', '3', '--seed', '5', '--generations', '20',
                  '--include-zero')
    assert again['params'] == data['params']


def test_ga_json_rmse_recomputable_from_params(capsys):
    """``--method ga --json``: the keys of issue 16, the settings used, an honest RMSE."""
    from ehservo_ros.core.friction import friction_torque_deg
    from ehservo_ros.core.identification import load_friction_csv, prepare_points
    import numpy as np
    data = _json(capsys, '--method', 'ga')
    for key in ('params', 'rmse_nm', 'max_abs_error_nm', 'method', 'runs', 'settings'):
        assert key in data
    assert data['method'] == 'ga' and data['runs'] == 10
    assert data['settings']['population'] == 60 and data['settings']['generations'] == 100
    q, t = prepare_points(*load_friction_csv(TABLE2))
    k = [data['params'][f'k{i}'] for i in range(1, 7)]
    err = friction_torque_deg(q, *k) - t
    assert data['rmse_nm'] == pytest.approx(float(np.sqrt(np.mean(err ** 2))), rel=1e-12)
    assert data['max_abs_error_nm'] == pytest.approx(float(np.abs(err).max()), rel=1e-12)
    assert data['rmse_nm'] <= 0.033


def test_at_prints_model_values(capsys):
    data = _json(capsys, '--runs', '2', '--at', '0.001,1')
    assert [row['speed_deg_s'] for row in data['at']] == [0.001, 1.0]
    # Table 1 at 1 deg/s, seed eq. 14 with tanh
    assert data['at'][1]['table1_nm'] == pytest.approx(24.26 * (1 - 1) + 24.55 + 0.3057,
                                                       abs=1e-3)
    assert main(['identify', '--csv', TABLE2, '--runs', '2', '--at', '0.5']) == 0
    assert 'T_f at 0.5 deg/s' in capsys.readouterr().out


def test_yaml_loads_as_friction_params(tmp_path, capsys):
    out = tmp_path / 'friction.yaml'
    data = _json(capsys, '--out-yaml', str(out), '--runs', '4')
    params = load_ros_parameters(out, 'plant_node')
    fp = from_mapping(FrictionParams, params['friction'])
    assert fp.as_array().tolist() == [data['params'][k] for k in sorted(data['params'])]
    assert out.read_text().startswith('#') and 'RMSE' in out.read_text()


def test_yaml_node_and_dotted_key(tmp_path, capsys):
    out = tmp_path / 'f.yaml'
    _json(capsys, '--out-yaml', str(out), '--runs', '2', '--node', 'smc_node',
          '--key', 'feedforward.friction')
    params = load_ros_parameters(out, 'smc_node')
    fp = from_mapping(FrictionParams, params['feedforward']['friction'])
    assert isinstance(fp, FrictionParams)


def test_plot_written(tmp_path, capsys):
    png = tmp_path / 'fit.png'
    assert main(['identify', '--csv', TABLE2, '--runs', '2', '--plot', str(png)]) == 0
    text = capsys.readouterr().out
    assert 'seed Table 1' in text and 'deg/s' in text
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


@pytest.mark.parametrize('argv, match', [
    (['--csv', '/nonexistent.csv'], 'cannot read'),
    (['--csv', TABLE2, '--runs', '0'], 'runs'),
    (['--csv', TABLE2, '--population', '59'], 'population'),
    (['--csv', TABLE2, '--key', 'a b'], 'key'),
    (['--csv', TABLE2, '--rate-span', '0'], 'rate_span'),
    (['--csv', TABLE2, '--plot', '/nonexistent/dir/fit.png'], 'plot'),
])
def test_bad_input_exit_2_and_nothing_written(tmp_path, capsys, argv, match):
    out = tmp_path / 'f.yaml'
    assert main(['identify', *argv, '--out-yaml', str(out)]) == 2
    assert match in capsys.readouterr().err
    assert not out.exists()


def test_help_says_deg_per_s():
    env = child_env(dict(os.environ, PYTHONPATH=str(ROOT)))
    proc = subprocess.run([sys.executable, '-m', 'ehservo_ros.cli', 'identify', '--help'],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0
    assert 'deg/s' in proc.stdout and '--csv' in proc.stdout
