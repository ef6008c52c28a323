"""Reference signals: exact derivatives, validation, factory and the setpoint shaper."""

import math

from ehservo_ros.core.paramspec import ParameterError
from ehservo_ros.core.reference import Reference
from ehservo_ros.core.signals import (
    Chirp, Constant, DEG, make_signal, Multisine, Ramp, SetpointShaper, SIGNALS, Sine,
    SpeedStairs, Step)
import numpy as np
import pytest

SMOOTH = [
    Ramp(rate=0.001 * DEG, start=-1.0, offset=0.1),
    Sine(amplitude=DEG, frequency=13.0),
    Sine(amplitude=DEG, frequency=15.0, offset=0.2, phase=0.3, fade_in=3.0),
    Chirp(amplitude=DEG, f0=1.0, f1=20.0, duration=2.0),
    Chirp(amplitude=DEG, f0=1.0, f1=20.0, duration=2.0, method='log'),
    Multisine(amplitudes=(DEG, 0.5 * DEG), frequencies=(3.0, 11.0), phases=(0.1, 0.7)),
    SpeedStairs(speeds=(0.01, -0.02, 0.05), dwell=0.3, transition=0.1, start=0.05),
    Constant(value=0.3),
]


def _central(f, t, h):
    return (f(t + h) - f(t - h)) / (2.0 * h)


@pytest.mark.parametrize('sig', SMOOTH, ids=lambda s: s.name)
def test_derivatives_are_exact(sig):
    # interior points away from the few places where a higher derivative jumps
    t = np.linspace(0.013, 1.9, 301)
    ref = sig.evaluate(t)
    h = 1e-6
    chain = [lambda x: sig.evaluate(x).r, lambda x: sig.evaluate(x).rd,
             lambda x: sig.evaluate(x).rdd]
    exact = [ref.rd, ref.rdd, ref.rddd]
    for f, d in zip(chain, exact):
        num = _central(f, t, h)
        scale = max(1e-12, float(np.max(np.abs(d))))
        assert np.max(np.abs(num - d)) <= 1e-5 * scale + 1e-9


@pytest.mark.parametrize('sig', SMOOTH, ids=lambda s: s.name)
def test_scalar_and_array_agree(sig):
    t = np.array([0.0, 0.37, 1.21])
    ref = sig.evaluate(t)
    assert isinstance(ref, Reference)
    for i, ti in enumerate(t):
        one = sig.evaluate(float(ti))
        assert isinstance(one.r, float) and isinstance(one.rddd, float)
        for name in ('r', 'rd', 'rdd', 'rddd'):
            assert getattr(one, name) == pytest.approx(getattr(ref, name)[i], abs=1e-15)


def test_ramp_values():
    ramp = Ramp(rate=0.001 * DEG)
    assert ramp.rate == pytest.approx(1.7453292519943295e-05)
    ref = ramp.evaluate(np.array([-1.0, 0.0, 100.0]))
    np.testing.assert_allclose(ref.r, [0.0, 0.0, 0.1 * DEG])
    np.testing.assert_allclose(ref.rd, [0.0, ramp.rate, ramp.rate])


def test_sine_fade_in_starts_at_rest_and_reaches_amplitude():
    sig = Sine(amplitude=DEG, frequency=14.0, fade_in=3.0)
    start = sig.evaluate(0.0)
    assert (start.r, start.rd, start.rdd, start.rddd) == (0.0, 0.0, 0.0, 0.0)
    clean = Sine(amplitude=DEG, frequency=14.0)
    t = np.linspace(3.0 / 14.0, 1.0, 200)
    np.testing.assert_allclose(sig.evaluate(t).r, clean.evaluate(t).r, atol=1e-15)
    assert clean.evaluate(0.0).rd == pytest.approx(2 * math.pi * 14.0 * DEG)
    assert Sine().fade_in == 0.0


def test_step_and_chirp_frequency():
    ref = Step(amplitude=0.5, time=1.0).evaluate(np.array([0.99, 1.0, 2.0]))
    np.testing.assert_array_equal(ref.r, [0.0, 0.5, 0.5])
    np.testing.assert_array_equal(ref.rd, 0.0)
    for method in ('linear', 'log'):
        c = Chirp(amplitude=1.0, f0=2.0, f1=8.0, duration=4.0, method=method)
        p0, p1, _, _ = c._psi(np.array([0.0, 4.0, 5.0]))
        np.testing.assert_allclose(p1 / (2 * math.pi), [2.0, 8.0, 8.0])


def test_speed_stairs_levels_and_angle():
    sig = SpeedStairs(speeds=(0.01, 0.03), dwell=1.0, transition=0.2)
    ref = sig.evaluate(np.array([0.7, 1.8, 3.0]))
    np.testing.assert_allclose(ref.rd, [0.01, 0.03, 0.0], atol=1e-15)
    # angle = area under the speed: 0.1*0.01 + 1*0.01 + 0.2*0.02 + 1*0.03 + 0.2*0.015
    assert ref.r[2] == pytest.approx(0.001 + 0.01 + 0.004 + 0.03 + 0.003, rel=1e-12)
    t = np.linspace(-1.0, 4.0, 5001)
    acc = sig.evaluate(t).rdd
    # largest speed change: 0.03 rad/s back to rest
    assert np.max(np.abs(acc)) == pytest.approx(2.1875 * 0.03 / 0.2, rel=1e-3)


def test_factory_and_names():
    assert set(SIGNALS) == {'ramp', 'sine', 'step', 'chirp', 'multisine', 'speed_stairs',
                            'constant'}
    sig = make_signal('sine', {'amplitude': 0.01, 'frequency': 15})
    assert sig == Sine(amplitude=0.01, frequency=15.0)
    assert make_signal('multisine', {'amplitudes': [0.1], 'frequencies': [2]}).frequencies \
        == (2.0,)
    with pytest.raises(ParameterError, match='profile.*bogus.*ramp'):
        make_signal('bogus', {})
    with pytest.raises(ParameterError, match='frequency'):
        make_signal('sine', {'amplitude': 0.01})
    with pytest.raises(ParameterError, match="unknown parameter 'sine.freq'"):
        make_signal('sine', {'amplitude': 0.01, 'frequency': 1.0, 'freq': 2})


@pytest.mark.parametrize('build', [
    lambda: Sine(amplitude=DEG, frequency=0.0),
    lambda: Sine(amplitude=float('nan'), frequency=1.0),
    lambda: Ramp(rate=float('inf')),
    lambda: Chirp(amplitude=1.0, f0=0.0, f1=10.0, duration=1.0, method='log'),
    lambda: Chirp(amplitude=1.0, f0=1.0, f1=10.0, duration=1.0, method='cubic'),
    lambda: Multisine(amplitudes=(1.0, 2.0), frequencies=(1.0,)),
    lambda: SpeedStairs(speeds=(), dwell=1.0),
    lambda: SpeedStairs(speeds=(0.1,), dwell=0.0),
])
def test_bad_parameters_raise(build):
    with pytest.raises(ParameterError, match='parameter'):
        build()


def test_nan_time_raises():
    with pytest.raises(ValueError, match='finite'):
        Sine().evaluate(np.array([0.0, float('nan')]))


def _run_shaper(shaper, targets, max_steps=200_000):
    """Run ``shaper`` through ``targets`` [(step index, angle)]; return rows r, rd, rdd, rddd."""
    rows = [(shaper.p, shaper.v, shaper.a, 0.0)]
    changes = dict(targets)
    k = 0
    while k < max_steps:
        if k in changes:
            shaper.set_target(changes[k])
        elif k > max(changes) and shaper.settled:
            break
        ref = shaper.step()
        rows.append((ref.r, ref.rd, ref.rdd, ref.rddd))
        k += 1
    return np.array(rows)


def _assert_within_limits(rows, v, a, j, dt):
    eps = 1e-12
    assert np.max(np.abs(rows[:, 1])) <= v * (1 + eps)
    assert np.max(np.abs(rows[:, 2])) <= a * (1 + eps)
    assert np.max(np.abs(rows[:, 3])) <= j * (1 + eps)
    # the samples themselves, differenced, respect the limits too
    assert np.max(np.abs(np.diff(rows[:, 0]))) <= v * dt * (1 + 1e-9)
    assert np.max(np.abs(np.diff(rows[:, 1]))) <= a * dt * (1 + 1e-9)
    assert np.max(np.abs(np.diff(rows[:, 2]))) <= j * dt * (1 + 1e-9)


def test_shaper_rest_to_rest_limits_exact_final_no_overshoot():
    v, a, j, dt = 1.0, 20.0, 1000.0, 1e-3
    sh = SetpointShaper(max_speed=v, max_accel=a, max_jerk=j, dt=dt)
    sh.reset(0.25)
    rows = _run_shaper(sh, [(0, 1.25)])
    _assert_within_limits(rows, v, a, j, dt)
    assert rows[-1, 0] == 1.25 and tuple(rows[-1, 1:3]) == (0.0, 0.0) and sh.settled
    assert np.max(rows[:, 0]) <= 1.25
    assert np.max(rows[:, 1]) == pytest.approx(v)
    # close to the time-optimal S-curve: D/V + V/A + A/J = 1 + 0.05 + 0.02 s
    assert (len(rows) - 1) * dt <= 1.07 * 1.03 + 0.01
    # it stays there
    assert sh.step() == Reference(1.25, 0.0, 0.0, 0.0)


def test_shaper_new_target_mid_motion():
    v, a, j, dt = 2.0, 30.0, 2000.0, 1e-3
    sh = SetpointShaper(v, a, j, dt)
    # reverse while accelerating, then extend while braking
    rows = _run_shaper(sh, [(0, 1.0), (120, -0.5), (700, -0.8)])
    _assert_within_limits(rows, v, a, j, dt)
    assert rows[-1, 0] == -0.8 and sh.settled
    # the last target lies beyond the stopping distance: no undershoot below it
    assert np.min(rows[700:, 0]) >= -0.8


@pytest.mark.parametrize('seed', range(6))
def test_shaper_random_limits_and_targets(seed):
    rng = np.random.default_rng(seed)
    v, a, j = 10 ** rng.uniform(-1, 1), 10 ** rng.uniform(0, 2.5), 10 ** rng.uniform(2, 5)
    dt = 1e-3
    sh = SetpointShaper(v, a, j, dt)
    start, goal = rng.uniform(-1, 1, 2)
    sh.reset(start)
    rows = _run_shaper(sh, [(0, goal)])
    _assert_within_limits(rows, v, a, j, dt)
    assert rows[-1, 0] == goal
    if goal > start:
        assert np.max(rows[:, 0]) <= goal
    else:
        assert np.min(rows[:, 0]) >= goal


def test_shaper_huge_target_and_bad_input():
    sh = SetpointShaper(max_speed=5.0, max_accel=100.0, max_jerk=1e4, dt=1e-3)
    sh.set_target(1e12)
    rows = np.array([[r.r, r.rd, r.rdd, r.rddd] for r in (sh.step() for _ in range(500))])
    assert np.all(np.isfinite(rows))
    assert rows[-1, 1] == pytest.approx(5.0)
    _assert_within_limits(rows, 5.0, 100.0, 1e4, 1e-3)
    for bad in (float('nan'), float('inf'), '1.0x', None):
        with pytest.raises(ParameterError, match='target'):
            sh.set_target(bad)
    assert sh.target == 1e12
    with pytest.raises(ParameterError, match="'max_jerk' = 0.0"):
        SetpointShaper(max_speed=1.0, max_accel=1.0, max_jerk=0.0)
    with pytest.raises(ParameterError, match='dt'):
        SetpointShaper(dt=-1e-3)
    with pytest.raises(ParameterError, match='r0'):
        sh.reset(float('nan'))


def test_shaper_from_yaml_mapping():
    from ehservo_ros.core.paramspec import from_mapping
    from ehservo_ros.core.signals import ShaperParams
    sh = SetpointShaper.from_params(from_mapping(ShaperParams, {'max_speed': 0.5, 'dt': 0.002}))
    assert (sh.params.max_speed, sh.params.dt, sh.params.max_jerk) == (0.5, 0.002, 1000.0)
    with pytest.raises(ParameterError, match='unknown parameter'):
        from_mapping(ShaperParams, {'max_sped': 0.5})
