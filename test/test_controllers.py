"""Controller configuration, factory, saturation and the friction feed-forward conversion."""

import math
from pathlib import Path

from ehservo_ros.core.controllers import (ControllerConfig, CONTROLLERS, limit_bandwidth,
                                          load_controller_config, make_controller, ModelTerms,
                                          PidController, scale_bandwidth,
                                          SlidingModeController)
from ehservo_ros.core.friction import friction_torque
from ehservo_ros.core.paramspec import flat_specs, from_mapping, ParameterError, to_flat
from ehservo_ros.core.plant import Measurement
from ehservo_ros.core.plant_model import plant_rhs
from ehservo_ros.core.plant_params import PlantParams
from ehservo_ros.core.reference import Reference
import numpy as np
import pytest

CONFIG = Path(__file__).resolve().parents[1] / 'config'
PLANT = PlantParams()


def test_shipped_controller_yaml_equals_dataclass_defaults():
    loaded = load_controller_config(CONFIG / 'controller.yaml')
    assert to_flat(loaded) == to_flat(ControllerConfig())


def test_every_kind_has_a_group_and_every_parameter_a_spec():
    names = [name for name, _, _ in flat_specs(ControllerConfig)]
    for kind in CONTROLLERS:
        assert any(n.startswith(kind + '.') for n in names)
    assert 'kind' in names and 'friction_ff.speed_source' in names
    assert len(names) == len(to_flat(ControllerConfig()))


@pytest.mark.parametrize('mapping, words', [
    ({'kind': 'lqr'}, ['kind', 'lqr', 'one of']),
    ({'smc_plus.alpha': -1.0}, ['smc_plus.alpha', '-1.0', '0 < value']),
    ({'smc_paper.switching': 'tanh'}, ['smc_paper.switching', 'tanh', "'sign'"]),
    ({'pid.kp': 'big'}, ['pid.kp', 'big', 'number']),
    ({'smc_plus.c3': 1.0}, ['smc_plus.c3', 'unknown']),
])
def test_bad_controller_parameters_are_refused_clearly(mapping, words):
    with pytest.raises(ParameterError) as info:
        from_mapping(ControllerConfig, mapping)
    for word in words:
        assert word in str(info.value)


def test_bad_file_names_the_file(tmp_path):
    path = tmp_path / 'c.yaml'
    path.write_text('controller_node:\n  ros__parameters:\n    pid:\n      ki: -3.0\n')
    with pytest.raises(ParameterError, match=r'c\.yaml.*pid\.ki.*-3\.0'):
        load_controller_config(path)


def test_factory_builds_each_kind_and_the_kinds_differ():
    kinds = {}
    for kind in CONTROLLERS:
        c = make_controller(kind, PLANT, dt=1e-3)
        kinds[kind] = c
    assert isinstance(kinds['pid'], PidController)
    assert isinstance(kinds['pid_ff'], PidController)
    assert isinstance(kinds['smc_paper'], SlidingModeController)
    paper, plus = kinds['smc_paper'].params, kinds['smc_plus'].params
    assert (paper.orifice_compensation, plus.orifice_compensation) == (False, True)
    assert (paper.switching_state, plus.switching_state) == ('angle', 'error')
    assert kinds['smc_paper'].lead == 0.0
    assert kinds['smc_plus'].lead == pytest.approx(2 * 0.7 / 1250.0)
    with pytest.raises(ParameterError, match='dt'):
        make_controller('pid', PLANT, dt=0.0)


@pytest.mark.parametrize('kind', CONTROLLERS)
@pytest.mark.parametrize('err', [0.5, -0.5])
def test_command_saturates_at_the_limit(kind, err):
    c = make_controller(kind, PLANT, dt=1e-3)
    meas = Measurement(angle=0.0, speed=0.0, torque=0.0)
    # a position error and a jerk demand far beyond what 10 V can give (pid_tuned has no
    # model feed-forward and kp = 10 V/rad: 0.5 rad asks 5 V of it, so ask it 5 rad)
    if kind == 'pid_tuned':
        err = 10.0 * err
    u = c.update(0.0, meas, Reference(err, 0.0, 0.0, 1e6 * err))
    assert abs(u) == pytest.approx(PLANT.hydraulics.command_limit)
    assert math.copysign(1.0, u) == math.copysign(1.0, err)
    batch = make_controller(kind, PLANT, dt=1e-3, batch=3)
    ub = batch.update(0.0, Measurement(np.zeros(3), np.zeros(3), np.zeros(3)),
                      Reference(np.array([err, 0.0, -err]), np.zeros(3), np.zeros(3),
                                1e6 * np.array([err, 0.0, -err])))
    assert ub.shape == (3,) and np.all(np.abs(ub) <= PLANT.hydraulics.command_limit)
    assert ub[0] == pytest.approx(u)


@pytest.mark.parametrize('speed', [1.745e-5, 0.01, -0.3, 2.0])
def test_friction_feedforward_holds_the_model_in_steady_motion(speed):
    """Linear + friction feed-forward with orifice compensation is the plant's inverse."""
    m = ModelTerms(PLANT)
    hyd = PLANT.hydraulics
    q_lin, p_lin = m.linear_flow(speed, 0.0, 0.0)
    q_f, p_f = m.friction_flow(speed, speed, 1e-3)
    tf = friction_torque(speed, PLANT.friction)
    # the pressure that carries T_f and the leakage flow it costs
    assert p_f == pytest.approx(tf / hyd.displacement, rel=1e-12)
    assert q_f == pytest.approx(hyd.leakage * tf / hyd.displacement, rel=1e-12)
    q, p = q_lin + q_f, p_lin + p_f
    u = q / (m.kq * m.orifice_factor(p, q))
    xv = u * hyd.amplifier_gain / hyd.rated_current
    dx = plant_rhs(0.0, np.array([0.0, speed, p, xv, 0.0]), u, PLANT)
    # steady: no acceleration, no pressure change, spool at rest
    assert abs(dx[1]) < 1e-9 * max(1.0, abs(speed))
    assert abs(dx[2]) < 1e-6 * abs(p) + 1e-3
    assert abs(dx[4]) < 1e-6


def test_friction_rate_term_is_the_volume_of_the_pressure_change():
    m = ModelTerms(PLANT)
    hyd = PLANT.hydraulics
    w0, w1, dt = 0.01, 0.012, 1e-3
    q_on, _ = m.friction_flow(w0, w1, dt, rate_term=True)
    q_off, _ = m.friction_flow(w0, w1, dt, rate_term=False)
    dtf = friction_torque(w1, PLANT.friction) - friction_torque(w0, PLANT.friction)
    expected = hyd.oil_volume / (4 * hyd.bulk_modulus) * dtf / hyd.displacement / dt
    assert q_on - q_off == pytest.approx(expected, rel=1e-12)


def test_acceleration_estimate_is_the_torque_balance():
    m = ModelTerms(PLANT)
    hyd = PLANT.hydraulics
    x = np.array([0.1, 0.3, 4.0e6, 0.2, 0.0])
    meas = Measurement(angle=x[0], speed=x[1], torque=hyd.displacement * x[2])
    true = plant_rhs(0.0, x, 0.0, PLANT)[1]
    assert m.acceleration(meas) == pytest.approx(true, rel=1e-12)
    no_fric = m.acceleration(meas, friction_model=False)
    assert no_fric - true == pytest.approx(friction_torque(0.3, PLANT.friction) / hyd.inertia)


@pytest.mark.parametrize('kind', ['smc_plus', 'smc_paper'])
def test_scale_bandwidth_moves_the_sliding_surface_roots_and_the_reaching_rate(kind):
    config = ControllerConfig(kind=kind)
    slow = scale_bandwidth(config, 0.5)
    g, h = config.group(), slow.group()
    # s = e'' + c2 e' + c1 e: its roots at half their configured values, k1 halved
    np.testing.assert_allclose(np.sort(np.roots([1.0, h.c2, h.c1])),
                               0.5 * np.sort(np.roots([1.0, g.c2, g.c1])), rtol=1e-12)
    assert h.k1 == 0.5 * g.k1
    # nothing else changes: the feed-forward, k2, the boundary layer, the other groups
    changed = {k for k, v in to_flat(slow).items() if to_flat(config)[k] != v}
    assert changed == {f'{kind}.c1', f'{kind}.c2', f'{kind}.k1'}
    assert scale_bandwidth(config, 1.0) == config


def test_scale_bandwidth_leaves_the_pid_kinds_and_refuses_a_bad_factor():
    for kind in ('pid', 'pid_ff', 'pid_tuned'):
        config = ControllerConfig(kind=kind)
        assert scale_bandwidth(config, 0.5) == config
    for bad in (0.0, -0.5, 1.5, float('nan')):
        with pytest.raises(ParameterError, match='allowed'):
            scale_bandwidth(ControllerConfig(), bad)


def test_limit_bandwidth_slows_only_a_surface_faster_than_the_limit():
    plus = ControllerConfig(kind='smc_plus')
    slow = limit_bandwidth(plus, 100.0).smc_plus
    # (p + 200)^2 -> (p + 100)^2, k1 300 -> 150
    assert (slow.c1, slow.c2, slow.k1) == (10000.0, 200.0, 150.0)
    assert limit_bandwidth(plus, 0.0) == plus and limit_bandwidth(plus, 500.0) == plus
    # the paper's surface (roots 1.4 and 58.6 1/s) is slower than 100 rad/s already
    paper = ControllerConfig(kind='smc_paper')
    assert limit_bandwidth(paper, 100.0) == paper
    fastest = max(abs(np.roots([1.0, paper.smc_paper.c2, paper.smc_paper.c1])))
    slowed = limit_bandwidth(paper, 30.0).smc_paper
    assert max(abs(np.roots([1.0, slowed.c2, slowed.c1]))) == pytest.approx(30.0)
    assert slowed.k1 == pytest.approx(paper.smc_paper.k1 * 30.0 / fastest)
