"""Plant simulator: steady states, friction, batch == scalar, sensor model (issue 2)."""

import csv
import math
from pathlib import Path

from ehservo_ros.core.friction import friction_torque
from ehservo_ros.core.paramspec import ParameterError, update
from ehservo_ros.core.plant import PlantSimulator, valve_transition
from ehservo_ros.core.plant_model import plant_jacobian, plant_rhs, relief_flow
from ehservo_ros.core.plant_params import PlantParams
import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import brentq

TABLE2 = Path('/work/shared/data/friction_table2.csv')


def steady_speed(params, u):
    """Solve the algebraic balance: flow = D_m omega + C_tm p_L; D_m p_L = B omega + T_f."""
    hyd = params.hydraulics
    xv = min(max(hyd.amplifier_gain * u / hyd.rated_current, -1.0), 1.0)

    def flow_excess(omega):
        p = (hyd.viscous_damping * omega + friction_torque(omega, params.friction)) \
            / hyd.displacement
        arg = max(hyd.supply_pressure - math.copysign(1.0, xv) * p, 0.0)
        q = hyd.rated_flow * xv * math.sqrt(arg / hyd.rated_pressure_drop)
        return q - hyd.displacement * omega - hyd.leakage * p

    no_load = hyd.rated_flow * xv * math.sqrt(hyd.supply_pressure / hyd.rated_pressure_drop) \
        / hyd.displacement
    lo, hi = sorted([math.copysign(1e-3, xv), no_load])
    return brentq(flow_excess, lo, hi, xtol=1e-15, rtol=1e-14)


@pytest.mark.parametrize('u', [1.0, -2.5, 6.0])
def test_constant_opening_settles_where_flow_balances_leakage_and_friction(u):
    params = PlantParams()
    sim = PlantSimulator(params)
    for _ in range(2000):
        sim.step(u)
    expected = steady_speed(params, u)
    assert abs(expected) > 0.1
    assert sim.x[1] == pytest.approx(expected, rel=1e-6)
    hyd = params.hydraulics
    assert sim.x[3] == pytest.approx(hyd.amplifier_gain * u / hyd.rated_current, rel=1e-9)


def test_zero_command_no_load_no_drift():
    sim = PlantSimulator(PlantParams())
    for _ in range(500):
        sim.step(0.0)
    assert np.all(sim.x == 0.0)
    # a shaft set spinning stops and then stays put
    sim.reset([0.0, 0.05, 0.0, 0.0, 0.0])
    for _ in range(1000):
        sim.step(0.0)
    before = sim.x[0]
    for _ in range(1000):
        sim.step(0.0)
    assert before > 0.0
    assert abs(sim.x[0] - before) < 1e-9
    assert abs(sim.x[1]) < 1e-8


def test_friction_matches_table1_at_table2_speeds():
    with TABLE2.open() as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith('#')))
    speeds = np.array([float(r['velocity_deg_s']) for r in rows])
    torques = np.array([float(r['torque_nm']) for r in rows])
    moving = speeds > 0
    sim = PlantSimulator(PlantParams())
    model = []
    for qd in speeds[moving]:
        sim.reset([0.0, math.radians(qd), 0.0, 0.0, 0.0])
        model.append(sim.friction_torque())
    err = np.array(model) - torques[moving]
    assert math.sqrt(np.mean(err ** 2)) == pytest.approx(0.033, abs=0.0015)
    assert np.abs(err).max() == pytest.approx(0.063, abs=0.0015)


def test_valve_transition_is_the_matrix_exponential():
    for z in (0.3, 0.7, 1.0, 1.0 + 1e-9, 2.5):
        w = 1250.0
        a = np.array([[0.0, 1.0], [-w * w, -2.0 * z * w]])
        for tau in (1e-7, 1e-4, 1e-3):
            want = expm(a * tau)
            got = np.array(valve_transition(tau, w, z)).reshape(2, 2)
            assert np.allclose(got, want, rtol=1e-9, atol=1e-12 * np.abs(want).max())


def _batch_case():
    base = PlantParams()
    plist = [update(base, {'hydraulics.inertia': 2.9955 * (1 + 0.1 * i),
                           'load.constant': (-10.0 if i % 3 == 0 else 0.0),
                           'load.sine_amplitude': 5.0 * (i % 2),
                           'load.sine_frequency': 3.0}) for i in range(7)]
    amps = [0.0, 0.6, 0.02, 1.5, 0.3, 0.001, 4.0]

    def command(k, i):
        return amps[i] * math.sin(2 * math.pi * (5.0 + 2 * i) * k * 1e-3)
    return plist, command


def test_batch_equals_scalar_runs():
    plist, command = _batch_case()
    batch = PlantSimulator.from_params_list(plist)
    scalars = [PlantSimulator(p) for p in plist]
    for k in range(400):
        batch.step(np.array([command(k, i) for i in range(len(plist))]))
        for i, s in enumerate(scalars):
            s.step(command(k, i))
    want = np.array([s.x for s in scalars]).T
    scale = np.abs(want).max(axis=1, keepdims=True) + 1e-300
    assert np.all(np.abs(batch.x - want) <= 1e-12 * scale)
    assert batch.t == pytest.approx(scalars[0].t)


def test_batch_of_one_params_and_extra_load():
    params = PlantParams()
    batch = PlantSimulator(params, batch=3)
    one = PlantSimulator(params)
    batch.extra_load = np.array([0.0, 30.0, -5.0])
    one.extra_load = 30.0
    for k in range(200):
        u = 0.5 * math.sin(2 * math.pi * 10 * k * 1e-3)
        batch.step(u)
        one.step(u)
    assert np.allclose(batch.x[:, 1], one.x, rtol=1e-12, atol=1e-18)
    assert batch.x[1, 0] != batch.x[1, 1]


def test_relief_flow_opens_at_the_cracking_pressure_both_ways():
    hyd = PlantParams().hydraulics
    pc, kr = hyd.relief_pressure, hyd.relief_flow_gain
    assert pc > hyd.supply_pressure
    p = np.array([-pc - 1e6, -pc, -hyd.supply_pressure, 0.0, pc, pc + 2e6])
    assert relief_flow(p, hyd).tolist() == pytest.approx([-kr * 1e6, 0, 0, 0, 0, kr * 2e6])
    off = update(PlantParams(), {'hydraulics.relief_ratio': 0.0}).hydraulics
    assert relief_flow(30e6, off) == 0.0


def test_relief_below_supply_is_refused_naming_both():
    with pytest.raises(ParameterError, match='relief_ratio.*0.95.*supply pressure'):
        update(PlantParams(), {'hydraulics.relief_ratio': 0.95})
    # the setting follows the supply pressure of the plant file
    high = update(PlantParams(), {'hydraulics.supply_pressure': 28e6}).hydraulics
    assert high.relief_pressure == pytest.approx(1.1 * 28e6)


def test_jacobian_includes_the_open_relief():
    params = PlantParams()
    x = np.array([0.1, 3.0, 1.15 * params.hydraulics.supply_pressure, 0.4, 2.0])
    jac = plant_jacobian(0.0, x, 1.0, params)
    h = 1.0
    num = (plant_rhs(0.0, x + [0, 0, h, 0, 0], 1.0, params)
           - plant_rhs(0.0, x - [0, 0, h, 0, 0], 1.0, params)) / (2 * h)
    assert jac[2, 2] == pytest.approx(num[2], rel=1e-6)
    cp = 4 * params.hydraulics.bulk_modulus / params.hydraulics.oil_volume
    assert jac[2, 2] < -cp * params.hydraulics.relief_flow_gain


def test_relief_limits_a_reversal_at_full_speed_and_batch_equals_scalar():
    """+-10 V reversals: the shaft pumps against the reversing spool, the relief opens."""
    on, off = PlantParams(), update(PlantParams(), {'hydraulics.relief_ratio': 0.0})
    ps, pc = on.hydraulics.supply_pressure, on.hydraulics.relief_pressure
    batch = PlantSimulator.from_params_list([on, off])
    one = PlantSimulator(on)
    peak = np.zeros(2)
    for k in range(260):
        u = 10.0 if k < 130 else -10.0
        batch.step(u)
        one.step(u)
        peak = np.maximum(peak, np.abs(batch.x[2]))
    assert pc < peak[0] < 1.25 * ps        # cracked, then held near the setting
    assert peak[1] > 2.0 * ps              # without relief valves the pressure runs away
    assert np.all(np.abs(batch.x[:, 0] - one.x) <= 1e-12 * (np.abs(one.x) + 1e-300))


def test_batch_refuses_mixed_integrators():
    plist = [PlantParams(), update(PlantParams(), {'integrator.substeps': 7})]
    with pytest.raises(ParameterError, match='integrator'):
        PlantSimulator.from_params_list(plist)


def test_sensor_quantisation_step():
    sim = PlantSimulator(PlantParams())
    q = 2 * math.pi / 2 ** 24
    for theta in (1e-9, 0.3 * q, 0.7 * q, 12345.4 * q, -0.6 * q, 1.0):
        sim.reset([theta, 0.0, 0.0, 0.0, 0.0])
        angle = sim.measure().angle
        assert abs(angle - theta) <= q / 2 + 1e-18
        assert abs(angle / q - round(angle / q)) < 1e-6
    sim.reset([0.6 * q, 0.0, 0.0, 0.0, 0.0])
    assert sim.measure().angle == pytest.approx(q)
    raw = PlantSimulator(update(PlantParams(), {'sensors.angle_counts_per_rev': 0}))
    raw.reset([0.6 * q, 0.0, 0.0, 0.0, 0.0])
    assert raw.measure().angle == 0.6 * q


def _noisy_run(seed, steps=400):
    params = update(PlantParams(), {'sensors.angle_noise_std': 1e-4,
                                    'sensors.speed_noise_std': 1e-2,
                                    'sensors.torque_noise_std': 2.0, 'sensors.seed': seed})
    sim = PlantSimulator(params)
    out = []
    for _ in range(steps):
        sim.step(0.0)
        m = sim.measure()
        out.append((m.angle, m.speed, m.torque))
    return np.array(out)


def test_sensor_noise_seeded_and_reproducible():
    a, b, c = _noisy_run(3), _noisy_run(3), _noisy_run(4)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)
    # shaft at rest: readings are pure noise of the configured size, channels independent
    std = a.std(axis=0)
    assert std == pytest.approx([1e-4, 1e-2, 2.0], rel=0.15)
    assert abs(np.corrcoef(a[:, 1], a[:, 2])[0, 1]) < 0.2


def test_sensor_delay_in_steps():
    d = 7
    params = update(PlantParams(), {'sensors.delay_steps': d,
                                    'sensors.angle_counts_per_rev': 0})
    sim = PlantSimulator(params)
    truth = [sim.x.copy()]
    seen = [sim.measure()]
    for k in range(60):
        sim.step(1.0)
        truth.append(sim.x.copy())
        seen.append(sim.measure())
        sim.measure()  # reading twice changes nothing
    for k in range(len(seen)):
        j = max(k - d, 0)
        assert seen[k].angle == truth[j][0]
        assert seen[k].speed == truth[j][1]
        assert seen[k].torque == pytest.approx(5e-5 * truth[j][2], rel=1e-15)
    assert seen[30].speed != truth[30][1]


def test_null_command_after_random_moves_steps_on():
    # a spool decaying onto a kink level at a null command once made the crossing search
    # divide by zero (0/0 in the regula falsi), killing a real-time plant after a partition
    rng = np.random.default_rng(1)
    for _ in range(3):
        sim = PlantSimulator(PlantParams())
        u = 0.0
        for _ in range(rng.integers(20, 400)):
            if rng.random() < 0.05:
                u = rng.uniform(-10, 10)
            sim.step(u)
        for _ in range(1500):
            sim.step(0.0)
        assert np.all(np.isfinite(sim.x))
