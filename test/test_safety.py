"""Safety core: watchdog, trips, latched faults and the input rules (no ROS)."""

import math

from ehservo_ros.core.closed_loop import simulate
from ehservo_ros.core.controllers.config import ControllerConfig
from ehservo_ros.core.paramspec import from_mapping, ParameterError
from ehservo_ros.core.plant_params import PlantParams
from ehservo_ros.core.safety import CommandWatchdog, pressure_limit, SafetyParams, TripMonitor
from ehservo_ros.core.signals import Sine, Step
from ehservo_ros.core.validation import (check_command, check_joint_sample, check_reference,
                                         check_setpoint, InputCounters)
import pytest


def test_watchdog_expires_after_timeout_and_resumes_on_a_valid_command():
    dog = CommandWatchdog(3)
    assert not dog.tick() and not dog.tick()
    assert dog.tick() and dog.expired          # third step without a command
    assert not dog.tick() and dog.expired      # stays expired, counted once
    assert dog.expirations == 1
    assert dog.feed() and not dog.expired      # a valid command resumes
    assert not dog.feed()


def test_watchdog_can_be_forced_to_expire():
    dog = CommandWatchdog(1000)
    assert dog.expire() and dog.expired and dog.expirations == 1
    assert not dog.expire() and dog.expirations == 1     # counted once
    assert not dog.tick() and dog.steps_since_command == 1
    assert dog.feed() and not dog.expired


@pytest.mark.parametrize('omega, p_load, kind', [
    (25.0, 0.0, 'overspeed'),
    (0.0, 24.0e6, 'overpressure'),
    (0.0, -24.0e6, 'overpressure'),
    (float('nan'), 0.0, 'non_finite_state'),
    (0.0, float('inf'), 'non_finite_state'),
    (5.0e3, 0.0, 'diverging_state'),
])
def test_state_trips_are_named_and_latched(omega, p_load, kind):
    mon = TripMonitor(SafetyParams())
    fault = mon.check_state(1.5, omega, p_load, 0.0)
    assert fault is not None and fault.kind == kind and fault.time == 1.5
    # latched: a healthy state later does not clear it
    assert mon.check_state(2.0, 0.0, 0.0, 0.0) is fault
    mon.reset()
    assert mon.check_state(2.0, 0.0, 0.0, 0.0) is None


def test_healthy_state_does_not_trip():
    mon = TripMonitor(SafetyParams())
    assert mon.check_state(0.0, 1.6, 5.0e6, 0.01, 0.3) is None
    assert not mon.tripped


def test_pressure_trip_follows_the_relief_setting():
    hyd = PlantParams().hydraulics
    assert pressure_limit(SafetyParams()) == hyd.relief_pressure == pytest.approx(23.1e6)
    assert pressure_limit(SafetyParams(), hyd) == hyd.relief_pressure
    assert pressure_limit(SafetyParams(max_pressure=3e6), hyd) == 3e6
    none = from_mapping(PlantParams, {'hydraulics': {'relief_ratio': 0.0}}).hydraulics
    assert pressure_limit(SafetyParams(), none) == none.supply_pressure
    high = from_mapping(PlantParams, {'hydraulics': {'relief_ratio': 30.0 / 21.0}}).hydraulics
    mon = TripMonitor(SafetyParams(), hydraulics=high)
    # between supply and the relief setting: the shaft pumping, not a fault
    assert mon.check_state(0.0, 1.0, 25e6) is None
    fault = mon.check_state(0.1, 1.0, -30.5e6)
    assert fault.kind == 'overpressure' and 'relief setting 3e+07' in fault.message


def _first_trip(result, params):
    mon = TripMonitor(SafetyParams(), hydraulics=params.hydraulics)
    for k in range(result.t.size):
        x = result.x[0, :, k]
        fault = mon.check_state(result.t[k], x[1], x[2], x[0], x[3])
        if fault is not None:
            return fault
    return None


def test_pressure_trip_still_fires_on_an_unstable_loop():
    """
    The seed's PID without its derivative term cannot damp the hydraulic resonance.

    The oscillation grows until the valve saturates and the shaft pumps against each
    reversal: the relief valves crack and the trip at their setting fires (offline loop,
    the plant node's trip logic), before the following-error window would.
    """
    params = PlantParams()
    cfg = from_mapping(ControllerConfig, {'kind': 'pid', 'pid': {'kd': 0.0}})
    res = simulate(params, cfg, Step(amplitude=math.radians(5.0), time=0.1), 1.0)
    fault = _first_trip(res, params)
    assert fault is not None and fault.kind == 'overpressure', fault
    assert fault.time < 0.5


def test_pressure_trip_quiet_on_a_stable_loop_near_the_valve_limits():
    params = PlantParams()
    res = simulate(params, 'smc_plus', Sine(amplitude=math.radians(1.0), frequency=16.0,
                                            fade_in=3.0), 1.5)
    assert _first_trip(res, params) is None


def test_following_error_needs_the_window_and_the_timeout():
    mon = TripMonitor(SafetyParams(following_error_window=0.01, following_error_timeout=0.05))
    assert mon.check_following(0.00, 0.02) is None       # leaves the window
    assert mon.check_following(0.03, 0.02) is None       # not long enough
    assert mon.check_following(0.04, 0.0) is None        # back inside: timer restarts
    assert mon.check_following(0.05, 0.02) is None
    fault = mon.check_following(0.10, -0.02)
    assert fault is not None and fault.kind == 'following_error'
    assert '0.01' in fault.message


def test_safety_params_refuse_contradictions():
    with pytest.raises(ParameterError, match='divergence_speed'):
        from_mapping(SafetyParams, {'max_speed': 50.0, 'divergence_speed': 10.0})
    with pytest.raises(ParameterError, match='cmd_timeout_steps'):
        from_mapping(SafetyParams, {'cmd_timeout_steps': 0})


@pytest.mark.parametrize('u, accepted, value, reason', [
    (3.0, True, 3.0, 'ok'),
    (-12.0, True, -10.0, 'clamped'),
    (float('nan'), False, None, 'non_finite'),
    (float('-inf'), False, None, 'non_finite'),
    (1.0e6, False, None, 'absurd'),
    ('abc', False, None, 'non_finite'),
])
def test_command_rules(u, accepted, value, reason):
    v = check_command(u, limit=10.0)
    assert (v.accepted, v.value, v.reason) == (accepted, value, reason)


def test_joint_sample_rules():
    ok = check_joint_sample(['axis'], [0.1], [0.2], [3.0], joint='axis', stamp_ns=10,
                            last_stamp_ns=5)
    assert ok.accepted and ok.value == (0.1, 0.2, 3.0)
    other = check_joint_sample(['b', 'axis'], [9.0, 0.1], [0.0, 0.2], [0.0, 3.0],
                               joint='axis', stamp_ns=10)
    assert other.value == (0.1, 0.2, 3.0)
    cases = [
        ((['axis'], [0.1, 0.2], [0.0], [0.0]), 'bad_length'),
        ((['wheel'], [0.1], [0.0], [0.0]), 'wrong_joint'),
        ((['axis'], [math.nan], [0.0], [0.0]), 'non_finite'),
        ((['axis'], [0.0], [1e9], [0.0]), 'absurd'),
    ]
    for args, reason in cases:
        v = check_joint_sample(*args, joint='axis', stamp_ns=10)
        assert not v.accepted and v.reason == reason
    late = check_joint_sample(['axis'], [0.1], [0.2], [3.0], joint='axis', stamp_ns=5,
                              last_stamp_ns=5)
    assert late.reason == 'out_of_order'


def test_reference_rules_and_counters():
    counters = InputCounters()
    assert counters.add(check_reference((0.0, 1.0, 2.0, 3.0))).accepted
    assert counters.add(check_reference((0.0, math.inf, 0.0, 0.0))).reason == 'non_finite'
    assert counters.add(check_reference((1e12, 0.0, 0.0, 0.0))).reason == 'absurd'
    assert counters.counts['ok'] == 1 and counters.rejected == 2


@pytest.mark.parametrize('target, reason', [
    (0.5, 'ok'), (-1e3, 'ok'), (1e3 + 1, 'absurd'), (math.nan, 'non_finite'),
    (-math.inf, 'non_finite'), (None, 'non_finite'),
])
def test_setpoint_rules(target, reason):
    v = check_setpoint(target, max_abs=1e3)
    assert v.reason == reason and v.accepted == (reason == 'ok')
    assert v.value == (float(target) if reason == 'ok' else None)
