"""The seed's machine: plant, calibration, SMC bound, PID tuning, and the stack on it."""

import math
from pathlib import Path
import threading
import time

from ehservo_ros.core.controllers import load_controller_config
from ehservo_ros.core.linear import linearize
from ehservo_ros.core.paramspec import ParameterError, to_flat
from ehservo_ros.core.plant_params import load_plant_params, PlantParams
from ehservo_ros.core.seed_machine import (calibrate_seed, linear_smc_bound, SEED_FREQUENCIES,
                                           seed_plant, seed_residuals, SEED_TABLE4)
from ehservo_ros.core.sweep import config_for, sine_sweep
from ehservo_ros.core.tuning import loop_margins, pid_loop, tune_pid
from ehservo_ros.nodes.common import data_qos, ns_from_stamp
import numpy as np
import pytest
from rosutil import ThreadedPeer
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

ROOT = Path(__file__).resolve().parents[1]
PLANT_SEED = ROOT / 'config' / 'plant_seed.yaml'
CONTROLLER_SEED = ROOT / 'config' / 'controller_seed.yaml'


def test_seed_plant_is_eq27_with_the_given_b_and_a_linear_orifice():
    p = seed_plant(1500.0, 5e-4, 1e-4)
    lin = linearize(p.hydraulics)
    assert lin.wh2 == pytest.approx(5852.0, rel=1e-3)
    assert lin.two_xi_wh == pytest.approx(30.0, rel=1e-3)
    assert lin.b == pytest.approx(1500.0, rel=1e-12)
    # the 9 MPa of a 1 deg 16 Hz sine leaves the orifice factor within 0.5 % of 1
    assert math.sqrt(1.0 - 9.3e6 / p.hydraulics.supply_pressure) > 0.995
    assert p.hydraulics.valve_natural_frequency == pytest.approx(1.4 / 5e-4)
    assert (p.integrator.step, p.integrator.substeps) == (1e-4, 1)
    with pytest.raises(ParameterError, match='valve_lag'):
        seed_plant(1500.0, 1.0, 1e-4)


def test_shipped_seed_plant_is_what_the_calibration_writes():
    shipped = load_plant_params(PLANT_SEED)
    head = PLANT_SEED.read_text().splitlines()[3]
    # '# b = 1456.82 rad/(s^3 V), valve lag 2 z/w = 0.000582161 s, period 0.0001 s, ...'
    b = float(head.split('b = ')[1].split()[0])
    lag = float(head.split('2 z/w = ')[1].split()[0])
    period = float(head.split('period ')[1].split()[0])
    rebuilt = seed_plant(b, lag, period)
    for key, value in to_flat(rebuilt).items():
        if isinstance(value, str):
            assert to_flat(shipped)[key] == value, key
        else:
            assert to_flat(shipped)[key] == pytest.approx(value, rel=1e-5), key


def test_shipped_seed_plant_meets_the_pid_target():
    """Seed PID on the seed plant: within 1.5 points and 1 deg of Table 4, passes 13 Hz only."""
    plant = load_plant_params(PLANT_SEED)
    config = load_controller_config(CONTROLLER_SEED)
    rows = sine_sweep([config_for('pid', config)], SEED_FREQUENCIES,
                      plant_params=plant)['pid']
    amp, ph = seed_residuals(rows, 'PID')
    assert np.all(np.abs(amp) <= 1.5), amp
    assert np.all(np.abs(ph) <= 1.0), ph
    assert [r.passes for r in rows] == [True, False, False, False]


def test_calibration_is_reproducible_and_its_residuals_recompute():
    kw = {'periods': [1e-3], 'max_nfev': 4, 'readings': False, 'validate': ()}
    a, b = calibrate_seed(**kw), calibrate_seed(**kw)
    assert a.best.b == b.best.b and a.best.valve_lag == b.best.valve_lag
    assert a.best.amplitude_residuals == b.best.amplitude_residuals
    rows = sine_sweep(['pid'], SEED_FREQUENCIES,
                      plant_params=seed_plant(a.best.b, a.best.valve_lag, 1e-3))['pid']
    amp, ph = seed_residuals(rows, 'PID')
    np.testing.assert_array_equal(amp, a.best.amplitude_residuals)
    np.testing.assert_array_equal(ph, a.best.phase_residuals)
    # residual = ours - seed, signed as the seed's text reads its table
    assert amp[0] == rows[0].amplitude_error_pct - SEED_TABLE4[13.0]['PID'][0]


def test_linear_bound_smc_decay_shrinks_with_frequency():
    """No linear reading with an exact model gives the seed's growing SMC decay."""
    bound = linear_smc_bound()
    amp = np.array(bound.amplitude_error_pct)
    assert np.all(np.diff(amp) > 0.0)  # the decay shrinks as f rises
    seed = np.array([SEED_TABLE4[f]['SMC'][0] for f in SEED_FREQUENCIES])
    assert np.all(np.diff(seed) < 0.0)  # the seed's grows
    assert np.max(np.abs(amp - seed)) > 5.0
    assert bound.cost > 20.0


def test_pid_tuning_is_reproducible_and_meets_its_margins():
    plant = PlantParams()
    tuned = tune_pid(plant, points=9)
    again = tune_pid(plant, points=9)
    assert (tuned.kp, tuned.ki, tuned.kd) == (again.kp, again.ki, again.kd)
    m = loop_margins(plant, tuned.kp, tuned.ki, tuned.kd, 1e-3)
    assert m.stable and m.gain_margin_db >= 6.0 and m.phase_margin_deg >= 45.0
    # the seed's gains on the reference plant are unstable in the linearisation too
    assert not loop_margins(plant, 410.0, 30.0, 18.5, 1e-3).stable
    # the reported bandwidth is a double-ten pass of the same loop, the next 0.1 Hz a fail
    assert tuned.bandwidth_hz >= 0.1
    _, t = pid_loop(plant, tuned.kp, tuned.ki, tuned.kd, 1e-3,
                    [tuned.bandwidth_hz, tuned.bandwidth_hz + 0.1])
    amp, ph = 100.0 * (np.abs(t) - 1.0), np.degrees(np.angle(t))
    assert abs(amp[0]) < 10.0 and abs(ph[0]) < 10.0
    assert not (abs(amp[1]) < 10.0 and abs(ph[1]) < 10.0)


class Watcher(ThreadedPeer):
    """Record every joint state and valve command."""

    def __init__(self):
        super().__init__('test_seed_watcher')
        self.states, self.commands = [], []
        self.node.create_subscription(JointState, '/joint_states', self.states.append,
                                      data_qos(100000, transient_local=True))
        self.node.create_subscription(Float64, '/valve_command', self.commands.append,
                                      data_qos(100000, transient_local=True))
        self.start()


@pytest.mark.timeout(240)
def test_lockstep_on_the_seed_plant_equals_the_offline_loop(tmp_path):
    """The plant node loads config/plant_seed.yaml; the stack equals core.closed_loop."""
    from ehservo_ros.cli.run import Experiment, run_experiment
    from ehservo_ros.core.closed_loop import simulate
    from ehservo_ros.core.signals import make_signal
    signal = {'amplitude': math.radians(1.0), 'frequency': 13.0}
    step, duration = 1e-4, 0.05
    steps = int(round(duration / step))
    exp = Experiment({
        'name': 'seed', 'mode': 'lockstep', 'duration': duration, 'step': step,
        'controller': 'pid', 'profile': 'sine', 'signal': signal, 'record': False,
        'timeout': 120,
        'params': {'plant': str(PLANT_SEED), 'controller': str(CONTROLLER_SEED)},
        'overrides': {'plant_node': {'node.lockstep.wait_subscribers': 2,
                                     'node.lockstep.wait_command_subscribers': 2}}})
    watcher = Watcher()
    try:
        code, summary = run_experiment(exp, tmp_path / 'seed', log=lambda *a: None)
        time.sleep(0.3)
    finally:
        watcher.close()
    assert code == 0, summary
    assert threading.active_count() >= 1
    assert len(watcher.states) == steps + 1
    assert [ns_from_stamp(m.header.stamp) for m in watcher.states[:3]] == [0, 100_000, 200_000]
    config = config_for('pid', load_controller_config(CONTROLLER_SEED))
    offline = simulate(load_plant_params(PLANT_SEED), config, make_signal('sine', signal),
                       duration)
    angle = [m.position[0] for m in watcher.states[:steps]]
    err = max(abs(x - y) for x, y in zip(angle, offline.angle[0]))
    u_err = max(abs(c.data - y) for c, y in zip(watcher.commands[:steps], offline.u[0]))
    assert err <= 1e-9, (err, u_err)
    assert u_err <= 1e-8
    assert max(abs(x) for x in angle) > 0.3 * signal['amplitude']


def test_sweep_takes_the_controller_file_of_the_seed_plant():
    from ehservo_ros.cli.sweep import companion_params
    assert companion_params(str(PLANT_SEED)) == str(CONTROLLER_SEED)
    assert companion_params(str(ROOT / 'config' / 'plant.yaml')) is None
    assert companion_params(None) is None
