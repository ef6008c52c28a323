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


def test_governed_setpoints_equal_the_shaped_ones_until_re_planned():
    import numpy as np
    from ehservo_ros.core.governor import GovernedSetpoints
    from ehservo_ros.core.signals import ShapedSetpoints
    targets, times = (0.5, -0.3), (0.1, 1.0)
    shaped = ShapedSetpoints(targets, times, 2.0)
    gov = GovernedSetpoints(targets, times)
    t = np.arange(2001) * 1e-3
    want = shaped.evaluate(t)
    # asked out of order too (a horizon's look ahead first)
    assert gov.evaluate(1.5).r == want.r[1500]
    got = np.array([gov.evaluate(x).r for x in t])
    assert np.array_equal(got, want.r)
    # a re-plan at step 300 replaces what was computed beyond it, from the axis
    before = gov.evaluate(0.299)
    gov.resync(300, 0.1, 0.0)
    assert gov.evaluate(0.299) == before and gov.replans == 1
    after = gov.evaluate(0.3)
    assert after.r == pytest.approx(0.1, abs=1e-6) and abs(after.rd) < 1e-3
    assert gov.evaluate(0.9).r == pytest.approx(0.5)        # the move still ends at 0.5
    gov.reset()
    assert gov.replans == 0 and gov.evaluate(1.5).r == want.r[1500]


def _stalled_setpoints(governed):
    """Run the offline loop of ``late_commands.py --long``: 120 ms stalls 2/s, seed 1."""
    from ehservo_ros.core.closed_loop import simulate
    from ehservo_ros.core.controllers import limit_bandwidth, REALTIME_BANDWIDTH
    from ehservo_ros.core.governor import GovernedSetpoints
    from ehservo_ros.core.plant_params import PlantParams
    from ehservo_ros.core.signals import ShapedSetpoints
    from ehservo_ros.core.sweep import config_for
    from ehservo_ros.core.timing import CommandHorizon, TimingModel, TimingParams
    plant = PlantParams()
    cfg = limit_bandwidth(config_for('smc_plus'), REALTIME_BANDWIDTH)
    tp = TimingParams(latency=1.2e-3, jitter=0.5, stall_rate=2.0, stall_mean=0.12,
                      stall_max=0.3, seed=1)
    # the README's sequence (the timing events drawn depend on the run's length)
    targets, times = (0.5, -0.3, 0.0), (0.5, 6.5, 12.5)
    sig = GovernedSetpoints(targets, times) if governed else \
        ShapedSetpoints(targets, times, 18.0)
    kw = {'governor': ReferenceGovernor(GovernorParams())} if governed else {}
    res = simulate(plant, cfg, sig, 18.0, timing=TimingModel(tp, 1e-3), hold='horizon',
                   horizon=CommandHorizon(cfg, plant, dt=1e-3), **kw)
    return res, sig


def test_offline_a_long_stall_during_a_move_trips_without_the_governor_only():
    """
    The default real-time design offline, a 0.26 s stall in the move to -0.3 rad.

    Without the governor the controller trips following_error once it judges states again;
    with it the move is re-planned and both targets are reached within 1 mrad. Judged
    during the stall (``every_state``), both would trip: no live controller checks then.
    """
    from ehservo_ros.core.timing import first_trip
    plain, _ = _stalled_setpoints(False)
    fault = first_trip(plain)
    assert fault is not None and fault.kind == 'following_error', fault
    assert 7.0 < fault.time < 7.6, fault
    governed, sig = _stalled_setpoints(True)
    assert first_trip(governed) is None
    assert first_trip(governed, every_state=True) is not None
    assert sig.replans >= 1
    theta = governed.theta[0]
    for k, target in ((6499, 0.5), (12499, -0.3), (17999, 0.0)):
        assert abs(theta[k] - target) < 1e-3, (k, theta[k])


def test_controller_refuses_a_governor_window_beyond_the_trip_window():
    """A governor that acts only after the trip would re-plan nothing: refused at start."""
    from pathlib import Path
    from ehservo_ros.nodes.controller_node import ControllerNode
    import rclpy
    from rclpy.parameter import Parameter
    yaml = Path(__file__).resolve().parents[1] / 'config' / 'controller.yaml'
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        with pytest.raises(ParameterError, match=r"'node.governor.window' = 0.1 is not "
                           r"allowed: it must be below 'safety.following_error_window'"):
            ControllerNode(context=context, cli_args=['--ros-args', '--params-file', str(yaml)],
                           parameter_overrides=[Parameter('node.mode', value='realtime'),
                                                Parameter('node.governor.window', value=0.1)])
        node = ControllerNode(context=context, parameter_overrides=[
            Parameter('node.mode', value='realtime'),
            Parameter('node.governor.window', value=0.1),
            Parameter('safety.following_error_window', value=0.0)])
        assert node.governor is not None and node.published['/reference_replan'] == 0
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_command_node_refuses_bad_re_plan_requests_and_takes_a_good_one():
    """NaN, another joint, an angle beyond setpoint.max_abs_target, an old stamp: refused."""
    import math as m
    from ehservo_ros.nodes.command_node import CommandNode
    from ehservo_ros.nodes.common import stamp_from_ns
    import rclpy
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    def request(ns, angle, speed=0.0, name='axis'):
        msg = JointState()
        msg.header.stamp = stamp_from_ns(ns)
        msg.name, msg.position, msg.velocity, msg.effort = [name], [angle], [speed], [0.0]
        return msg

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = CommandNode(context=context, parameter_overrides=[
            Parameter('node.mode', value='realtime'), Parameter('profile', value='setpoint'),
            Parameter('setpoint.max_abs_target', value=10.0)])
        shaper = node._active[1]
        shaper.set_target(0.5)
        for bad in (request(5, m.nan), request(5, 0.1, m.inf), request(5, 0.1, name='other'),
                    request(5, 11.0)):
            node._on_replan(bad)
        assert node.replans == {'taken': 0, 'ignored': 0}
        assert (shaper.p, shaper.v) == (0.0, 0.0) and node.stats.rejected == 4
        assert node.inputs.counts['non_finite'] == 2 and node.inputs.counts['absurd'] == 1
        node._on_replan(request(5, 0.2, 5.0))
        assert node.replans['taken'] == 1
        assert (shaper.p, shaper.v, shaper.a, shaper.target) == (0.2, 1.0, 0.0, 0.5)
        node._on_replan(request(5, 0.3))                 # the same stamp again: out of order
        assert node.replans['taken'] == 1 and node.inputs.counts['out_of_order'] == 1
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
