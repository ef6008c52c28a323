"""The reference governor (core/governor.py) and the shaper's re-plan from the axis."""

import math

from ehservo_ros.core.governor import GovernorParams, ReferenceGovernor
from ehservo_ros.core.paramspec import ParameterError, validate
from ehservo_ros.core.safety import SafetyParams, TripMonitor
from ehservo_ros.core.signals import SetpointShaper
import pytest


def test_governor_asks_beyond_the_window_at_most_once_per_holdoff():
    gov = ReferenceGovernor(GovernorParams(window=0.03, holdoff=0.5))
    assert not gov.due(0.0, 0.03)                  # on the window: not beyond it
    assert not gov.due(0.0, -0.029)
    assert gov.due(0.1, -0.031)
    assert not gov.due(0.2, 0.2)                   # inside the holdoff
    assert not gov.due(0.599, 0.2)
    assert gov.due(0.6, 0.2)
    assert not gov.due(5.0, math.nan)              # a NaN is the trip's, never a re-plan
    assert not gov.due(5.0, math.inf)
    assert gov.count == 2
    gov.reset()
    assert gov.due(0.61, 0.2) and gov.count == 3


def test_governor_window_zero_never_asks_and_bad_values_are_named():
    gov = ReferenceGovernor(GovernorParams(window=0.0))
    assert not any(gov.due(t, 10.0) for t in range(10))
    with pytest.raises(ParameterError, match="'holdoff' = 0.0"):
        validate(GovernorParams(holdoff=0.0))
    with pytest.raises(ParameterError, match="'window' = -0.1"):
        validate(GovernorParams(window=-0.1))


def test_resync_restarts_the_move_from_the_axis_inside_the_limits():
    dt = 1e-3
    sh = SetpointShaper(1.0, 20.0, 1000.0, dt)
    sh.reset(0.0)
    sh.set_target(0.5)
    for _ in range(200):
        sh.step()
    assert sh.v == pytest.approx(1.0)
    # a stall: the axis stopped at 0.05 rad while the reference reached 0.175
    sh.resync(0.05, 3.0)                           # a speed beyond the limit is clipped
    assert (sh.p, sh.v, sh.a, sh.target) == (0.05, 1.0, 0.0, 0.5)
    sh.resync(0.05, 0.0)
    prev = sh.state()
    for k in range(3000):
        ref = sh.step()
        # the limits hold from the re-planned state on (differences of one step)
        assert abs(ref.rd) <= 1.0 + 1e-9
        assert abs(ref.rd - prev.rd) <= 20.0 * dt + 1e-9
        assert abs(ref.rdd - prev.rdd) <= 1000.0 * dt + 1e-9
        assert ref.r <= 0.5
        prev = ref
    assert sh.settled and sh.p == 0.5
    with pytest.raises(ParameterError, match="'angle' = nan"):
        sh.resync(math.nan)


def test_a_jammed_axis_still_trips_despite_re_plans():
    """
    The safety argument of core/governor.py: with the shipped limits and trip, a jam trips.

    The axis is stuck at 0; the governor re-plans whenever it may, the trip monitor judges
    the same errors. The trip must come after one re-plan, before a second one may (on
    2026-12-23: re-plan at 0.064 s, trip at 0.287 s; without the governor 0.212 s).
    """
    dt = 1e-3
    sh = SetpointShaper(1.0, 20.0, 1000.0, dt)
    sh.reset(0.0)
    sh.set_target(0.5)
    gov = ReferenceGovernor(GovernorParams())
    trips = TripMonitor(SafetyParams())
    tripped = None
    for k in range(5000):
        t = k * dt
        r = sh.step().r
        if trips.check_following(t, r - 0.0) is not None:
            tripped = t
            break
        if gov.due(t, r):
            sh.resync(0.0, 0.0)
    assert tripped is not None and gov.count == 1, (tripped, gov.count)
    assert tripped < GovernorParams().holdoff
