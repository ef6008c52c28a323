"""
Late commands in real time: the command horizon between controller and plant (issue 14).

The rule is :class:`ehservo_ros.core.timing.MissingCommandRule` (chosen by measurement,
docs/realtime.md); this module only carries it over ROS:

* the controller, after every ``horizon.every``-th command, publishes the feed-forward it
  predicts for the next ``horizon.steps`` periods (:class:`~ehservo_ros.core.timing.
  CommandHorizon`) as a ``trajectory_msgs/JointTrajectory`` on ``horizon.topic``
  (convention: docs/interface.md, "Command horizon"): ``header.stamp`` = the stamp of the
  joint state it follows, ``joint_names = [joint]``, ``points[i].time_from_start = i * dt``
  and ``points[i].effort = [ff_i]`` [V], i = 0 .. steps;
* the plant, when the answer to its newest state has not come by the next tick, applies
  the predicted feed-forward plus the last command's feedback decaying by
  ``horizon.feedback`` per period (``node.horizon.missing_command: horizon``; ``last`` is the
  old rule, ``null`` the valve to null);
* the controller answers a backlog of old states (after a stall) with the same rule over
  its own commands, not with its last command.

:class:`DelayInjector` stalls the controller on purpose (``node.inject_delay`` every
``node.inject_delay_every`` seconds), for tests of exactly this.
"""

from dataclasses import dataclass
import math
import time

from ehservo_ros.core.paramspec import param
from ehservo_ros.core.timing import CommandHorizon, HOLD_RULES, MissingCommandRule
from ehservo_ros.nodes.common import ns_from_stamp, stamp_from_ns
from ehservo_ros.nodes.refmsg import _duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

__all__ = ['HorizonParams', 'ControllerHorizon', 'PlantHorizon', 'DelayInjector',
           'encode_horizon', 'decode_horizon']


@dataclass(frozen=True)
class HorizonParams:
    """The command horizon of real time (``node.horizon.*`` of controller and plant)."""

    steps: int = param(50, 'real time: periods of predicted feed-forward the controller '
                       'sends (0: none; the plant then holds the last command)', 'steps',
                       low=0, high=1000)
    every: int = param(5, 'real time: periods between two horizons', 'steps', low=1,
                       high=1000)
    topic: str = param('/valve_command_horizon', 'horizon topic '
                       '(trajectory_msgs/JointTrajectory, effort [V])')
    feedback: float = param(0.5, "decay per missing period of the last command's feedback",
                            '-', low=0.0, high=1.0)
    missing_command: str = param('horizon', 'plant, real time: the command over a period '
                                 'whose answer is late (horizon: predicted feed-forward plus '
                                 'decaying feedback; last: hold the last; null: 0 V)',
                                 choices=HOLD_RULES)


def encode_horizon(stamp_ns, ff, dt_ns, *, joint='axis', msg=None):
    """Return the horizon message of ``ff[i]`` for ``stamp + i dt`` (the convention above)."""
    msg = JointTrajectory() if msg is None else msg
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.joint_names = [joint]
    msg.points = [JointTrajectoryPoint(effort=[float(value)],
                                       time_from_start=_duration(i * int(dt_ns)))
                  for i, value in enumerate(ff)]
    return msg


def decode_horizon(msg, joint='axis'):
    """Return ``(stamp_ns, ff)`` of a horizon message, or ``(stamp_ns, None)`` if invalid."""
    stamp = ns_from_stamp(msg.header.stamp)
    if list(msg.joint_names) != [joint] or not msg.points:
        return stamp, None
    ff = []
    for p in msg.points:
        if len(p.effort) != 1 or not math.isfinite(p.effort[0]):
            return stamp, None
        ff.append(float(p.effort[0]))
    return stamp, ff


class ControllerHorizon:
    """
    The controller's side: number the states, keep the rule, publish the horizon.

    Parameters
    ----------
    node : rclpy.node.Node
        The controller node (publisher owner).
    params : HorizonParams
        ``node.horizon``.
    config : ControllerConfig
        The controller's configuration (the horizon runs a second instance of it).
    model : PlantParams
        The controller's model.
    dt : float
        Control period [s].
    qos : rclpy.qos.QoSProfile
        QoS of the horizon topic.
    joint : str
        Joint name.

    """

    def __init__(self, node, params, config, model, dt, qos, joint='axis'):
        self.params = params
        self.joint = joint
        self.dt_ns = int(round(dt * 1e9))
        self.index = -1
        self.rule = MissingCommandRule('horizon' if params.steps else 'last', params.feedback)
        self.predictor = None
        if params.steps:
            self.predictor = CommandHorizon(config, model, dt=dt, steps=params.steps,
                                            every=min(params.every, params.steps))
        self.pub = node.create_publisher(JointTrajectory, params.topic, qos)
        self.msg = JointTrajectory()

    def rebuild(self, config, model, dt):
        """Follow a controller change (the prediction runs the new control law)."""
        if self.params.steps:
            self.predictor = CommandHorizon(config, model, dt=dt, steps=self.params.steps,
                                            every=min(self.params.every, self.params.steps))

    def backlog(self):
        """Answer an old state of a backlog: the late-command rule over the own commands."""
        self.index += 1
        return float(self.rule.missing(self.index))

    def sent(self, stamp_ns, t, ref, u):
        """Record the command ``u`` sent for the state stamped ``stamp_ns``; maybe publish."""
        self.index += 1
        self.rule.command(self.index, u)
        if self.predictor is None or not self.predictor.due(self.index):
            return
        ff = self.predictor.predict(self.index, t, ref)
        self.rule.set_horizon(self.index, ff)
        self.pub.publish(encode_horizon(stamp_ns, ff, self.dt_ns, joint=self.joint,
                                        msg=self.msg))


class PlantHorizon:
    """
    The plant's side: which step each state was, horizons by stamp, the missing command.

    Parameters
    ----------
    node : rclpy.node.Node
        The plant node (subscription owner).
    params : HorizonParams
        ``node.horizon``.
    qos : rclpy.qos.QoSProfile
        QoS of the horizon topic.
    joint : str
        Joint name.
    reject : callable
        Called with a reason for an invalid horizon message.

    """

    def __init__(self, node, params, qos, joint='axis', reject=None):
        self.rule = MissingCommandRule(params.missing_command, params.feedback)
        self.joint = joint
        self.reject = reject
        self.steps_of = {}
        self.received = 0
        self.rejected = 0
        self.sub = node.create_subscription(JointTrajectory, params.topic, self._on_horizon,
                                            qos)

    def published(self, stamp_ns, k):
        """Record that the state of step ``k`` went out stamped ``stamp_ns``."""
        self.steps_of[stamp_ns] = k
        if len(self.steps_of) > 2000:
            for old in list(self.steps_of)[:1000]:
                del self.steps_of[old]

    def _on_horizon(self, msg):
        stamp, ff = decode_horizon(msg, self.joint)
        k = self.steps_of.get(stamp)
        if ff is None or k is None:
            self.rejected += 1
            if self.reject is not None:
                self.reject('invalid horizon' if ff is None else 'horizon for an unknown state')
            return
        self.received += 1
        self.rule.set_horizon(k, ff)

    def answered(self, k, u):
        """Record the command ``u`` that answers the state of step ``k``."""
        self.rule.command(k, u)

    def missing(self, k, watchdog):
        """Return the command over period ``k`` whose answer is late (feeds ``watchdog``)."""
        if self.rule.covers(k):
            # a prediction is a command: the watchdog counts from the horizon's end
            watchdog.feed()
        return float(self.rule.missing(k))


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
