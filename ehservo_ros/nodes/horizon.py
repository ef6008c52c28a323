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

import time

from ehservo_ros.core.timing import expand_horizon, HorizonParams
from ehservo_ros.nodes.cdr import CdrError, encode_trajectory, trajectory_arrays
from ehservo_ros.nodes.refmsg import as_message
import numpy as np

__all__ = ['HorizonParams', 'DelayInjector', 'encode_horizon', 'decode_horizon']


def encode_horizon(stamp_ns, ff, dt_ns, *, knots=None, joint='axis', raw=False):
    """
    Return the horizon message of ``ff[i]`` for ``stamp + i dt`` (the convention above).

    ``knots`` (periods, :func:`~ehservo_ros.core.timing.horizon_knots`) sends those points
    only; default every period. ``raw``: the serialised message (``bytes``, what the
    controller publishes) instead of a message object.
    """
    ff = np.asarray(ff, dtype=float)
    index = np.arange(ff.size) if knots is None else np.asarray(knots, dtype=np.int64)
    return as_message(encode_trajectory(stamp_ns, [joint], time_ns=index * int(dt_ns),
                                        effort=ff[index]), raw)


def decode_horizon(msg, dt_ns, joint='axis', *, max_periods=1000):
    """
    Return ``(stamp_ns, ff)`` of a horizon message, or ``(stamp_ns, None)`` if invalid.

    ``msg`` is a message, its serialised bytes or :class:`~ehservo_ros.nodes.cdr.
    TrajectoryArrays`. ``ff`` has one value per period ``0 .. last point``, linear between
    the points (:func:`~ehservo_ros.core.timing.expand_horizon`). Invalid: another joint,
    no point, points without exactly one finite effort each, a first point not at 0, times
    not increasing or not whole periods of ``dt_ns``, a last point beyond ``max_periods``
    (the largest ``horizon.steps``: a message must not make the plant expand a huge
    array), or points with different numbers of values or bytes that are not a trajectory
    (then ``stamp_ns`` is None too).
    """
    try:
        t = trajectory_arrays(msg)
    except CdrError:
        return None, None
    stamp = t.stamp_ns
    if t.joint_names != (joint,) or not t.points or t.effort.shape[1] != 1:
        return stamp, None
    values = t.effort[:, 0]
    index, rest = np.divmod(t.time_ns, int(dt_ns))
    if not np.all(np.isfinite(values)) or np.any(rest) or index[0] != 0 \
            or np.any(np.diff(index) <= 0) or index[-1] > max_periods:
        return stamp, None
    if len(index) == index[-1] + 1:
        return stamp, values.tolist()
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
