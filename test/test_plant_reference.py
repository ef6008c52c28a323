"""
The plant integrator at its default settings against a stiff scipy reference (issue 2).

The reference integrates :func:`plant_rhs` with ``solve_ivp`` (Radau, rtol 1e-10, tight
atol, analytic Jacobian, ``max_step`` 0.1 ms) one control period at a time with the same
held command. It takes about half a minute, so it is cached in pytest's cache under a key
that hashes the model source and the case: changing the model recomputes it.
"""

import hashlib
import inspect
import math

from ehservo_ros.core import plant_model
from ehservo_ros.core.paramspec import update
from ehservo_ros.core.plant import PlantSimulator
from ehservo_ros.core.plant_model import plant_jacobian, plant_rhs
from ehservo_ros.core.plant_params import PlantParams
import numpy as np
import pytest
from scipy.integrate import solve_ivp

DT = 1e-3
N = 1000
SINE_V = 0.6       # valve command amplitude [V] that swings the shaft about 1 deg at 15 Hz
SINE_HZ = 15.0
CREEP_DRIVE = 10.6  # drive torque [N*m] (a negative load) for creep at 0.001 deg/s
ATOL = [1e-13, 1e-12, 1e-3, 1e-13, 1e-10]


def sine_command(k):
    return SINE_V * math.sin(2.0 * math.pi * SINE_HZ * k * DT)


def zero_command(k):
    return 0.0


def square_command(k):
    return 10.0 if (k // 100) % 2 == 0 else -10.0


CASES = {
    'sine': ({}, sine_command),
    'creep': ({'load.constant': -CREEP_DRIVE}, zero_command),
    'square': ({}, square_command),
}


def reference(case, cache, steps=N):
    overrides, command = CASES[case]
    params = update(PlantParams(), overrides)
    key = hashlib.sha256((inspect.getsource(plant_model) + repr(sorted(overrides.items()))
                          + case + repr((DT, steps, SINE_V, SINE_HZ, ATOL))).encode()
                         ).hexdigest()
    name = f'ehservo/plant_reference/{case}/{key[:16]}'
    stored = cache.get(name, None)
    if stored is not None:
        return params, command, np.array(stored)
    x = np.zeros(5)
    out = [x]
    for k in range(steps):
        sol = solve_ivp(plant_rhs, (k * DT, (k + 1) * DT), x, method='Radau',
                        args=(command(k), params), rtol=1e-10, atol=ATOL, max_step=1e-4,
                        jac=plant_jacobian)
        assert sol.status == 0, sol.message
        x = sol.y[:, -1]
        out.append(x)
    out = np.array(out)
    cache.set(name, out.tolist())
    return params, command, out


def simulate(params, command, steps=N):
    sim = PlantSimulator(params)
    out = [sim.x.copy()]
    for k in range(steps):
        out.append(sim.step(command(k)).copy())
    return np.array(out)


@pytest.fixture(scope='module')
def cache(request):
    return request.config.cache


def test_sine_15hz_1deg_matches_stiff_reference(cache):
    params, command, ref = reference('sine', cache)
    got = simulate(params, command)
    swing = np.degrees(ref[N // 2:, 0].max() - ref[N // 2:, 0].min()) / 2.0
    assert 0.8 < swing < 1.2, 'the case must swing the shaft by about 1 deg'
    # the speed crosses zero 30 times a second, through the stiff friction band
    assert np.count_nonzero(np.diff(np.sign(ref[:, 1])) != 0) >= 28
    err = np.abs(got[:, 0] - ref[:, 0]).max()
    assert err < 1e-7, f'angle error {err:.3g} rad'


def test_creep_0p001_deg_s_matches_stiff_reference(cache):
    params, command, ref = reference('creep', cache)
    got = simulate(params, command)
    half = N // 2
    ref_speed = (ref[-1, 0] - ref[half, 0]) / (DT * (N - half))
    got_speed = (got[-1, 0] - got[half, 0]) / (DT * (N - half))
    assert math.degrees(ref_speed) == pytest.approx(0.0010, rel=0.01)
    assert got_speed == pytest.approx(ref_speed, rel=0.01)
    assert got[-1, 1] == pytest.approx(ref[-1, 1], rel=0.01)
    err = np.abs(got[:, 0] - ref[:, 0]).max()
    assert err < 1e-7, f'angle error {err:.3g} rad'


def test_full_valve_square_wave_saturated_regime(cache):
    """
    Saturated regime: +-10 V reversals every 0.1 s, spool at its stop, |p_L| beyond P_s.

    Here the orifice's sqrt(P_s - sign(xv) p_L) has an unbounded slope and cuts off, and
    the start from rest sticks while the pressure builds; the scheme localises the kinks
    but stays at about 5e-6 rad (relative 5e-6 of the 1.3 rad travel), the accuracy of
    this regime, not the 1e-7 of the normal operating range tested above.
    """
    params, command, ref = reference('square', cache, steps=300)
    got = simulate(params, command, steps=300)
    assert np.abs(ref[:, 2]).max() > 2.0 * params.hydraulics.supply_pressure
    assert np.abs(ref[:, 3]).max() > 1.0
    err = np.abs(got[:, 0] - ref[:, 0]).max()
    assert err < 1e-5, f'angle error {err:.3g} rad'


def test_classic_rk4_at_10khz_creeps_too_fast():
    """The problem the hybrid scheme solves: explicit RK4 at 10 kHz is 20+ times off."""
    params = update(PlantParams(), {'load.constant': -CREEP_DRIVE, 'integrator.method': 'rk4',
                                    'integrator.substeps': 10})
    sim = PlantSimulator(params)
    for _ in range(300):
        sim.step(0.0)
    assert math.degrees(sim.x[1]) > 0.01
