"""
controller_node: runs one controller of the core between joint states and valve commands.

Subscribes ``/joint_states`` (``sensor_msgs/JointState``) and ``/reference``
(``trajectory_msgs/JointTrajectory``, :mod:`ehservo_ros.nodes.refmsg`), publishes
``/valve_command`` (``std_msgs/Float64`` [V]). The control law is
``make_controller(ControllerConfig, plant model, dt=...)`` of ``ehservo_ros.core.controllers``,
chosen and tuned by the parameters of config/controller.yaml (``kind``, one group per kind); a
runtime change rebuilds the controller (its internal state restarts) or is refused.

* ``lockstep``: one command per joint state, computed as soon as the joint state of step k
  and the reference stamped with the same t_k are both here (the stamps pair them), and
  published at once; nothing else is published, so the plant receives exactly one command per
  step.
* ``realtime``: with ``node.trigger: state`` (default) a command is computed on every joint
  state from the newest reference; with ``node.trigger: timer`` at a fixed wall-clock rate
  from the newest joint state and reference. An input older than ``node.stale_timeout``
  gives a null command and counts as a stale input; a joint state is judged by its stamp and
  is stale once the plant has nulled the valve (its watchdog after the last horizon's end,
  :func:`~ehservo_ros.core.timing.state_answer`): the states that waited behind a long stall
  or a lost link are answered with null. A joint state late by more than 1.5 periods but not
  stale (a backlog after a short stall) is answered at once by the late-command rule
  (:class:`~ehservo_ros.core.timing.HorizonSender`: what the plant applies meanwhile);
  every ``node.horizon.every``-th command is followed by the horizon of predicted
  feed-forward on ``node.horizon.topic`` (issue 14, docs/realtime.md). A reference batch
  (docs/interface.md, "Reference batches") is applied a sample per period, counted from
  its arrival.

A position-only reference (positions only) is completed by
:class:`~ehservo_ros.nodes.refmsg.PositionOnlyEstimator`.
"""

from dataclasses import dataclass
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticStatus
from ehservo_ros.core.controllers import (bandwidth_factor, ControllerConfig,
                                          limit_bandwidth, make_controller,
                                          REALTIME_BANDWIDTH)
from ehservo_ros.core.governor import GovernorParams, ReferenceGovernor
from ehservo_ros.core.paramspec import nested, param, ParameterError
from ehservo_ros.core.plant import Measurement
from ehservo_ros.core.plant_params import load_plant_params
from ehservo_ros.core.reference import CLOCK_TOLERANCE, reference_time, ReferenceBatch
from ehservo_ros.core.safety import SafetyParams, TripMonitor
from ehservo_ros.core.timing import CommandHorizon, HorizonParams, HorizonSender, state_answer
from ehservo_ros.core.validation import check_joint_sample, check_references, Verdict
from ehservo_ros.nodes.cdr import CdrError, JointStateCodec, trajectory_arrays
from ehservo_ros.nodes.common import (data_qos, LoopNodeParams, MODES, run_node, stamp_from_ns,
                                      step_ns)
from ehservo_ros.nodes.horizon import DelayInjector, encode_horizon
from ehservo_ros.nodes.loopnode import LoopNode
from ehservo_ros.nodes.refmsg import decode_batch, decode_reference, PositionOnlyEstimator
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory

__all__ = ['ControllerNodeParams', 'ControllerNode', 'TRIGGERS', 'main']

TRIGGERS = ('state', 'timer')
# lockstep: wall time a command waits for the plant's reader to match [s] (see _send)
MATCH_TIMEOUT = 2.0


# the longest reference batch taken (periods): the command node's batch_span bound
MAX_BATCH = 1000


@dataclass(frozen=True)
class ControllerNodeParams(LoopNodeParams):
    """Node-level parameters of controller_node (``node.*``)."""

    mode: str = param('lockstep', 'time mode', '-', choices=MODES)
    trigger: str = param('state', 'realtime: compute on each joint state, or on a timer',
                         choices=TRIGGERS)
    plant_file: str = param('', 'plant parameter file of the model the controller is built '
                            'for (plant_node section); empty: the reference plant')
    joint_name: str = param('axis', 'joint to control')
    state_topic: str = param('/joint_states', 'joint state topic')
    reference_topic: str = param('/reference', 'reference topic')
    command_topic: str = param('/valve_command', 'valve command topic')
    stale_timeout: float = param(0.02, 'realtime: inputs older than this give a null '
                                 'command', 's', low=0.0, high=60.0, low_open=True)
    lockstep_ref_timeout: float = param(
        1.0, 'lockstep: a joint state whose reference has not come for this wall time is '
        'answered with a null command (stale reference), and so is every later one until '
        'references return (while no reference publisher is matched, it waits)',
        's', low=0.0, high=3600.0, low_open=True)
    estimator_window: int = param(8, 'samples of the position-only derivative estimator',
                                  '-', low=4, high=1000)
    # issue 14: late commands in real time (core/timing.py)
    reference_time: str = param(
        'stamp', "realtime: the reference of a joint state: 'stamp' (the instant of its stamp "
        'in the batch, as in lockstep; by arrival while the stamps disagree with it by more '
        "than 0.1 s: two clocks) or 'arrival' (the period since the batch arrived)",
        choices=('stamp', 'arrival'))
    realtime_bandwidth: float = param(
        REALTIME_BANDWIDTH, "realtime: the SMC kinds' feedback slowed so that the fastest "
        'root of the sliding surface is at most this (c1 x f^2, c2 and k1 x f; 0: as '
        'configured; PID kinds: as configured): late commands need slower feedback '
        '(docs/realtime.md)', 'rad/s', low=0.0, high=1e6)
    horizon: HorizonParams = nested(HorizonParams, 'real time: the command horizon')
    governor: GovernorParams = nested(GovernorParams, 'real time: the reference governor '
                                      '(a setpoint move re-planned from a stalled axis)')
    inject_delay: float = param(0.0, 'tests: stall the real-time loop this long every '
                                'inject_delay_every (0: never)', 's', low=0.0, high=10.0)
    inject_delay_every: float = param(0.0, 'tests: spacing of the injected stalls', 's',
                                      low=0.0, high=3600.0)


class ControllerNode(LoopNode):
    """The controller as a ROS node; see the module docstring."""

    def __init__(self, **kwargs):
        super().__init__('controller_node', ControllerNodeParams,
                         read_only=('mode', 'trigger', 'plant_file', 'joint_name',
                                    'state_topic', 'reference_topic', 'command_topic',
                                    'horizon.', 'inject_delay', 'realtime_bandwidth',
                                    'reference_time', 'governor.'),
                         **kwargs)
        cfg = self.cfg
        self.model = load_plant_params(cfg.plant_file or None, 'plant_node',
                                       extra_keys=('node',))
        self.dt = self.model.integrator.step
        if cfg.mode == 'realtime':
            self.stats.period = self.dt
        # the current values (frozen dataclasses), replaced when a runtime set is accepted
        self.config = self.bind('config', ControllerConfig, check=self._config_check,
                                on_change=self._config_changed)
        self.safety = self.bind('safety', SafetyParams, prefix='safety.',
                                on_change=lambda new, old: setattr(self.trips, 'params', new))
        self.check_overrides()
        # the following-error trip (CiA 402 window and time-out) lives where r and theta meet
        self.trips = TripMonitor(self.safety)
        self.controller = make_controller(self.law(self.config), self.model, dt=self.dt)
        self.controller.reset()
        self.estimator = PositionOnlyEstimator(self.dt, cfg.estimator_window)
        self.refs = {}
        self.latest_ref = None
        self.latest_ref_wall = None
        # real time: the newest reference as a batch (one sample unless the command node
        # sends batches), applied from its arrival time latest_ref_wall
        self.latest_batch = None
        self.last_ref_ns = None
        # lockstep: the joint state waiting for its reference, and since when (monotonic)
        self.pending = None
        self.pending_since = 0.0
        self.latest_state = None
        self.last_state_ns = None
        self.last_command = None
        self.late_states = 0
        # real time: references sampled by arrival because the stamps disagreed with it
        self.clock_mismatches = 0
        # why the commands are null for want of input: None, 'reference' or 'joint_state'
        self.stale = None
        self.ref_kinds = {}
        # a controller error since the last diagnostics ('' none)
        self.error = ''
        qos = data_qos(cfg.qos_depth)
        self.cmd_pub = self.create_publisher(Float64, cfg.command_topic,
                                             data_qos(cfg.qos_depth, transient_local=True))
        self.create_subscription(JointState, cfg.state_topic, self._on_state, qos, raw=True)
        self.state_codec = JointStateCodec([cfg.joint_name])
        self.ref_sub = self.create_subscription(
            JointTrajectory, cfg.reference_topic, self._on_reference,
            data_qos(cfg.qos_depth, transient_local=True), raw=True)
        self.cmd = Float64()
        # issue 14: the controller's side of the late-command rule, its horizons, and stalls
        # injected for tests (real time only)
        self.sender = HorizonSender(self._predictor(self.config), cfg.horizon.feedback)
        self.horizon_pub = None
        if cfg.mode == 'realtime':
            self.horizon_pub = self.create_publisher(JointTrajectory, cfg.horizon.topic, qos)
        self.injector = DelayInjector(cfg.inject_delay, cfg.inject_delay_every)
        # the reference governor (core/governor.py): real time only, where stalls happen
        self.governor = self.replan_pub = None
        if cfg.mode == 'realtime':
            # counted from 0: a run's completeness check finds the topic whether or not a
            # stall asked for a re-plan
            self.count(cfg.governor.topic, 0)
        if cfg.mode == 'realtime' and cfg.governor.window > 0.0:
            self._check_governor()
            self.governor = ReferenceGovernor(cfg.governor)
            self.replan_pub = self.create_publisher(JointState, cfg.governor.topic, qos)
        if cfg.mode == 'realtime' and cfg.trigger == 'timer':
            self.create_timer(self.dt, self._on_timer, clock=self.steady)
        if cfg.mode == 'lockstep':
            self.create_timer(0.05, self._lockstep_stale_watch, clock=self.steady)
        self.get_logger().info(f'controller_node: {self.config.kind}, {cfg.mode}, '
                               f'period {self.dt * 1e3:g} ms{self._gains_note()}')

    def _check_governor(self):
        """Refuse a governor window at or beyond the following-error trip's window."""
        window, trip = self.cfg.governor.window, self.safety.following_error_window
        if trip > 0.0 and window >= trip:
            raise ParameterError(
                f"parameter 'node.governor.window' = {window!r} is not allowed: it must be "
                f"below 'safety.following_error_window' = {trip!r} (0: no governor)")

    def _gains_note(self):
        """Say how real time changed the gains (empty when it did not)."""
        law = self.law(self.config)
        if law == self.config:
            return ''
        g = law.group()
        return (f'; feedback slowed to {self.cfg.realtime_bandwidth:g} rad/s '
                f'(node.realtime_bandwidth): c1 {g.c1:g}, c2 {g.c2:g}, k1 {g.k1:g}')

    def law(self, config):
        """Return the configuration the control law runs: real time slows the SMC's feedback."""
        if self.cfg.mode != 'realtime':
            return config
        return limit_bandwidth(config, self.cfg.realtime_bandwidth)

    def _predictor(self, config):
        """Return the horizon's predictor for ``config`` (None: no horizons, lockstep)."""
        hz = self.cfg.horizon
        if self.cfg.mode != 'realtime' or hz.steps == 0:
            return None
        return CommandHorizon(self.law(config), self.model, dt=self.dt, steps=hz.steps,
                              every=min(hz.every, hz.steps), knot=hz.knot,
                              tolerance=hz.tolerance)

    def _config_check(self, new, old):
        """Refuse a configuration the controller cannot be built with."""
        try:
            make_controller(self.law(new), self.model, dt=self.dt)
        except (ValueError, TypeError) as exc:
            raise ParameterError(str(exc)) from None

    def _config_changed(self, new, old):
        """Rebuild the controller with the accepted configuration (its state restarts)."""
        controller = make_controller(self.law(new), self.model, dt=self.dt)
        controller.reset()
        self.controller = controller
        # the horizon runs the new control law
        self.sender = HorizonSender(self._predictor(new), self.cfg.horizon.feedback)
        self.get_logger().info(f'controller rebuilt: {new.kind}')

    # -- inputs ------------------------------------------------------------------------------
    def _on_reference(self, msg):
        cfg = self.cfg
        try:
            # raw bytes (the subscription is raw: docs/realtime.md, "The messages as
            # bytes"), read once for both decoders below
            msg = trajectory_arrays(msg)
        except CdrError:
            # points with different numbers of values (or bytes that are no trajectory)
            self.ref_kinds['invalid'] = self.ref_kinds.get('invalid', 0) + 1
            self._reject('reference', Verdict(False, None, 'bad_length'))
            return
        stamp, ref, kind = decode_reference(msg, cfg.joint_name)
        batch = None
        if ref is not None and kind == 'full' and msg.points > 2 and \
                cfg.mode == 'realtime':
            # a batch (docs/interface.md): every sample is judged below, and one bad sample
            # refuses the whole batch
            batch = decode_batch(msg, cfg.joint_name)[1]
            # spaced by this controller's period and at most 1000 of them: a wider spacing
            # or a longer batch would hold one message for longer than the staleness rule
            # means (a 3-point batch 1000 s apart: 1000 s without a reference going stale)
            if batch is not None and (len(batch.refs) > MAX_BATCH
                                      or abs(batch.h - self.dt) > 1e-9):
                batch = None
            kind, ref = ('invalid', None) if batch is None else ('batch', ref)
        self.ref_kinds[kind] = self.ref_kinds.get(kind, 0) + 1
        if ref is None:
            reason = 'wrong_joint' if msg.joint_names != (cfg.joint_name,) \
                else 'bad_length' if msg.points <= 2 else 'bad_batch'
            self._reject('reference', Verdict(False, None, reason))
            return
        if self.last_ref_ns is not None and stamp <= self.last_ref_ns:
            self._reject('reference', Verdict(False, None, 'out_of_order'))
            return
        if kind == 'position':
            ref = self.estimator.update(ref.r)
        if batch is None:
            batch = ReferenceBatch((ref,), self.dt)
        verdict = check_references([(s.r, s.rd, s.rdd, s.rddd) for s in batch.refs])
        if not verdict.accepted:
            self._reject('reference', verdict)
            return
        self.inputs.add(verdict)
        self.latest_batch = batch
        self.last_ref_ns = stamp
        if self.stale == 'reference' and cfg.mode == 'lockstep':
            self._stale_over()
        self.latest_ref = ref
        self.latest_ref_wall = time.monotonic()
        if cfg.mode == 'lockstep':
            self.refs[stamp] = ref
            self._try_lockstep()

    def _on_state(self, msg):
        cfg = self.cfg
        try:
            # raw bytes: a message object cost several times more (nodes/cdr.py)
            msg = self.state_codec.decode(msg)
        except CdrError:
            self._reject('joint state', Verdict(False, None, 'bad_length'))
            return
        stamp = msg.stamp_ns
        verdict = check_joint_sample(
            msg.name, msg.position, msg.velocity, msg.effort, joint=cfg.joint_name,
            stamp_ns=stamp, last_stamp_ns=self.last_state_ns)
        if not verdict.accepted:
            self._reject('joint state', verdict)
            return
        self.inputs.add(verdict)
        self.last_state_ns = stamp
        meas = Measurement(*verdict.value)
        if cfg.mode == 'lockstep':
            if self.pending is not None:
                # a newer state before the reference of the older one: the older is lost.
                # The wait goes on from the older one: a plant stepping in real time (coasting)
                # sends states faster than the time-out, and references that never come must
                # still turn stale (they did not: the restarted controller of issue 12 took
                # 39000 states in silence)
                self.stats.missed_deadlines += 1
            else:
                self.pending_since = time.monotonic()
            self.pending = (stamp, meas)
            self._try_lockstep()
            if self.stale == 'reference' and self.pending is not None:
                # references are gone: answer at once with null, do not wait again
                self._null_answer()
            return
        self.latest_state = (stamp, meas, time.monotonic())
        if cfg.trigger == 'state':
            self.injector.maybe_stall()
            age = (self.get_clock().now().nanoseconds - stamp) * 1e-9
            # the first half of the plant's round trip (the stamp is the plant's wall clock)
            self.stats.latency(age)
            answer = state_answer(
                age, self.dt, stale_timeout=cfg.stale_timeout,
                cmd_timeout_steps=self.safety.cmd_timeout_steps,
                horizon_steps=cfg.horizon.steps if self.sender.predictor else 0)
            if answer == 'stale':
                # behind a stall or a lost link: the plant's watchdog has nulled the valve,
                # and so does the answer (one per state keeps the plant's pairing)
                self.stats.stale_inputs += 1
                self._stale_start('joint_state')
                self.sender.command(0.0)
                self._answer(0.0)
                return
            if answer == 'late' and self.last_command is not None and self.stale is None:
                # a backlog after a hiccup: answer the old state at once, without computing,
                # with what the plant applies meanwhile (the late-command rule)
                self.late_states += 1
                self._answer(self.sender.late())
                return
            self._realtime_command()

    def _answer(self, u):
        """Real time: send ``u`` as the answer to a state, without a control update."""
        self.cmd.data = u
        self._send()

    def _send(self):
        """Publish ``self.cmd``; in lockstep not before the plant's reader has matched."""
        if self.cfg.mode == 'lockstep' and \
                self.cmd_pub.get_subscription_count() == 0:
            # discovery is two-way: a state can arrive before this writer knows the plant's
            # reader, and a command written then is lost (the plant would wait for its
            # resend time-out). Matching runs in the middleware's threads, so waiting here
            # lets it finish.
            deadline = time.monotonic() + MATCH_TIMEOUT
            while self.cmd_pub.get_subscription_count() == 0 and time.monotonic() < deadline:
                time.sleep(0.001)
        self.cmd_pub.publish(self.cmd)
        self.count(self.cfg.command_topic)

    def _reject(self, what, verdict):
        """Count a rejected input by its reason and say so (throttled)."""
        self.inputs.add(verdict)
        self.stats.rejected += 1
        self.get_logger().warning(f'{what} rejected ({verdict.reason})',
                                  throttle_duration_sec=1.0)

    # -- staleness ---------------------------------------------------------------------------
    def _stale_start(self, reason):
        """Enter the stale state: null commands, the control law frozen (not updated)."""
        if self.stale is None:
            self.stale = reason
            self.get_logger().warning(f'stale {reason}: null command until it returns',
                                      throttle_duration_sec=1.0)

    def _stale_over(self):
        """Leave the stale state: restart the control law (no integrator wound up meanwhile)."""
        self.get_logger().info(f'{self.stale} back: controller restarted')
        self.stale = None
        self.controller.reset()
        self.sender.reset()

    def _null_answer(self):
        """Lockstep: answer the pending joint state with a null command (stale reference)."""
        self.pending = None
        self.stats.stale_inputs += 1
        self.cmd.data = 0.0
        self._send()
        self.last_command = 0.0

    def _lockstep_stale_watch(self):
        timeout = self.cfg.lockstep_ref_timeout
        if self.pending is None or time.monotonic() - self.pending_since <= timeout:
            return
        if self.last_ref_ns is None and self.ref_sub.get_publisher_count() == 0:
            # no reference publisher matched yet (seen once in 45 suite runs: a whole run of
            # null commands, every topic complete). Answering null would run the plant through
            # the experiment unsteered; waiting lets the plant resend until it is matched (a
            # matched one's transient history then arrives). A matched publisher that sends
            # nothing for this step (a restart) still goes stale as before.
            self.get_logger().warning('lockstep: no reference publisher on '
                                      f'{self.cfg.reference_topic} yet, waiting '
                                      'for the command node', throttle_duration_sec=5.0)
            return
        self._stale_start('reference')
        self._null_answer()

    # -- lockstep ----------------------------------------------------------------------------
    def _try_lockstep(self):
        if self.pending is None:
            return
        stamp, meas = self.pending
        ref = self.refs.pop(stamp, None)
        if ref is None:
            return
        self.pending = None
        # references of earlier steps will never be used; they were accepted in stamp order
        # only (_on_reference), so they are the first keys: no scan of a long lookahead
        while self.refs:
            first = next(iter(self.refs))
            if first >= stamp:
                break
            del self.refs[first]
        self._command(stamp * 1e-9, meas, ref)

    def reset_fault(self):
        """Clear a latched following-error trip; the control law restarts."""
        fault = self.trips.fault
        self.trips.reset()
        self.controller.reset()
        self.sender.reset()
        if self.governor is not None:
            self.governor.reset()
        return f'cleared {fault.kind}' if fault else 'no fault latched'

    def _command(self, t, meas, ref):
        start = self.stats.tick()
        before = self.trips.fault
        if self.trips.check_following(t, float(ref.r) - float(meas.angle)) is not None:
            if before is None:
                self.get_logger().error(f'trip {self.trips.fault.kind}: '
                                        f'{self.trips.fault.message}; null command (latched, '
                                        'call ~/reset_fault)')
            self.cmd.data = 0.0
            self._send()
            self.last_command = 0.0
            self.stats.computed(start)
            return
        try:
            u = float(self.controller.update(t, meas, ref))
        except (ArithmeticError, ValueError, TypeError) as exc:
            # a failing control law must not kill the loop: null command, reported
            self.get_logger().error(f'controller update failed: {exc!r}; null command',
                                    throttle_duration_sec=1.0)
            self.error = f'controller error: {exc!r}'
            u = float('nan')
        if not math.isfinite(u):
            self.stats.rejected += 1
            u = 0.0
        self.cmd.data = u
        self._send()
        self.last_command = u
        self.stats.computed(start)

    # -- real time ---------------------------------------------------------------------------
    def _realtime_command(self):
        if self.latest_state is None:
            return
        timeout = self.cfg.stale_timeout
        stamp, meas, arrived = self.latest_state
        now = time.monotonic()
        batch = self.latest_batch
        if batch is None or batch.stale(now - self.latest_ref_wall, timeout) or \
                now - arrived > timeout:
            self.stats.stale_inputs += 1
            if self.latest_ref is not None:
                self._stale_start('joint_state' if now - arrived > timeout else 'reference')
            self.sender.command(0.0)
            self._answer(0.0)
            return
        if self.stale is not None:
            self._stale_over()
        tau = self._batch_time(stamp, now - self.latest_ref_wall)
        ref = batch.sample(tau) if self.cfg.reference_time == 'stamp' else batch.at(tau)
        self._command(stamp * 1e-9, meas, ref)
        self.sender.command(self.last_command)
        if self.governor is not None and self.trips.fault is None:
            self._govern(stamp, meas, ref)
        if self.trips.fault is None:
            predictor = self.sender.predictor
            # the horizon on the batch's own future, extrapolated only beyond it
            future = batch.ahead(tau, predictor.steps + 1) if predictor is not None and \
                predictor.due(self.sender.index) else None
            ff = self.sender.predict(stamp * 1e-9, ref, future)
            if ff is not None:
                self.horizon_pub.publish(encode_horizon(
                    stamp, ff, step_ns(self.dt), knots=self.sender.predictor.knots,
                    joint=self.cfg.joint_name, raw=True))
                self.count(self.cfg.horizon.topic)

    def _govern(self, stamp, meas, ref):
        """Ask the command node to re-plan from the axis when the governor says so."""
        error = float(ref.r) - float(meas.angle)
        if not self.governor.due(stamp * 1e-9, error):
            return
        msg = JointState()
        msg.header.stamp = stamp_from_ns(stamp)
        msg.name = [self.cfg.joint_name]
        msg.position = [float(meas.angle)]
        msg.velocity = [float(meas.speed)]
        msg.effort = [float(meas.torque)]
        self.replan_pub.publish(msg)
        self.count(self.cfg.governor.topic)
        self.get_logger().warning(
            f'following error {error:.4f} rad beyond node.governor.window '
            f'{self.cfg.governor.window:g} rad (a stall?): re-plan asked from the axis at '
            f'{float(meas.angle):.4f} rad, {float(meas.speed):.3f} rad/s')

    def _batch_time(self, stamp, since_arrival):
        """Return when, after the newest batch's first instant, the state stamped ``stamp`` is."""
        if self.cfg.reference_time == 'arrival':
            # the period it is now, counted from the batch's arrival
            return since_arrival
        tau, on_stamps = reference_time(stamp, self.last_ref_ns, since_arrival)
        if not on_stamps:
            # two clocks (another computer's, not synchronised) or a long stall
            self.clock_mismatches += 1
            self.get_logger().warning(
                f'reference time: the stamps of joint state and reference disagree with its '
                f'arrival by more than {CLOCK_TOLERANCE:g} s (two clocks?): sampled by '
                'arrival', throttle_duration_sec=5.0)
        return tau

    def _on_timer(self):
        self._realtime_command()

    def status(self, s):
        """Report the controller, its inputs, a pending state, trips and staleness."""
        s.extra['controller'] = self.config.kind
        # the factor real time slowed the SMC's feedback by (1: as configured)
        s.extra['bandwidth_factor'] = 1.0 if self.cfg.mode != 'realtime' else \
            bandwidth_factor(self.config, self.cfg.realtime_bandwidth)
        for key, value in self.ref_kinds.items():
            s.extra[f'reference_{key}'] = value
        s.extra['pending_references'] = len(self.refs)
        s.extra['late_states'] = self.late_states
        s.extra['reference_clock_mismatches'] = self.clock_mismatches
        # plant time of the newest joint state taken: what a status says holds from there on
        s.extra['state_t_s'] = '' if self.last_state_ns is None else self.last_state_ns * 1e-9
        s.extra['injected_delays'] = self.injector.count
        s.extra['replans_asked'] = 0 if self.governor is None else self.governor.count
        s.message, self.error = self.error, ''
        if self.pending is not None and time.monotonic() - self.pending_since > 1.0:
            s.message = (f'lockstep: joint state t = {self.pending[0] * 1e-9:.6f} s waits for '
                         'its reference')
            self.get_logger().warning(s.message, throttle_duration_sec=5.0)
        s.extra['fault'] = self.trips.fault.kind if self.trips.fault else 'none'
        s.extra['fault_time_s'] = self.trips.fault.time if self.trips.fault else ''
        s.extra['stale'] = self.stale or 'none'
        s.level = DiagnosticStatus.ERROR if self.trips.fault else DiagnosticStatus.OK
        if self.trips.fault:
            s.message = f'FAULT {self.trips.fault.kind}: {self.trips.fault.message}'
        elif self.stale is not None:
            s.level = DiagnosticStatus.WARN
            s.message = f'stale {self.stale}: null command'
        if not s.message:
            s.message = f'{self.config.kind} running'


def main(args=None):
    """Run controller_node (``ros2 run ehservo_ros controller_node --ros-args ...``)."""
    return run_node('controller_node', ControllerNode, args)


if __name__ == '__main__':
    sys.exit(main())
