"""
The plant integrator at its default settings against a stiff scipy reference (issue 2).

The reference (:func:`~ehservo_ros.core.plant_model.stiff_reference`) integrates
:func:`plant_rhs` with ``solve_ivp`` (Radau, rtol 1e-10, tight atol, analytic Jacobian,
``max_step`` 0.1 ms) one control period at a time with the same held command. It takes
about a minute per case, so it is cached in pytest's cache under a key that hashes the
model source, the case and its commands: changing the model recomputes it.
``python benchmarks/plant_accuracy.py`` prints the same comparisons as figures.
"""

import hashlib
import inspect
import math

from ehservo_ros.core import plant_model
from ehservo_ros.core.closed_loop import simulate as closed_loop
from ehservo_ros.core.paramspec import update
from ehservo_ros.core.plant import PlantSimulator
from ehservo_ros.core.plant_model import REFERENCE_ATOL, stiff_reference
from ehservo_ros.core.plant_params import PlantParams
from ehservo_ros.core.signals import Sine
import numpy as np
import pytest

DT = 1e-3
N = 1000
SINE_V = 0.6       # valve command amplitude [V] that swings the shaft about 1 deg at 15 Hz
SINE_HZ = 15.0
CREEP_DRIVE = 10.6  # drive torque [N*m] (a negative load) for creep at 0.001 deg/s


def sine_command(k):
    return SINE_V * math.sin(2.0 * math.pi * SINE_HZ * k * DT)


def zero_command(k):
    return 0.0


def square_command(k):
    return 10.0 if (k // 100) % 2 == 0 else -10.0


def pid_13hz_commands():
    """Return the valve commands of sine_13hz_pid's first second in the offline loop."""
    signal = Sine(amplitude=math.radians(1.0), frequency=13.0, fade_in=3.0)
    u = closed_loop(PlantParams(), 'pid', signal, N * DT).u[0]
    return lambda k: float(u[k])


CASES = {
    'sine': ({}, lambda: sine_command),
    'creep': ({'load.constant': -CREEP_DRIVE}, lambda: zero_command),
    'square': ({}, lambda: square_command),
    'square_no_relief': ({'hydraulics.relief_ratio': 0.0}, lambda: square_command),
    'pid_13hz': ({}, pid_13hz_commands),
}


def reference(case, cache, steps=N):
    overrides, make_command = CASES[case]
    command = make_command()
    params = update(PlantParams(), overrides)
    # the commands themselves are part of the key (the PID case's come from the loop)
    key = hashlib.sha256((inspect.getsource(plant_model) + repr(sorted(overrides.items()))
                          + case + repr((DT, steps, REFERENCE_ATOL))
                          + repr([command(k) for k in range(steps)])).encode()).hexdigest()
    name = f'ehservo/plant_reference/{case}/{key[:16]}'
    stored = cache.get(name, None)
    if stored is not None:
        return params, command, np.array(stored)
    out = stiff_reference(params, [command(k) for k in range(steps)], dt=DT).T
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


@pytest.mark.parametrize('case', ['square', 'square_no_relief'])
def test_full_valve_square_wave_saturated_regime(cache, case):
    """
    Saturated regime: +-10 V reversals every 0.1 s for 1 s, spool at its stop.

    Each reversal at full speed makes the shaft pump against the reversing spool: with the
    cross-port relief valves (default) the load pressure goes beyond P_s until they crack
    and hold it near their setting; without them it runs to 2.65 P_s. The start from rest
    sticks while the pressure builds (implicit steps), and the orifice's sqrt(P_s -
    sign(xv) p_L) has an unbounded slope and cuts off near supply.
    """
    params, command, ref = reference(case, cache)
    got = simulate(params, command)
    ps = params.hydraulics.supply_pressure
    peak = np.abs(ref[:, 2]).max()
    if case == 'square':
        assert params.hydraulics.relief_pressure < peak < 1.25 * ps
    else:
        assert peak > 2.0 * ps
    assert np.abs(ref[:, 3]).max() > 1.0
    err = np.abs(got[:, 0] - ref[:, 0]).max()
    assert err < 1e-6, f'angle error {err:.3g} rad'


def test_pid_13hz_saturated_bang_bang_matches_stiff_reference(cache):
    """
    The recorded-command case of issue 13: sine_13hz_pid's saturated +-10 V cycle.

    The spool overshoots its stop and reverses while ``|p_L|`` is above 0.95 P_s, where
    the orifice's gain jumps (about 8x) at its zero crossing: the step control must locate
    the crossing inside the pressure zone too (before: 5.5e-5 rad after 1 s).
    """
    params, command, ref = reference('pid_13hz', cache)
    got = simulate(params, command)
    ps = params.hydraulics.supply_pressure
    assert max(abs(command(k)) for k in range(N)) == params.hydraulics.command_limit
    assert np.abs(ref[:, 3]).max() > 1.0
    flips = np.flatnonzero(np.diff(np.sign(ref[:, 3])) != 0)
    near_supply = np.count_nonzero(np.abs(ref[flips, 2]) > 0.95 * ps)
    assert near_supply >= 10, f'{near_supply} spool reversals near supply pressure'
    err = np.abs(got[:, 0] - ref[:, 0]).max()
    assert err < 1e-6, f'angle error {err:.3g} rad'


def test_classic_rk4_at_10khz_creeps_too_fast():
    """The problem the hybrid scheme solves: explicit RK4 at 10 kHz is 20+ times off."""
    params = update(PlantParams(), {'load.constant': -CREEP_DRIVE, 'integrator.method': 'rk4',
                                    'integrator.substeps': 10})
    sim = PlantSimulator(params)
    for _ in range(300):
        sim.step(0.0)
    assert math.degrees(sim.x[1]) > 0.01
