"""
plant_node: the simulated reference plant, owner of ``/clock`` in lockstep.

Subscribes the valve command (``std_msgs/Float64`` [V]) and publishes
``sensor_msgs/JointState`` (angle [rad], speed [rad/s], hydraulic torque ``D_m p_L`` [N*m] in
``effort``; ``header.stamp`` = plant time). The physics is
:class:`~ehservo_ros.core.plant.PlantSimulator`; this node only moves messages.

Two modes (``node.mode``):

* ``lockstep``: the plant publishes the state of step k, then waits for exactly one command;
  when it arrives it advances one control period and publishes step k + 1. ``/clock`` = t_k
  goes out after the state at every ``node.lockstep.clock_every``-th step (and at step 0, at
  ``stop_time`` and with every resend): each /clock message wakes every sim-time node, so
  fewer of them leave more of the machine to the loop (benchmarks/lockstep.py). Before
  step 0 it waits until ``node.wait_subscribers`` subscriptions listen on the state topic and a
  publisher is on the command topic, so nothing is lost at start-up.
* ``realtime``: a wall-clock timer at ``1 / integrator.step`` steps the plant with the last
  command held; a command that has not arrived by the next tick is a missed deadline.

Parameters: every field of ``PlantParams`` (config/plant.yaml) and of :class:`PlantNodeParams`
under ``node.``.
"""

from dataclasses import dataclass
import json
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from ehservo_ros.core.paramspec import nested, param
from ehservo_ros.core.plant import PlantSimulator
from ehservo_ros.core.plant_model import OMEGA, P_L, THETA, XV
from ehservo_ros.core.plant_params import PlantParams
from ehservo_ros.core.safety import CommandWatchdog, SafetyParams, TripMonitor
from ehservo_ros.core.validation import check_command, InputCounters
from ehservo_ros.nodes.common import (data_qos, LOOP_READ_ONLY, LoopNodeParams, MODES,
                                      run_node, stamp_from_ns, step_ns)
from ehservo_ros.nodes.horizon import HorizonParams, PlantHorizon
from ehservo_ros.nodes.loopstats import AnswerTracker, diagnostics_array, LoopStats
from ehservo_ros.nodes.paramsupport import check_unknown_overrides, ParamBinding
import rclpy
from rclpy.clock import Clock, ClockType
import rclpy.duration
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

__all__ = ['LockstepParams', 'PlantNodeParams', 'PlantNode', 'main']


@dataclass(frozen=True)
class LockstepParams:
    """Start-up gate of the lockstep handshake."""

    wait_subscribers: int = param(1, 'subscriptions on the state topic required before step 0',
                                  '-', low=0, high=100)
    wait_clock_subscribers: int = param(0, 'subscriptions on /clock required before step 0',
                                        '-', low=0, high=100)
    wait_command_subscribers: int = param(1, 'subscriptions on the command topic (this node '
                                          'included) required before step 0', '-', low=0,
                                          high=100)
    wait_command_publishers: int = param(1, 'publishers matched on the command topic before '
                                         'step 0', '-', low=0, high=100)
    start_delay: float = param(0.3, 'wall time to wait after the graph is complete, so that '
                               'every reader is matched', 's', low=0.0, high=60.0)
    resend_timeout: float = param(1.0, 'republish the current state when its command has not '
                                  'come for this wall time (a restarted controller picks it '
                                  'up); 0 never', 's', low=0.0, high=3600.0)
    start_timeout: float = param(0.0, 'give up (exit 1) if the graph is not complete after '
                                 'this wall time; 0 waits forever', 's', low=0.0, high=3600.0)
    command_grace: float = param(5.0, 'no command for this wall time: the plant steps on in '
                                 'real time with the valve at null (coasting), counting each '
                                 'missing command, instead of waiting for a dead controller '
                                 'forever; 0 waits forever', 's', low=0.0, high=3600.0)
    resync_settle: float = param(0.3, 'when commands return while coasting: wall time to '
                                 'collect the answers to the states published while coasting '
                                 'before lockstep resumes with the newest one', 's',
                                 low=0.0, high=60.0)
    clock_every: int = param(10, 'publish /clock at every n-th step (and at step 0, at '
                             'stop_time and with a resend); keep the command node '
                             'node.lookahead at least this', 'steps', low=1, high=10000)


@dataclass(frozen=True)
class PlantNodeParams(LoopNodeParams):
    """Node-level parameters of plant_node (``node.*`` in config/plant.yaml)."""

    mode: str = param('lockstep', 'time mode', '-', choices=MODES)
    joint_name: str = param('axis', 'JointState name of the shaft')
    command_topic: str = param('/valve_command', 'valve command topic (std_msgs/Float64, V)')
    state_topic: str = param('/joint_states', 'joint state topic (sensor_msgs/JointState)')
    stop_time: float = param(0.0, 'plant time at which stepping stops; 0 runs forever', 's',
                             low=0.0, high=1e7)
    exit_when_done: bool = param(False, 'exit (code 0) once stop_time is reached and every '
                                 'subscriber has acknowledged')
    realtime_take: str = param('callback', 'real time: take each command in a callback and '
                               'step at once when it answers the newest state (callback), or '
                               'take the waiting commands at each tick and step then (poll)',
                               choices=('poll', 'callback'))
    realtime_wait_subscribers: int = param(0, 'real time: subscriptions on the state topic '
                                           'required, with a publisher on the command topic and '
                                           'lockstep.start_delay to settle, before the first '
                                           'step (0: start at once)', '-', low=0, high=100)
    lockstep: LockstepParams = nested(LockstepParams, 'lockstep start-up gate')
    # issue 14: the command over a late period (nodes/horizon.py)
    horizon: HorizonParams = nested(HorizonParams, 'real time: the command horizon')


class PlantNode(Node):
    """The plant as a ROS node; see the module docstring for the protocol."""

    def __init__(self, **kwargs):
        super().__init__('plant_node', **kwargs)
        self.node_params = ParamBinding(
            self, PlantNodeParams, prefix='node.',
            read_only=('mode', 'joint_name', 'command_topic', 'state_topic', 'lockstep.',
                       'horizon.')
            + LOOP_READ_ONLY)
        self.plant_params = ParamBinding(self, PlantParams, read_only=('integrator.',),
                                         on_change=self._plant_params_changed)
        self.safety = ParamBinding(self, SafetyParams, prefix='safety.',
                                   on_change=self._safety_changed)
        check_unknown_overrides(self, [self.node_params, self.plant_params, self.safety])
        self.watchdog = CommandWatchdog(self.safety.value.cmd_timeout_steps)
        # lockstep without a controller: None (handshake), 'coasting' or 'resync'
        self.coast = None
        self.coast_timer = None
        self.coasts = 0
        self.missing_commands = 0
        self.resync_discarded = 0
        self._last_command_wall = time.monotonic()
        self.trips = TripMonitor(self.safety.value)
        self.inputs = InputCounters()
        self.create_service(Trigger, '~/reset_fault', self._reset_fault)
        cfg = self.node_params.value
        self.sim = PlantSimulator(self.plant_params.value)
        self.dt = self.plant_params.value.integrator.step
        self.dt_ns = step_ns(self.dt)
        self.k = 0
        self.u = 0.0
        self.started = False
        self.finished = False
        self.done = Future()
        # publish times of the states whose command has not arrived yet
        self.unanswered = AnswerTracker(maxlen=1000)
        self.stats = LoopStats('ehservo/plant_node',
                               0.0 if cfg.mode == 'lockstep' else self.dt)
        qos = data_qos(cfg.qos_depth)
        # transient-local publishers: a reader matched a little late still gets every sample
        self.state_pub = self.create_publisher(JointState, cfg.state_topic,
                                               data_qos(cfg.qos_depth, transient_local=True))
        self.clock_pub = self.create_publisher(ClockMsg, '/clock', qos)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', qos)
        self._take_node = None
        if cfg.mode == 'realtime' and cfg.realtime_take == 'poll':
            # a subscription on a node no executor spins: each tick takes what has arrived
            self._take_node = rclpy.create_node('plant_node_take', context=self.context)
        # rclpy 7.1.6's EventsExecutor fails on callbacks that take the message info
        # ('SystemError: null argument to internal routine'): those get the message only
        callback = self._on_command if cfg.executor != 'events' or self._take_node \
            else (lambda msg: self._on_command(msg, None))
        self.cmd_sub = (self._take_node or self).create_subscription(
            Float64, cfg.command_topic, callback, qos)
        # issue 14: horizons from the controller and the rule for a late command
        self.horizon = None if cfg.mode != 'realtime' else PlantHorizon(
            self, cfg.horizon, qos, cfg.joint_name, reject=self._reject_horizon)
        self._published_k = 0
        self.state_msg = JointState()
        self.state_msg.name = [cfg.joint_name]
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.diag_timer = self.create_timer(cfg.diagnostics_period, self._publish_diagnostics,
                                            clock=self.steady)
        if cfg.mode == 'lockstep':
            self._gate_since = None
            self._gate_t0 = time.monotonic()
            self._gate_logged = self._gate_t0
            self.gate_timer = self.create_timer(0.02, self._gate, clock=self.steady)
            self.resends = 0
            self.create_timer(0.1, self._resend, clock=self.steady)
            self.create_timer(0.05, self._coast_watch, clock=self.steady)
        else:
            self.t0_ns = None
            self._ready_since = None
            # the plant has already stepped with the answer to the newest state
            self.advanced = False
            self.step_timer = self.create_timer(self.dt, self._realtime_tick, clock=self.steady)
        self.get_logger().info(
            f'plant_node: {cfg.mode}, step {self.dt * 1e3:g} ms, state on {cfg.state_topic}, '
            f'command on {cfg.command_topic}')

    # -- parameters -------------------------------------------------------------------------
    def _plant_params_changed(self, new, old):
        """Rebuild the simulator with the new parameters, keeping state and time."""
        sim = PlantSimulator(new)
        sim.reset(x0=self.sim.x, t0=self.sim.t)
        self.sim = sim

    def _safety_changed(self, new, old):
        self.watchdog.timeout_steps = new.cmd_timeout_steps
        self.trips.params = new

    def _reset_fault(self, request, response):
        """Clear a latched trip (service ``~/reset_fault``)."""
        fault = self.trips.fault
        self.trips.reset()
        # never resume with a command from before the trip: null until a new one arrives
        self.u = 0.0
        if self.horizon is not None:
            self.horizon.rule.reset()
        response.success = True
        response.message = f'cleared {fault.kind}' if fault else 'no fault latched'
        self.get_logger().warning(f'reset_fault: {response.message}')
        return response

    # -- safety ------------------------------------------------------------------------------
    def _applied(self):
        """Return the command the valve sees: null while tripped or timed out."""
        if self.trips.tripped or self.watchdog.expired:
            return 0.0
        return self.u

    def _advance(self):
        """Step the plant one period with the applied command, then run the checks."""
        if self.watchdog.tick():
            self.get_logger().warning(
                f'command watchdog: no valid command for {self.watchdog.timeout_steps} steps, '
                'valve to null')
        self.sim.step(self._applied())
        self.k += 1
        x = self.sim.x
        before = self.trips.fault
        fault = self.trips.check_state(self.k * self.dt, float(x[OMEGA]), float(x[P_L]),
                                       float(x[THETA]), float(x[XV]))
        if fault is not None and before is None:
            self.get_logger().error(f'trip {fault.kind}: {fault.message}; valve to null '
                                    '(latched, call ~/reset_fault)')
        if fault is not None and (
                not all(math.isfinite(float(v)) for v in x.ravel())
                or abs(float(x[OMEGA])) > self.safety.value.divergence_speed):
            # a non-finite or diverging state means nothing: keep what is published finite
            # by restarting from rest at the same time (every step while it stays so)
            self.sim.reset(t0=self.sim.t)

    # -- publishing -------------------------------------------------------------------------
    def _publish_state(self, stamp_ns):
        """Publish the measurement of the current state stamped ``stamp_ns``."""
        meas = self.sim.measure()
        msg = self.state_msg
        msg.header.stamp = stamp_from_ns(stamp_ns)
        msg.position = [float(meas.angle)]
        msg.velocity = [float(meas.speed)]
        msg.effort = [float(meas.torque)]
        # the times before publishing: the answer can come back before publish() returns
        self.unanswered.published(time.perf_counter(), time.time_ns())
        self.state_pub.publish(msg)
        return msg.header.stamp

    def _publish_step(self, *, clock=False):
        """Lockstep: publish the state of step k, then /clock = t_k when it is due."""
        stamp = self._publish_state(self.k * self.dt_ns)
        cfg = self.node_params.value
        if clock or self.k % cfg.lockstep.clock_every == 0 or self._at_stop():
            self.clock_pub.publish(ClockMsg(clock=stamp))

    def _update_stats(self):
        """Bring the node's counters into the loop statistics."""
        cfg = self.node_params.value
        s = self.stats
        s.extra['step'] = self.k
        s.extra['plant_time_s'] = self.k * self.dt
        s.extra['finite_state'] = bool(all(math.isfinite(float(v)) for v in
                                           list(self.sim.x.ravel())))
        s.extra['fault'] = self.trips.fault.kind if self.trips.fault else 'none'
        s.extra['watchdog_expired'] = self.watchdog.expired
        s.extra['watchdog_expirations'] = self.watchdog.expirations
        s.extra['steps_since_command'] = self.watchdog.steps_since_command
        if cfg.mode == 'lockstep':
            s.extra['coasting'] = self.coast is not None
            s.extra['coasts'] = self.coasts
            s.extra['missing_commands'] = self.missing_commands
            s.extra['resync_discarded'] = self.resync_discarded
        else:
            # the pairing of commands with states behind the latency (loopstats.AnswerTracker)
            s.extra['commands_lost'] = self.unanswered.lost
            s.extra['commands_unpaired'] = self.unanswered.unpaired
            s.extra['states_dropped'] = self.unanswered.dropped
            s.extra['horizons_received'] = self.horizon.received
            s.extra['horizons_rejected'] = self.horizon.rejected
        for key, value in self.inputs.counts.items():
            s.extra[f'input_{key}'] = value

    def _publish_diagnostics(self):
        cfg = self.node_params.value
        self._update_stats()
        s = self.stats
        s.level = DiagnosticStatus.OK
        if self.trips.fault:
            s.level = DiagnosticStatus.ERROR
            s.message = f'FAULT {self.trips.fault.kind}: {self.trips.fault.message}'
        elif self.coast is not None:
            s.level = DiagnosticStatus.ERROR
            s.message = (f'command watchdog: no command for node.lockstep.command_grace, '
                         f'coasting with the valve at null ({self.missing_commands} missing '
                         'commands)')
        elif self.watchdog.expired:
            s.level = DiagnosticStatus.WARN
            s.message = (f'command watchdog: no valid command for '
                         f'{self.watchdog.steps_since_command} steps, valve at null')
        elif cfg.mode == 'lockstep' and not self.started:
            s.message = 'waiting for the graph (lockstep start gate)'
        elif self.finished:
            s.message = f'stopped at t = {self.k * self.dt:g} s'
        else:
            s.message = f'running ({cfg.mode})'
        self.diag_pub.publish(diagnostics_array(self.get_clock().now().to_msg(),
                                                [s.status()]))

    # -- lockstep ---------------------------------------------------------------------------
    def _graph_ready(self):
        cfg = self.node_params.value
        gate = cfg.lockstep
        return (self.state_pub.get_subscription_count() >= gate.wait_subscribers
                and self.clock_pub.get_subscription_count() >= gate.wait_clock_subscribers
                and self.cmd_sub.get_publisher_count() >= gate.wait_command_publishers
                and self.count_subscribers(cfg.command_topic) >= gate.wait_command_subscribers)

    def _gate(self):
        """Start step 0 once the graph is complete and has settled."""
        gate = self.node_params.value.lockstep
        now = time.monotonic()
        if not self._graph_ready():
            self._gate_since = None
            if now - self._gate_logged > 5.0:
                self._gate_logged = now
                cfg = self.node_params.value
                self.get_logger().info(
                    'lockstep: waiting for the graph: state subscriptions '
                    f'{self.state_pub.get_subscription_count()}/{gate.wait_subscribers}, '
                    f'/clock subscriptions {self.clock_pub.get_subscription_count()}/'
                    f'{gate.wait_clock_subscribers}, command publishers '
                    f'{self.cmd_sub.get_publisher_count()}/'
                    f'{gate.wait_command_publishers}, command subscriptions '
                    f'{self.count_subscribers(cfg.command_topic)}/'
                    f'{gate.wait_command_subscribers}')
            if gate.start_timeout and now - self._gate_t0 > gate.start_timeout:
                self.get_logger().error('lockstep start gate timed out: graph incomplete')
                self.exit_code = 1
                self._finish()
            return
        if self._gate_since is None:
            self._gate_since = now
        if now - self._gate_since < gate.start_delay:
            return
        self.gate_timer.cancel()
        self.started = True
        self._last_command_wall = now
        self.t_first_step = self.stats.tick()
        self._publish_step(clock=True)
        self._check_stop()

    def _resend(self):
        """Lockstep: republish step k when its command is overdue (e.g. controller restart)."""
        timeout = self.node_params.value.lockstep.resend_timeout
        if not (self.started and not self.finished and timeout > 0.0
                and self.unanswered.pending and self.coast is None):
            return
        if time.perf_counter() - self.unanswered.newest < timeout:
            return
        self.resends += 1
        self.stats.extra['resends'] = self.resends
        self.get_logger().warning(f'lockstep: no command for step {self.k} after {timeout:g} s, '
                                  'republishing its state', throttle_duration_sec=5.0)
        # the state is the same sample: one pending entry, refreshed
        self.unanswered.clear()
        self._publish_step(clock=True)

    # -- lockstep without a controller: coasting --------------------------------------------
    def _coast_watch(self):
        """Lockstep: start coasting after the grace period; resume once the commands settle."""
        if not self.started or self.finished:
            return
        gate = self.node_params.value.lockstep
        now = time.monotonic()
        if self.coast is None:
            if gate.command_grace > 0.0 and now - self._last_command_wall > gate.command_grace:
                self._start_coast(gate.command_grace)
        elif self.coast == 'resync' and now - self._resync_since >= gate.resync_settle:
            self._end_coast()

    def _start_coast(self, grace):
        self.coast = 'coasting'
        self.coasts += 1
        self.watchdog.expire()
        # nobody will answer the states published so far
        self.unanswered.clear()
        self.get_logger().error(
            f'lockstep: no command for {grace:g} s at step {self.k}: stepping on in real time '
            'with the valve at null (command watchdog) until commands return')
        self.coast_timer = self.create_timer(self.dt, self._coast_tick, clock=self.steady)

    def _coast_tick(self):
        """Coasting: one step with the valve at null, one missing command counted."""
        if self.coast != 'coasting' or self.finished:
            return
        self.missing_commands += 1
        self._advance()
        self._publish_step()
        self.unanswered.clear()
        self._check_stop()

    def _coast_command(self, verdict):
        """Take a command while coasting (it answers some state published while coasting)."""
        if not verdict.accepted:
            return
        self.resync_u = verdict.value
        if self.coast == 'coasting':
            # stop stepping; the newest answer after the settle time is the current step's
            self.coast = 'resync'
            self._resync_since = time.monotonic()
            self.coast_timer.cancel()
            self.destroy_timer(self.coast_timer)
            self.coast_timer = None
        else:
            self.resync_discarded += 1

    def _end_coast(self):
        self.coast = None
        self.watchdog.feed()
        self.u = self.resync_u
        self.get_logger().warning(
            f'lockstep: commands are back at step {self.k} after {self.missing_commands} '
            'missing commands: lockstep resumes')
        self.unanswered.clear()
        self._last_command_wall = time.monotonic()
        self._advance()
        self._publish_step()
        self._check_stop()

    def destroy_node(self):
        """Destroy the take node too."""
        if self._take_node is not None:
            self._take_node.destroy_node()
            self._take_node = None
        super().destroy_node()

    def _drain(self):
        """Real time, poll: handle every command that arrived since the last tick."""
        handle = self.cmd_sub.handle
        while True:
            taken = handle.take_message(Float64, False)
            if taken is None:
                return
            self._on_command(*taken)

    def _on_command(self, msg, info):
        cfg = self.node_params.value
        now = time.perf_counter()
        source_ns = seq = None
        if isinstance(info, dict) and cfg.mode == 'realtime':
            received = info.get('received_timestamp') or 0
            if received:
                # arrival time on the perf_counter scale (the middleware stamps system time)
                now -= max(0.0, (time.time_ns() - received) * 1e-9)
            source_ns = info.get('source_timestamp') or None
            seq = info.get('publication_sequence_number') or None
        verdict = self.inputs.add(check_command(
            msg.data, limit=self.plant_params.value.hydraulics.command_limit))
        if cfg.mode == 'lockstep':
            self._last_command_wall = time.monotonic()
            if self.coast is not None:
                self._coast_command(verdict)
                return
        if verdict.accepted:
            self.watchdog.feed()
            u = verdict.value
        else:
            # an unusable command counts as missing: the last valid one stays until the
            # watchdog nulls the valve
            self.stats.rejected += 1
            self.get_logger().warning(f'command {msg.data!r} rejected ({verdict.reason})',
                                      throttle_duration_sec=1.0)
            u = self.u
        latency = self.unanswered.answer(now, source_ns=source_ns, seq=seq)
        if latency is not None:
            self.stats.latency(latency)
            if self.horizon is not None and verdict.accepted:
                # the states still waiting are the newest ones, consecutive
                self.horizon.answered(self._published_k - len(self.unanswered.waiting), u)
        elif self.started and not self.finished and cfg.mode == 'lockstep':
            # a second command for the same step: keep the first (documented rule)
            self.stats.rejected += 1
            return
        if cfg.mode != 'lockstep':
            self.u = u
            if latency is not None and not self.unanswered.pending and self.started \
                    and not self.finished and not self.advanced:
                # the answer to the newest state: step now, publish at the tick; the tick
                # then only publishes, so the controller has the whole period to answer
                start = time.perf_counter()
                self._advance()
                self.advanced = True
                self.stats.computed(start)
            return
        if not self.started or self.finished:
            return
        self.stats.tick(now)
        self.u = u
        self._advance()
        self.stats.computed(now)
        self._publish_step()
        self._check_stop()

    def _at_stop(self):
        """Whether step k is at or past ``node.stop_time`` (never with stop_time 0)."""
        stop = self.node_params.value.stop_time
        return stop > 0.0 and self.k >= int(round(stop / self.dt))

    def _check_stop(self):
        if self._at_stop() and not self.finished:
            self.finished = True
            wall = time.perf_counter() - self.t_first_step
            rate = self.k / wall if wall > 0 else float('nan')
            self._update_stats()
            self.stats.extra['stepping_wall_s'] = wall
            self.stats.extra['steps_per_s'] = rate
            self.get_logger().info(f'reached stop_time: {self.k} steps, t = '
                                   f'{self.k * self.dt:g} s, {wall:.3f} s wall, '
                                   f'steps_per_s={rate:.1f}')
            # one machine-readable line for ehservo run's summary
            self.get_logger().info('final_stats=' + json.dumps(self.stats.summary()))
            if self.node_params.value.exit_when_done:
                self.exit_code = 0
                self._finish()

    def _finish(self):
        """Let every subscriber acknowledge what was published, then end spinning."""
        for pub in (self.state_pub, self.clock_pub):
            pub.wait_for_all_acked(rclpy.duration.Duration(seconds=5.0))
        self._publish_diagnostics()
        self.diag_pub.wait_for_all_acked(rclpy.duration.Duration(seconds=1.0))
        if not self.done.done():
            self.done.set_result(True)

    # -- real time --------------------------------------------------------------------------
    def _realtime_ready(self):
        """Whether the first real-time step may go (the graph is complete and has settled)."""
        cfg = self.node_params.value
        if cfg.realtime_wait_subscribers == 0:
            return True
        now = time.monotonic()
        if (self.state_pub.get_subscription_count() < cfg.realtime_wait_subscribers
                or self.cmd_sub.get_publisher_count() < 1):
            self._ready_since = None
            return False
        if self._ready_since is None:
            self._ready_since = now
        # discovery is two-way: let the controller's writer match this reader as well
        return now - self._ready_since >= cfg.lockstep.start_delay

    def _realtime_tick(self):
        if self.finished:
            return
        if not self.started and not self._realtime_ready():
            return
        now = self.stats.tick()
        if self._take_node is not None:
            self._drain()
        if not self.started:
            self.t_first_step = now
        elif not self.advanced:
            # the command for the previous state is late: a miss; the rule decides
            self.stats.missed_deadlines += 1
            if self.horizon is not None and self.horizon.rule.hold != 'last':
                self.u = self.horizon.missing(self.k, self.watchdog)
            self._advance()
            self.stats.computed(now)
        self.started = True
        self.advanced = False
        stamp_ns = self.get_clock().now().nanoseconds
        if self.horizon is not None:
            self._published_k = self.k
            self.horizon.published(stamp_ns, self.k)
        self._publish_state(stamp_ns)
        self._check_stop()

    def _reject_horizon(self, reason):
        self.get_logger().warning(f'command horizon rejected ({reason})',
                                  throttle_duration_sec=1.0)


def main(args=None):
    """Run plant_node (``ros2 run ehservo_ros plant_node --ros-args --params-file ...``)."""
    return run_node('plant_node', PlantNode, args)


if __name__ == '__main__':
    sys.exit(main())
