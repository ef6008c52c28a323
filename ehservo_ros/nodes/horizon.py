"""
Late commands in real time: the command horizon message between controller and plant (issue 14).

The rule is :class:`ehservo_ros.core.timing.MissingCommandRule` (chosen by measurement,
docs/realtime.md); the plant's side of it lives in :class:`~ehservo_ros.core.station.
PlantStation`, the controller's in :class:`~ehservo_ros.core.timing.HorizonSender`. This
module only carries it over ROS:

* the controller, after every ``horizon.every``-th command, publishes the feed-forward it
  predicts for the next ``horizon.steps`` periods (:class:`~ehservo_ros.core.timing.
  CommandHorizon`) as a ``trajectory_msgs/JointTrajectory`` on ``horizon.topic``
  (convention: docs/interface.md, "Command horizon"): ``header.stamp`` = the stamp of the
  joint state it follows, ``joint_names = [joint]``, ``points[i].time_from_start = i * dt``
  and ``points[i].effort = [ff_i]`` [V], i = 0 .. steps; with ``horizon.knot`` > 1 only
  every ``knot``-th period (and the last) has a point, the plant interpolating linearly;
* the plant, when the answer to its newest state has not come by the next tick, applies
  the predicted feed-forward plus the last command's feedback decaying by
  ``horizon.feedback`` per period (``node.horizon.missing_command: horizon``; ``last`` is the
  old rule, ``null`` the valve to null).

:class:`DelayInjector` stalls the controller on purpose (``node.inject_delay`` every
``node.inject_delay_every`` seconds), for tests of exactly this.
"""

import math
import time

from ehservo_ros.core.timing import expand_horizon, HorizonParams
from ehservo_ros.nodes.common import ns_from_stamp, stamp_from_ns
from ehservo_ros.nodes.refmsg import _duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

__all__ = ['HorizonParams', 'DelayInjector', 'encode_horizon', 'decode_horizon']


def encode_horizon(stamp_ns, ff, dt_ns, *, knots=None, joint='axis', msg=None):
    """
    Return the horizon message of ``ff[i]`` for ``stamp + i dt`` (the convention above).

    ``knots`` (periods, :func:`~ehservo_ros.core.timing.horizon_knots`) sends those points
    only; default every period.
    """
    msg = JointTrajectory() if msg is None else msg
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.joint_names = [joint]
    index = range(len(ff)) if knots is None else knots
    msg.points = [JointTrajectoryPoint(effort=[float(ff[i])],
                                       time_from_start=_duration(int(i) * int(dt_ns)))
                  for i in index]
    return msg


def decode_horizon(msg, dt_ns, joint='axis', *, max_periods=1000):
    """
    Return ``(stamp_ns, ff)`` of a horizon message, or ``(stamp_ns, None)`` if invalid.

    ``ff`` has one value per period ``0 .. last point``, linear between the points
    (:func:`~ehservo_ros.core.timing.expand_horizon`). Invalid: another joint, no point, a
    point without exactly one finite effort, a first point not at 0, times not increasing or
    not whole periods of ``dt_ns``, or a last point beyond ``max_periods`` (the largest
    ``horizon.steps``: a message must not make the plant expand a huge array).
    """
    stamp = ns_from_stamp(msg.header.stamp)
    if list(msg.joint_names) != [joint] or not msg.points:
        return stamp, None
    index, values = [], []
    for p in msg.points:
        if len(p.effort) != 1 or not math.isfinite(p.effort[0]):
            return stamp, None
        period, rest = divmod(ns_from_stamp(p.time_from_start), int(dt_ns))
        if rest or (index and period <= index[-1]) or (not index and period != 0) \
                or period > max_periods:
            return stamp, None
        index.append(period)
        values.append(float(p.effort[0]))
    if len(index) == index[-1] + 1:
        return stamp, values
    return stamp, expand_horizon(index, values).tolist()


class DelayInjector:
    """
    Stall the caller for ``delay`` seconds every ``every`` seconds (tests only; 0: never).

    Parameters
    ----------
    delay, every : float
        Stall length and spacing [s].

    """

    def __init__(self, delay=0.0, every=0.0):
        self.delay = float(delay)
        self.every = float(every)
        self.count = 0
        self._next = None

    def maybe_stall(self):
        """Sleep when a stall is due; return whether one was injected."""
        if not (self.delay > 0.0 and self.every > 0.0):
            return False
        now = time.monotonic()
        if self._next is None:
            self._next = now + self.every
            return False
        if now < self._next:
            return False
        self._next = now + self.every
        self.count += 1
        time.sleep(self.delay)
        return True
