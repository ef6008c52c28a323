"""The actuator's envelope for sine tracking (reference sec. 3)."""

import math

from ehservo_ros.core.envelope import frequency_limit, sine_demand, sine_trackable
from ehservo_ros.core.paramspec import ParameterError, update
from ehservo_ros.core.plant_params import PlantParams
import pytest


@pytest.mark.parametrize('amplitude_deg, expected_hz', [(0.5, 31.0), (1.0, 22.0), (2.0, 16.0)])
def test_frequency_limit_matches_reference(amplitude_deg, expected_hz):
    params = PlantParams()
    amp = math.radians(amplitude_deg)
    f = frequency_limit(params, amp)
    assert f == pytest.approx(expected_hz, abs=0.8)
    assert sine_trackable(params, amp, f - 0.01)
    assert not sine_trackable(params, amp, f + 0.01)
    # every frequency below the limit is trackable
    assert all(sine_trackable(params, amp, 0.5 * k) for k in range(1, int(2 * f)))


def test_demand_physics():
    params = PlantParams()
    amp = math.radians(1.0)
    slow = sine_demand(params, amp, 1.0)
    assert slow.trackable and slow.margin > 0.5
    # at 1 Hz the pressure is friction plus a small inertial part
    assert slow.peak_pressure * 5e-5 == pytest.approx(24.6 + 2.9955 * amp * (2 * math.pi) ** 2,
                                                      rel=0.05)
    # near the limit the inertial torque pushes the load pressure towards supply
    f = frequency_limit(params, amp)
    near = sine_demand(params, amp, f)
    assert near.peak_pressure > 0.8 * 21e6
    # more supply pressure, more envelope; more inertia, less
    assert frequency_limit(update(params, {'hydraulics.supply_pressure': 28e6}), amp) > f + 1
    assert frequency_limit(update(params, {'hydraulics.inertia': 6.0}), amp) < f - 1


def test_bad_input_is_refused():
    with pytest.raises(ParameterError, match='amplitude'):
        sine_demand(PlantParams(), -0.01, 10.0)
    with pytest.raises(ParameterError, match='frequency'):
        sine_demand(PlantParams(), 0.01, float('nan'))
