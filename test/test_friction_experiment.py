"""The friction experiment: plateau extraction, rejection, truth comparison, the whole path."""

import json
import math
from pathlib import Path

from ehservo_ros.cli import main
from ehservo_ros.core.friction import friction_torque, FrictionParams
from ehservo_ros.core.friction_experiment import (compare_to_truth, detect_plateaus,
                                                  extract_points, ExtractionSettings,
                                                  feedforward_comparison,
                                                  run_offline_experiment, stair_windows)
from ehservo_ros.core.identification import identify
from ehservo_ros.core.paramspec import ParameterError
from ehservo_ros.core.signals import DEG, make_signal, SpeedStairs
import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
DT = 1e-3


def _stairs_series(speeds, torques, *, dwell=1.0, transition=0.2, noise=0.0, seed=0):
    """Speed from a SpeedStairs; torque steps to its level with a 50 ms lag after each edge."""
    sig = SpeedStairs(speeds=tuple(speeds), dwell=dwell, transition=transition)
    t = np.arange(0.0, len(speeds) * (dwell + transition) + 2 * transition, DT)
    w = sig.evaluate(t).rd
    tq = np.zeros_like(t)
    for (t0, t1, _), level in zip(stair_windows(sig), torques):
        m = (t >= t0 - transition) & (t < t1)
        tq[m] = level * (1.0 - np.exp(-(t[m] - t0 + transition) / 0.05))
    rng = np.random.default_rng(seed)
    return sig, t, w, tq + noise * rng.standard_normal(t.size)


def test_known_plateaus_from_schedule_and_detected():
    speeds = [0.001, 0.005, 0.02, -0.01]
    torques = [24.1, 24.5, 24.9, -24.3]
    sig, t, w, tq = _stairs_series(speeds, torques, noise=0.5)
    for windows in (stair_windows(sig), None):
        res = extract_points(t, w, tq, windows)
        assert len(res.points) == 4 and len(res.steady) == 4, [p.reason for p in res.points]
        for p, v, level in zip(res.points, speeds, torques):
            assert p.speed == pytest.approx(v, rel=1e-9)
            # 0.5 N*m white noise over >= 400 samples: standard error <= 0.025 N*m
            assert p.torque == pytest.approx(level, abs=0.1)
            assert p.torque_std == pytest.approx(0.5, rel=0.15)
            assert p.steady and p.reason == ''
    sched = extract_points(t, w, tq, stair_windows(sig)).points
    assert [p.scheduled_speed for p in sched] == speeds
    q, tqs = extract_points(t, w, tq, stair_windows(sig)).arrays()
    assert np.allclose(q, np.array(speeds) / DEG)


def test_detection_finds_each_plateau_once():
    speeds = [0.0005, 0.003, 0.017, -0.0005, -0.017]
    sig, t, w, _ = _stairs_series(speeds, [1.0] * 5)
    found = detect_plateaus(t, w)
    assert len(found) == 5
    for (t0, t1, _), (s0, s1, _) in zip(found, stair_windows(sig)):
        assert s0 - 0.05 <= t0 and t1 <= s1 + 0.05 and t1 - t0 > 0.8


def test_unsteady_windows_are_rejected_with_a_reason():
    t = np.arange(0.0, 1.0, DT)
    win = [(0.0, 1.0, math.nan)]
    cases = {
        'stick-slip': (0.01 * (1 + np.sign(np.sin(2 * np.pi * 10 * t))), np.full_like(t, 24.0),
                       'max_speed_cv'),
        'accelerating': (0.01 * (1 + 0.1 * t), np.full_like(t, 24.0), 'max_speed_drift'),
        'torque settling': (np.full_like(t, 0.01), 24.0 + 0.5 * t, 'max_torque_drift'),
        'at rest': (np.zeros_like(t), np.full_like(t, 20.0), 'min_speed'),
    }
    for name, (w, tq, word) in cases.items():
        p = extract_points(t, w, tq, win).points[0]
        assert not p.steady and word in p.reason, (name, p.reason)
    p = extract_points(t, np.full_like(t, 0.01), np.full_like(t, 24.0),
                       [(0.0, 1.0, 0.02)]).points[0]
    assert not p.steady and 'max_speed_error' in p.reason
    short = extract_points(t, np.full_like(t, 0.01), np.full_like(t, 24.0),
                           [(0.9, 0.95, math.nan)]).points[0]
    assert not short.steady and 'min_samples' in short.reason
    # white noise alone does not trip the torque-drift test
    rng = np.random.default_rng(1)
    noisy = extract_points(t, np.full_like(t, 0.01), 24.0 + rng.standard_normal(t.size),
                           win).points[0]
    assert noisy.steady


def test_viscous_subtraction_and_bad_input():
    t = np.arange(0.0, 1.0, DT)
    w = np.full_like(t, 0.5)
    p = extract_points(t, w, np.full_like(t, 25.0), [(0, 1, math.nan)], viscous_damping=2.0)
    assert p.points[0].torque == pytest.approx(24.0)
    with pytest.raises(ParameterError, match="'t', 'speed', 'torque'"):
        extract_points(t, w[:-1], w, [(0, 1, math.nan)])
    with pytest.raises(ParameterError, match='increasing'):
        extract_points(t[::-1], w, w, [(0, 1, math.nan)])
    with pytest.raises(ParameterError, match='viscous_damping'):
        extract_points(t, w, w, [(0, 1, math.nan)], viscous_damping=-1.0)
    with pytest.raises(ParameterError, match='settle_fraction'):
        extract_points(t, w, w, [(0, 1, math.nan)],
                       settings=ExtractionSettings(settle_fraction=1.0))
    with pytest.raises(ParameterError, match='window'):
        detect_plateaus(t, w, window=0.0)


def test_truth_comparison():
    fp = FrictionParams()
    same = compare_to_truth(fp, fp, viscous_damping=1.0)
    assert same.rmse_tf == 0.0 and same.max_tf == 0.0
    # against T_f + B omega the error is B omega, largest at 1 deg/s
    assert same.max_tf_b == pytest.approx(1.0 * DEG, rel=1e-9)
    assert same.truth_slow_tf == pytest.approx(float(friction_torque(0.001 * DEG)))
    with pytest.raises(ParameterError, match='q_min'):
        compare_to_truth(fp, q_min=0.0)


def test_offline_experiment_identifies_t_f_plus_b_omega():
    """Run stairs through the closed loop, extract, identify: close to the truth."""
    speeds = (0.03, 0.06, 0.11, 0.2, 0.4, 0.7, 1.0)
    ext = run_offline_experiment(speeds, dwell=0.8)
    assert len(ext.steady) == 14, [p.reason for p in ext.rejected]
    fp = FrictionParams()
    for p in ext.steady:
        # at steady speed the hydraulic torque is T_f + B omega (seed eq. 3, 9)
        assert p.torque == pytest.approx(float(friction_torque(p.speed, fp)) + p.speed,
                                         abs=2e-3)
    q, tq = ext.arrays()
    res = identify(q, tq, method='ga+lsq', runs=4, seed=0)
    cmp = compare_to_truth(res.params, fp, 1.0, q_min=0.03, q_max=1.0)
    assert cmp.rmse_tf_b < 2e-3 and cmp.max_tf_b < 5e-3
    # the model carries B omega: vs T_f alone the error grows to about B * 1 deg/s
    assert cmp.max_tf > 0.5 * DEG
    # k3 is not seen above 0.03 deg/s (tanh(k3 q) saturated): nothing pins 0.001 deg/s
    assert abs(cmp.model_slow - cmp.truth_slow_tf) > 0.5


def test_feedforward_comparison_rows():
    rows = feedforward_comparison(FrictionParams(), controllers=('smc_plus',),
                                  ramp_duration=2.0, ramp_skip=0.5)
    by = {r['friction_model']: r for r in rows}
    assert set(by) == {'identified', 'true', 'none'}
    # identified == true model here: same runs, same numbers
    for key in ('ramp_rmse_deg', 'sine_amplitude_error_pct', 'sine_phase_error_deg'):
        assert by['identified'][key] == pytest.approx(by['true'][key], rel=1e-9, abs=1e-12)
    assert not by['true']['creep'] and by['true']['min_speed_ratio'] > 0.9
    assert by['none']['ramp_rmse_deg'] > 10 * by['true']['ramp_rmse_deg']
    with pytest.raises(ParameterError, match='identified'):
        feedforward_comparison({'k1': 1.0})


def test_cli_simulate_json_and_yaml(tmp_path, capsys):
    out = tmp_path / 'friction.yaml'
    # the ten default speeds (Table 2's range), both ways
    assert main(['identify', '--simulate', '--dwell', '0.8', '--runs', '3', '--json',
                 '--out-yaml', str(out)]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data['n_points'] == 20 and len(data['points']) == 20
    assert data['viscous_subtracted'] is False
    assert data['truth']['rmse_tf_b'] < 2e-3
    from ehservo_ros.core.plant_params import load_plant_params
    model = load_plant_params(out, 'plant_node')
    assert model.friction.k1 == pytest.approx(data['params']['k1'])
    assert model.hydraulics == load_plant_params().hydraulics
    assert main(['identify', '--simulate', '--dwell', '0.8', '--runs', '3', '--json',
                 '--subtract-viscous', '--extract', 'settle_fraction=0.25']) == 0
    sub = json.loads(capsys.readouterr().out)
    assert sub['viscous_subtracted'] is True
    assert all(abs(p['n'] - 600) <= 1 for p in sub['points'])  # 0.75 of 0.8 s at 1 kHz
    assert sub['truth']['rmse_tf'] < 2e-3 and sub['truth']['rmse_tf_b'] > 5e-3


def test_cli_bags_errors(tmp_path, capsys):
    assert main(['identify', '--bags', str(tmp_path / 'nope')]) == 2
    assert 'no such folder' in capsys.readouterr().err
    assert main(['identify', '--bags', str(tmp_path)]) == 2
    assert 'holds no bag' in capsys.readouterr().err
    assert main(['identify', '--simulate', '--dwell', '-1']) == 2
    assert "'dwell'" in capsys.readouterr().err
    assert main(['identify', '--simulate', '--extract', 'max_speed_cv=-1']) == 2
    assert "'extract.max_speed_cv' = -1" in capsys.readouterr().err
    assert main(['identify', '--simulate', '--extract', 'max_speedcv=1']) == 2
    assert 'max_speedcv' in capsys.readouterr().err


@pytest.mark.parametrize('name', ['friction_table2', 'friction_lowspeed', 'friction_quick'])
def test_experiment_configs_load(name):
    path = ROOT / 'config' / 'experiments' / f'{name}.yaml'
    exp = yaml.safe_load(path.read_text())['experiment']
    assert exp['profile'] == 'speed_stairs' and exp['record'] is True
    sig = make_signal(exp['profile'], exp['signal'])
    speeds = np.array(sig.speeds)
    assert np.all(speeds != 0) and set(np.sign(speeds)) == {-1.0, 1.0}
    # every stair, and the return to rest, inside the run
    assert stair_windows(sig)[-1][1] + sig.transition <= exp['duration']
    if name == 'friction_table2':
        q = np.abs(speeds) / DEG
        assert len(speeds) == 20 and q.min() == pytest.approx(0.03) and q.max() == 1.0
    from ehservo_ros.cli.run import load_experiment
    assert load_experiment(path).name == name


def _write_state_bag(path, t, speed, torque):
    """Write /joint_states as the recorder does (header stamp = plant time)."""
    from ehservo_ros import bag
    from builtin_interfaces.msg import Time
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    with bag.BagWriter(path) as writer:
        writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        msg = JointState()
        msg.name = ['axis']
        for tk, wk, tqk in zip(t, speed, torque):
            ns = int(round(tk * 1e9))
            msg.header.stamp = Time(sec=ns // 10 ** 9, nanosec=ns % 10 ** 9)
            msg.position = [0.0]
            msg.velocity = [float(wk)]
            msg.effort = [float(tqk)]
            writer.write('/joint_states', serialize_message(msg), log_time_ns=ns)


def test_cli_bags_end_to_end(tmp_path, capsys):
    """One stair sequence through the offline loop, written as a bag, read back and fitted."""
    from ehservo_ros.core.closed_loop import simulate
    from ehservo_ros.core.plant_params import PlantParams
    speeds = [v * DEG for v in (0.03, 0.06, 0.11, 0.2, 0.4, 0.7, 1.0)]
    speeds = speeds + [-v for v in speeds]
    sig = SpeedStairs(speeds=tuple(speeds), dwell=0.8, transition=0.2)
    res = simulate(PlantParams(), 'smc_plus', sig, len(speeds) * 1.0 + 0.4)
    _write_state_bag(tmp_path / 'run' / 'bag', res.t, res.speed[0], res.torque[0])
    assert main(['identify', '--bags', str(tmp_path), '--runs', '4', '--json']) == 0
    data = json.loads(capsys.readouterr().out)
    assert 'windows: detect' in data['source']
    steady = [p for p in data['points'] if p['steady']]
    assert len(steady) == 14, [p['reason'] for p in data['points']]
    assert sorted(round(p['speed'] / DEG, 3) for p in steady) == \
        sorted(round(v / DEG, 3) for v in speeds)
    assert data['truth']['rmse_tf_b'] < 2e-3
    assert main(['identify', '--bags', str(tmp_path), '--windows', 'schedule']) == 2
    assert 'no speed_stairs schedule' in capsys.readouterr().err
    # the run's summary.json (as `ehservo run` writes it) gives the schedule
    (tmp_path / 'run' / 'summary.json').write_text(json.dumps(
        {'profile': 'speed_stairs', 'signal': {'speeds': speeds, 'dwell': 0.8,
                                               'transition': 0.2}}))
    assert main(['identify', '--bags', str(tmp_path), '--runs', '4', '--json']) == 0
    sched = json.loads(capsys.readouterr().out)
    assert 'windows: schedule' in sched['source']
    assert [p['scheduled_speed'] for p in sched['points']] == speeds
    assert all(p['steady'] and abs(p['n'] - 400) <= 1 for p in sched['points'])
    for a, b in zip(sorted(sched['points'], key=lambda p: p['speed']),
                    sorted(steady, key=lambda p: p['speed'])):
        assert a['torque'] == pytest.approx(b['torque'], abs=1e-4)


@pytest.mark.timeout(180)
def test_stack_friction_quick_to_points(tmp_path):
    """`ehservo run friction_quick.yaml` records a bag; `identify --bags` finds T_f + B omega."""
    import subprocess
    import sys
    from ehservo_ros.rosenv import child_env
    out = tmp_path / 'run'
    proc = subprocess.run(
        [sys.executable, '-m', 'ehservo_ros.cli', 'run',
         str(ROOT / 'config' / 'experiments' / 'friction_quick.yaml'), '--out', str(out)],
        env=child_env({'PYTHONPATH': str(ROOT)}), capture_output=True, text=True,
        timeout=170, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    from ehservo_ros.cli.friction_points import points_from_bags
    ext, bags = points_from_bags(out)
    assert len(bags) == 1
    steady = ext.steady
    assert len(steady) == 6, [p.reason for p in ext.points]
    fp = FrictionParams()
    for p, v in zip(steady, (0.03, 0.2, 1.0, -0.03, -0.2, -1.0)):
        assert p.speed_deg_s == pytest.approx(v, rel=1e-3)
        # at steady speed the recorded effort is T_f + B omega (seed eq. 3, 9)
        assert p.torque == pytest.approx(float(friction_torque(p.speed, fp)) + p.speed,
                                         abs=2e-3)
