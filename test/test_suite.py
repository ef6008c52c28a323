"""``ehservo suite`` (``make run``): experiment list, ROS domains, one experiment end to end."""

import json
import os
import subprocess
import sys

from ehservo_ros.cli import suite
from ehservo_ros.rosenv import child_env
import pytest


def test_suite_lists_the_seed_experiments_for_every_controller():
    files = suite.suite_experiments()
    assert len(files) == len(suite.SUITE) * len(suite.CONTROLLERS) == 15
    names = {f.stem for f in files}
    assert 'ramp_smc_plus' in names and 'sine_16hz_pid' in names
    with pytest.raises(FileNotFoundError, match='missing'):
        suite.suite_experiments(['no_such_controller'])


def test_jobs_get_distinct_domains(monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', '101')
    assert suite._domain_ids(3) == [101, 1, 2]
    monkeypatch.delenv('ROS_DOMAIN_ID')
    ids = suite._domain_ids(2)
    assert len(set(ids)) == 2 and all(1 <= i <= 101 for i in ids)


def test_one_experiment_end_to_end(tmp_path):
    out = tmp_path / 'suite'
    env = child_env({'ROS_DOMAIN_ID': os.environ['ROS_DOMAIN_ID']})
    proc = subprocess.run(
        [sys.executable, '-m', 'ehservo_ros.cli', 'suite', '--out', str(out), '--jobs', '1',
         '--controllers', 'smc_plus', '--experiments', 'sine_15hz'],
        capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert 'Table 4' in proc.stdout and 'sine_15hz_smc_plus' in proc.stdout
    result = json.loads((out / 'suite.json').read_text())
    assert result['failed'] == [] and result['runs'] == {'sine_15hz_smc_plus': 0}
    (analysis,) = result['analyses']
    assert analysis['controller'] == 'smc_plus' and analysis['profile'] == 'sine'
    # the composite controller meets double ten at 15 Hz through the stack, as offline
    assert abs(analysis['amplitude_error_pct']) < 10 and abs(analysis['phase_error_deg']) < 10
    assert (out / 'report' / 'report.md').is_file()


def test_seed_machine_listed_first_and_end_to_end(tmp_path):
    files = suite.seed_experiments()
    assert len(files) == len(suite.SUITE) * len(suite.SEED_CONTROLLERS) == 10
    assert all(f.parent.name == 'seed' for f in files)
    # a controller the seed's machine does not run is skipped there, not an error
    assert suite.seed_experiments(['smc_plus']) == []
    out = tmp_path / 'suite'
    env = child_env({'ROS_DOMAIN_ID': os.environ['ROS_DOMAIN_ID']})
    proc = subprocess.run(
        [sys.executable, '-m', 'ehservo_ros.cli', 'suite', '--out', str(out), '--jobs', '1',
         '--machines', 'seed', '--controllers', 'pid', '--experiments', 'sine_13hz'],
        capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "The seed's machine" in proc.stdout and 'beside the seed' in proc.stdout
    result = json.loads((out / 'suite.json').read_text())
    assert result['machines'] == {'seed': ['seed_sine_13hz_pid'], 'reference': []}
    assert result['invalid'] == {}
    (analysis,) = result['analyses']
    assert analysis['controller'] == 'pid' and analysis['frequency_hz'] == 13.0
    # the seed's PID on the seed's machine, through the stack: the seed's 13 Hz cell
    # (+7.1 %, -5.381 deg) within 1.5 points and 1 deg, double ten met
    assert abs(analysis['amplitude_error_pct'] - 7.1) <= 1.5
    assert abs(analysis['phase_error_deg'] + 5.381) <= 1.0
    assert analysis['passes'] is True
