"""
command_node: publishes the reference the controller tracks.

The reference is one of the core's signals (``profile`` = a name of
:data:`ehservo_ros.core.signals.SIGNALS`, its parameters under ``<profile>.``), or, with
``profile: setpoint``, target angles received on ``/setpoint`` (``std_msgs/Float64`` [rad])
shaped by :class:`~ehservo_ros.core.signals.SetpointShaper` within the limits under
``setpoint.``. Profile and parameters can be changed at run time (``set_parameters``); a change
restarts the signal's own clock at the next step not yet published, so every signal starts at
its t = 0.

The message is a ``trajectory_msgs/JointTrajectory`` (:mod:`ehservo_ros.nodes.refmsg`).

* ``lockstep``: on every ``/clock`` tick t_k (and before the first one as at k = 0: the plant
  starts at step 0) the node makes sure the references up to step k + ``node.lookahead`` are
  published (signals are known ahead; the controller then never waits for the reference).
  Stamps are k * step exactly. A setpoint therefore acts ``lookahead`` steps after it
  arrives (1 step = ``node.step``). The plant sends /clock at every
  ``node.lockstep.clock_every``-th step (10), so ``lookahead`` must be at least that; a
  larger jump is logged once.
* ``realtime``: a wall-clock timer publishes the reference from the current time, stamped
  with the wall clock. With ``node.batch`` = 1, at every period, the reference of that
  period. With ``node.batch`` = B > 1 (the default, 10), every B periods, a batch of the
  next ``node.batch_span`` periods (docs/interface.md, "Reference batches"): one message
  where there were B, which is most of this node's CPU and a share of the controller's and
  the recorder's (docs/realtime.md, "Reference batches"). The setpoint shaper is stepped
  for the B periods of the batch; the rest of the span is its prediction (a copy of it),
  replaced by the next batch. A target received meanwhile is taken by the next batch. A
  position-only reference (``node.position_only``) is one sample per period.
"""

import copy
from dataclasses import dataclass, is_dataclass
import sys
import time

from ehservo_ros.core import signals as core_signals
from ehservo_ros.core.experiment import PROFILES, SETPOINT
from ehservo_ros.core.lockstep import references_due
from ehservo_ros.core.paramspec import param, ParameterError
from ehservo_ros.core.validation import check_joint_sample, check_setpoint, Verdict
from ehservo_ros.nodes.common import (data_qos, LoopNodeParams, MODES, ns_from_stamp, run_node,
                                      step_ns)
from ehservo_ros.nodes.loopnode import LoopNode
from ehservo_ros.nodes.refmsg import encode_batch, encode_reference, PREVIEWS
import numpy as np
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory

__all__ = ['CommandNodeParams', 'ProfileParams', 'SetpointParams', 'CommandNode',
           'signal_classes', 'main']


def signal_classes():
    """Return ``{profile: dataclass}`` for every signal of the core."""
    out = {}
    for name in core_signals.__all__:
        obj = getattr(core_signals, name)
        if isinstance(obj, type) and is_dataclass(obj) and \
                getattr(obj, 'name', None) in core_signals.SIGNALS:
            out[obj.name] = obj
    return out


@dataclass(frozen=True)
class ProfileParams:
    """Which reference is published."""

    profile: str = param('sine', 'reference profile (a core signal, or setpoint for '
                         '/setpoint targets)', choices=PROFILES)


@dataclass(frozen=True)
class SetpointParams:
    """Limits of the setpoint shaper (profile ``setpoint``)."""

    max_speed: float = param(1.0, 'speed limit of the shaped reference', 'rad/s',
                             low=0.0, high=1e3, low_open=True)
    max_accel: float = param(20.0, 'acceleration limit of the shaped reference', 'rad/s^2',
                             low=0.0, high=1e6, low_open=True)
    max_jerk: float = param(1000.0, 'jerk limit of the shaped reference', 'rad/s^3',
                            low=0.0, high=1e9, low_open=True)
    initial: float = param(0.0, 'angle the shaper starts from', 'rad', low=-1e6, high=1e6)
    max_abs_target: float = param(1e3, 'targets beyond this magnitude are rejected as absurd',
                                  'rad', low=0.0, high=1e9, low_open=True)


@dataclass(frozen=True)
class CommandNodeParams(LoopNodeParams):
    """Node-level parameters of command_node (``node.*``)."""

    mode: str = param('lockstep', 'time mode', '-', choices=MODES)
    step: float = param(1.0e-3, 'reference period = the plant step', 's', low=1e-6, high=1.0)
    lookahead: int = param(50, 'lockstep: steps published ahead of /clock', 'steps',
                           low=0, high=100000)
    preview: str = param('taylor', 'second trajectory point: third-order expansion (exact '
                         'jerk) or the sampled signal', choices=PREVIEWS)
    position_only: bool = param(False, 'publish positions only (a position-only host)')
    joint_name: str = param('axis', 'joint name in the reference')
    reference_topic: str = param('/reference', 'reference topic (trajectory_msgs/'
                                 'JointTrajectory)')
    setpoint_topic: str = param('/setpoint', 'target angle topic (std_msgs/Float64, rad)')
    replan_topic: str = param('/reference_replan', 'realtime: re-plan requests of the '
                              "controller's reference governor (sensor_msgs/JointState: the "
                              'setpoint move restarts from that axis state)')
    wait_subscribers: int = param(1, 'subscriptions on the reference topic required before '
                                  'the first reference is published', '-', low=0, high=100)
    batch: int = param(10, 'realtime: publish every batch periods the references of the next '
                       'batch_span periods in one message (1: one reference per period; a '
                       'position-only reference is always one per period)',
                       'periods', low=1, high=1000)
    batch_span: int = param(30, 'realtime: periods one batch covers (>= batch; the controller '
                            'holds a batch until it runs out, and at least its stale_timeout)',
                            'periods', low=1, high=1000)

    def check(self, prefix=''):
        """Refuse a span shorter than the batch."""
        super().check(prefix)
        if self.batch_span < self.batch:
            raise ParameterError(f"parameter '{prefix}batch_span' = {self.batch_span!r} is not "
                                 f"allowed: it must be >= '{prefix}batch' = {self.batch!r}")

    @property
    def periods_per_message(self) -> int:
        """Periods one real-time message covers: ``batch``, 1 for a position-only host."""
        return 1 if self.position_only else self.batch


class CommandNode(LoopNode):
    """The reference generator as a ROS node; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__('command_node', CommandNodeParams,
                         read_only=('mode', 'step', 'joint_name', 'reference_topic',
                                    'setpoint_topic', 'position_only', 'batch', 'batch_span',
                                    'replan_topic'),
                         period=lambda cfg: 0.0 if cfg.mode == 'lockstep'
                         else cfg.step * cfg.periods_per_message,
                         **kwargs)
        # the current values (frozen dataclasses), replaced when a runtime set is accepted
        self.profile = self.bind('profile', ProfileParams, check=self._check,
                                 on_change=self._changed)
        self.setpoint_params = self.bind('setpoint_params', SetpointParams, prefix='setpoint.',
                                         check=self._check, on_change=self._changed)
        # {profile: its signal's parameters}
        self.signal_params = {}
        for name, cls in signal_classes().items():
            self.bind('signal_params', cls, key=name, prefix=f'{name}.', check=self._check,
                      on_change=self._changed)
        self.check_overrides()
        cfg = self.cfg
        self.dt = cfg.step
        self.dt_ns = step_ns(cfg.step)
        self.next_k = 0
        self.clock_k = None
        self._gap_warned = False
        self._gate_logged = 0.0
        self.last_ref = None
        self.origin_k = 0
        self.restart = True
        self.target = None
        # re-plan requests taken (a setpoint move restarted) and ignored (a signal)
        self.replans = {'taken': 0, 'ignored': 0}
        self.last_replan_ns = None
        # real time: the wall time of the first reference [ns]
        self.t0_ns = None
        self.ref_pub = self.create_publisher(JointTrajectory, cfg.reference_topic,
                                             data_qos(cfg.qos_depth, transient_local=True))
        self.create_subscription(Float64, cfg.setpoint_topic, self._on_setpoint,
                                 data_qos(cfg.qos_depth))
        # (profile, source) of the reference being published
        self._active = self._build()
        if cfg.mode == 'lockstep':
            self.create_subscription(ClockMsg, '/clock', self._on_clock,
                                     data_qos(cfg.qos_depth))
            self.create_timer(0.02, self._flush, clock=self.steady)
        else:
            self.create_timer(cfg.step * cfg.periods_per_message, self._realtime_tick,
                              clock=self.steady)
            # the reference governor (core/governor.py): real time only, where stalls happen
            self.create_subscription(JointState, cfg.replan_topic, self._on_replan,
                                     data_qos(cfg.qos_depth))
        self.get_logger().info(f'command_node: {cfg.mode}, profile '
                               f'{self.profile.profile!r} on {cfg.reference_topic}')

    # -- reference source --------------------------------------------------------------------
    def _build(self, profile=None, setpoint=None):
        """Build the active source from the current (or given) parameters."""
        profile = self.profile.profile if profile is None else profile
        sp = self.setpoint_params if setpoint is None else setpoint
        if profile == SETPOINT:
            shaper = core_signals.SetpointShaper(sp.max_speed, sp.max_accel, sp.max_jerk,
                                                 self.dt)
            r0 = sp.initial if self.last_ref is None else float(self.last_ref.r)
            shaper.reset(r0)
            if self.target is not None:
                shaper.set_target(self.target)
            return profile, shaper
        return profile, self.signal_params[profile]

    def _check(self, new, old):
        """Validate a runtime change by building the new source (refused if it cannot be)."""
        active = self.profile.profile
        try:
            if isinstance(new, ProfileParams):
                self._build(new.profile)
            elif isinstance(new, SetpointParams):
                self._build(active, new)
        except (ValueError, TypeError) as exc:
            raise ParameterError(str(exc)) from None

    def _changed(self, new, old):
        """Apply an accepted change: the source is rebuilt at the next step when it matters."""
        active = self.profile.profile
        if isinstance(new, ProfileParams):
            self.restart = new.profile != old.profile or self.restart
        elif isinstance(new, SetpointParams):
            self.restart = self.restart or active == SETPOINT
        elif getattr(new, 'name', None) == active:
            self.restart = True

    def _source(self):
        if self.restart:
            self.restart = False
            self._active = self._build()
            self.origin_k = self.next_k
        return self._active

    def _reference(self, k):
        """Return the reference of step k (sources are stepped once per published step)."""
        profile, source = self._source()
        if profile == SETPOINT:
            return source.step(), None
        t = (k - self.origin_k) * self.dt
        ref = source.evaluate(t)
        preview = None
        if self.cfg.preview == 'sampled':
            nxt = source.evaluate(t + self.dt)
            preview = (nxt.r, nxt.rd, nxt.rdd)
        return ref, preview

    def _publish(self, k, stamp_ns):
        cfg = self.cfg
        start = time.perf_counter()
        self.stats.tick(start)
        ref, preview = self._reference(k)
        self.last_ref = ref
        self.ref_pub.publish(encode_reference(
            stamp_ns, ref, joint=cfg.joint_name, horizon_ns=self.dt_ns, preview=preview,
            position_only=cfg.position_only, raw=True))
        self.count(cfg.reference_topic)
        self.stats.computed(start)

    def _batch(self, k):
        """Return ``(r, rd, rdd)`` arrays of steps k .. k + batch_span (real-time batches)."""
        cfg = self.cfg
        profile, source = self._source()
        n = cfg.batch_span + 1
        if profile == SETPOINT:
            # the batch's own periods step the shaper; the rest is a copy's prediction, which
            # the next batch replaces (with a target received meanwhile)
            refs = [source.step() for _ in range(cfg.batch)]
            ahead = copy.deepcopy(source)
            refs += [ahead.step() for _ in range(n - cfg.batch)]
            self.last_ref = refs[cfg.batch - 1]
            return tuple(np.array([getattr(x, f) for x in refs], dtype=float)
                         for f in ('r', 'rd', 'rdd'))
        t = (k - self.origin_k + np.arange(n)) * self.dt
        ref = source.evaluate(t)
        self.last_ref = source.evaluate(t[cfg.batch - 1])
        return tuple(np.broadcast_to(np.asarray(v, dtype=float), t.shape)
                     for v in (ref.r, ref.rd, ref.rdd))

    def _publish_batch(self, k, stamp_ns):
        cfg = self.cfg
        start = time.perf_counter()
        self.stats.tick(start)
        r, rd, rdd = self._batch(k)
        self.ref_pub.publish(encode_batch(stamp_ns, r, rd, rdd, joint=cfg.joint_name,
                                          step_ns=self.dt_ns, raw=True))
        self.count(cfg.reference_topic)
        self.stats.computed(start)

    # -- inputs ------------------------------------------------------------------------------
    def _on_setpoint(self, msg):
        target = msg.data
        limit = self.setpoint_params.max_abs_target
        verdict = self.inputs.add(check_setpoint(target, max_abs=limit))
        if not verdict.accepted:
            self.stats.rejected += 1
            self.get_logger().warning(f'setpoint {target!r} rejected ({verdict.reason}): '
                                      f'allowed finite, |value| <= {limit:g} rad',
                                      throttle_duration_sec=1.0)
            return
        self.target = verdict.value
        profile, source = self._active
        if profile == SETPOINT:
            source.set_target(self.target)
        self.get_logger().info(f'setpoint {self.target:g} rad')

    def _on_replan(self, msg):
        """Restart a setpoint move from the axis state a stalled loop left it at."""
        stamp = ns_from_stamp(msg.header.stamp)
        # the angle bounded as a target is: a re-plan must not move the reference where
        # no setpoint may go
        verdict = check_joint_sample(msg.name, msg.position, msg.velocity, msg.effort,
                                     joint=self.cfg.joint_name, stamp_ns=stamp,
                                     last_stamp_ns=self.last_replan_ns,
                                     max_abs_position=self.setpoint_params.max_abs_target)
        if not verdict.accepted:
            self.inputs.add(verdict)
            self.stats.rejected += 1
            self.get_logger().warning(f're-plan request rejected ({verdict.reason})',
                                      throttle_duration_sec=1.0)
            return
        self.inputs.add(verdict)
        self.last_replan_ns = stamp
        angle, speed, _ = verdict.value
        profile, source = self._active
        if profile != SETPOINT:
            # a signal has no move to re-plan: the following-error trip stays the rule
            self.replans['ignored'] += 1
            self.get_logger().warning(f're-plan request ignored: profile {profile!r} is a '
                                      'signal', throttle_duration_sec=5.0)
            return
        source.resync(angle, speed)
        self.replans['taken'] += 1
        self.get_logger().warning(f'setpoint move re-planned from the axis at {angle:.4f} rad, '
                                  f'{speed:.3f} rad/s (a stalled loop; target '
                                  f'{source.target:g} rad)')

    def _on_clock(self, msg):
        k = ns_from_stamp(msg.clock) // self.dt_ns
        if self.clock_k is not None and k < self.clock_k:
            # time never runs back: what was published stays, nothing is republished
            self.inputs.add(Verdict(False, None, 'out_of_order'))
            self.get_logger().warning(f'/clock went back to step {k} from {self.clock_k}: '
                                      'ignored', throttle_duration_sec=1.0)
            return
        lookahead = self.cfg.lookahead
        gap = 0 if self.clock_k is None else k - self.clock_k
        if gap > lookahead and not self._gap_warned:
            # the plant's /clock comes every node.lockstep.clock_every steps: with fewer
            # references ahead the controller runs out of them and waits (stale reference)
            self._gap_warned = True
            self.get_logger().warning(
                f'/clock advanced {gap} steps at once, more than node.lookahead = {lookahead}: '
                'raise node.lookahead to at least the plant node.lockstep.clock_every')
        self.clock_k = k
        self._flush()

    def _flush(self):
        """Lockstep: publish every reference up to clock step + lookahead."""
        cfg = self.cfg
        if self.ref_pub.get_subscription_count() < cfg.wait_subscribers:
            now = time.monotonic()
            if now - self._gate_logged > 5.0:
                self._gate_logged = now
                self.get_logger().info(
                    f'waiting for {cfg.wait_subscribers} subscriptions on the reference topic '
                    f'(have {self.ref_pub.get_subscription_count()})')
            return
        # before the first /clock: the plant starts at step 0, so the references of the first
        # steps are ready (transient-local) even when this reader missed /clock 0
        for k in references_due(self.next_k, self.clock_k, cfg.lookahead):
            self._publish(k, k * self.dt_ns)
            self.next_k = k + 1

    def _realtime_tick(self):
        now = self.get_clock().now().nanoseconds
        cfg = self.cfg
        if self.ref_pub.get_subscription_count() < cfg.wait_subscribers:
            return
        if self.t0_ns is None:
            self.t0_ns = now
        # the step index follows the wall clock, so a late tick does not slow the signal
        k = max(self.next_k, (now - self.t0_ns) // self.dt_ns)
        if cfg.periods_per_message == 1:
            self._publish(k, now)
        else:
            self._publish_batch(k, now)
        self.next_k = k + cfg.periods_per_message

    def status(self, s):
        """Report the references published and the profile."""
        s.extra['published'] = self.next_k
        s.extra['profile'] = self.profile.profile
        s.extra['replans'] = self.replans['taken']
        s.extra['replans_ignored'] = self.replans['ignored']
        s.message = f'profile {self.profile.profile}'


def main(args=None):
    """Run command_node (``ros2 run ehservo_ros command_node --ros-args --params-file ...``)."""
    return run_node('command_node', CommandNode, args)


if __name__ == '__main__':
    sys.exit(main())
