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
  command held; a command that has not arrived by the next tick is a missed deadline, and the
  late-command rule of the station (``node.horizon.missing_command``, over the horizons the
  controller sends on ``node.horizon.topic``; docs/realtime.md) decides the command over it.

Parameters: every field of ``PlantParams`` (config/plant.yaml) and of :class:`PlantNodeParams`
under ``node.``.
"""

from dataclasses import dataclass
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticStatus
from ehservo_ros.core.lockstep import LockstepParams, LockstepProtocol
from ehservo_ros.core.paramspec import nested, param
from ehservo_ros.core.plant_params import PlantParams
from ehservo_ros.core.safety import SafetyParams
from ehservo_ros.core.station import PlantStation, stop_step
from ehservo_ros.core.timing import HorizonParams
from ehservo_ros.nodes.cdr import JointStateCodec
from ehservo_ros.nodes.common import (data_qos, LoopNodeParams, MODES, run_node, stamp_from_ns,
                                      step_ns)
from ehservo_ros.nodes.horizon import decode_horizon
from ehservo_ros.nodes.loopnode import LoopNode
from ehservo_ros.nodes.loopstats import AnswerTracker
import rclpy
import rclpy.duration
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64
from trajectory_msgs.msg import JointTrajectory

__all__ = ['FIRST_STEP_LOG', 'LockstepParams', 'PlantNodeParams', 'PlantNode', 'main']

# logged (INFO) at the first real-time step, once the graph it waits for is ready
FIRST_STEP_LOG = 'first real-time step'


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
    realtime_catch_up: bool = param(True, 'real time: a tick more than a period late first '
                                    'steps the periods it left out, so that plant time keeps '
                                    'the wall clock (false: one step per tick; a busy machine '
                                    'then runs the plant slower than real time)')
    realtime_wait_subscribers: int = param(0, 'real time: subscriptions on the state topic '
                                           'required, with a publisher on the command topic and '
                                           'lockstep.start_delay to settle, before the first '
                                           'step (0: start at once)', '-', low=0, high=100)
    wait_recorder: bool = param(False, 'before the first step (both modes), wait until the '
                                'recorder says it is matched with every publisher of every '
                                'topic it records (recorder_node wait_publishers, on '
                                'recorder_ready_topic)')
    recorder_ready_topic: str = param('/recorder_node/ready', 'readiness of the recorder '
                                      '(std_msgs/Bool, transient local)')
    lockstep: LockstepParams = nested(LockstepParams, 'lockstep start-up gate')
    # issue 14: the command over a late period (core/station.py, core/timing.py)
    horizon: HorizonParams = nested(HorizonParams, 'real time: the command horizon')


class PlantNode(LoopNode):
    """The plant as a ROS node; see the module docstring for the protocol."""

    def __init__(self, **kwargs):
        super().__init__('plant_node', PlantNodeParams,
                         read_only=('mode', 'joint_name', 'command_topic', 'state_topic',
                                    'wait_recorder', 'recorder_ready_topic', 'lockstep.',
                                    'horizon.'),
                         period=lambda cfg: 0.0, **kwargs)
        # the current values (frozen dataclasses), replaced when a runtime set is accepted
        self.plant_params = self.bind(
            'plant_params', PlantParams, read_only=('integrator.',),
            on_change=lambda new, old: self.station.set_params(new))
        self.safety = self.bind('safety', SafetyParams, prefix='safety.',
                                on_change=lambda new, old: self.station.set_safety(new))
        self.check_overrides()
        cfg = self.cfg
        # (level, message kind) -> monotonic time it was last logged (_log)
        self._throttled = {}
        # lockstep never has a late command: the rule is real time's only
        rule = cfg.horizon.missing_command if cfg.mode == 'realtime' else 'last'
        self.station = PlantStation(self.plant_params, self.safety, log=self._log,
                                    missing_command=rule, feedback=cfg.horizon.feedback)
        self.dt = self.station.dt
        self.dt_ns = step_ns(self.dt)
        if cfg.mode == 'realtime':
            self.stats.period = self.dt
        self.t_first_step = None
        self.recorder_ready = False
        # real time: publish times of the states whose command has not arrived yet
        self.unanswered = AnswerTracker(maxlen=1000)
        qos = data_qos(cfg.qos_depth)
        # transient-local publishers: a reader matched a little late still gets every sample
        self.state_pub = self.create_publisher(JointState, cfg.state_topic,
                                               data_qos(cfg.qos_depth, transient_local=True))
        self.clock_pub = self.create_publisher(ClockMsg, '/clock', qos)
        if cfg.wait_recorder:
            self.create_subscription(Bool, cfg.recorder_ready_topic, self._on_recorder_ready,
                                     data_qos(1, transient_local=True))
        self._take_node = None
        if cfg.mode == 'realtime' and cfg.realtime_take == 'poll':
            # a subscription on a node no executor spins: each tick takes what has arrived
            self._take_node = rclpy.create_node('plant_node_take', context=self.context)
        # one code path per mode, chosen here
        on_command = self._lockstep_command if cfg.mode == 'lockstep' else self._realtime_command
        # rclpy 7.1.6's EventsExecutor fails on callbacks that take the message info
        # ('SystemError: null argument to internal routine'): those get the message only
        callback = on_command if cfg.executor != 'events' or self._take_node \
            else (lambda msg: on_command(msg, None))
        self.cmd_sub = (self._take_node or self).create_subscription(
            Float64, cfg.command_topic, callback, qos)
        if cfg.mode == 'realtime':
            # issue 14: the controller's horizons, for the late-command rule
            # raw: decoded with numpy (docs/realtime.md, "The messages as bytes")
            self.create_subscription(JointTrajectory, cfg.horizon.topic, self._on_horizon, qos,
                                     raw=True)
        self.state_codec = JointStateCodec([cfg.joint_name])
        self.coast_timer = None
        self.lockstep = None
        self._ready_since = None
        # real time: the plant has already stepped with the answer to the newest state
        self.advanced = False
        # real time: stop_time reached and reported (the last state published)
        self.stop_reported = False
        if cfg.mode == 'lockstep':
            self.lockstep = LockstepProtocol(
                self.station, cfg.lockstep, publish=self._publish_step, graph=self._gate_rows,
                stop=stop_step(cfg.stop_time, self.dt), start_ticker=self._start_coast_timer,
                stop_ticker=self._stop_coast_timer, on_done=self._on_done, log=self._log,
                stats=self.stats)
            self.create_timer(0.02, self.lockstep.poll_gate, clock=self.steady)
            self.create_timer(0.1, self.lockstep.poll_resend, clock=self.steady)
            self.create_timer(0.05, self.lockstep.poll_coast, clock=self.steady)
        else:
            self.create_timer(self.dt, self._realtime_tick, clock=self.steady)
        self.get_logger().info(
            f'plant_node: {cfg.mode}, step {self.dt * 1e3:g} ms, state on {cfg.state_topic}, '
            f'command on {cfg.command_topic}')

    def _log(self, level, text, throttle=0.0):
        if throttle > 0.0:
            # rclpy throttles per call site, and every message comes through this one: throttle
            # per message kind here (the text up to its values)
            key = (level, text[:24])
            now = time.monotonic()
            if now - self._throttled.get(key, -math.inf) < throttle:
                return
            self._throttled[key] = now
        # one call site per severity: rclpy refuses a call site whose severity changes
        logger = self.get_logger()
        if level == 'error':
            logger.error(text)
        elif level == 'warning':
            logger.warning(text)
        else:
            logger.info(text)

    # -- LoopNode hooks ----------------------------------------------------------------------
    def reset_fault(self):
        """Clear a latched trip; the valve stays at null until a new command."""
        fault = self.station.reset_fault()
        return f'cleared {fault.kind}' if fault else 'no fault latched'

    def input_counts(self):
        """Return the command counts by reason."""
        return self.station.input_counts()

    def status(self, s):
        """Bring the station's and the protocol's counters into the diagnostics."""
        station, cfg = self.station, self.cfg
        s.extra.update(station.status())
        if self.lockstep is not None:
            s.extra.update(self.lockstep.counters())
        else:
            # the pairing of commands with states behind the latency (loopstats.AnswerTracker)
            s.extra['commands_lost'] = self.unanswered.lost
            s.extra['commands_unpaired'] = self.unanswered.unpaired
            s.extra['states_dropped'] = self.unanswered.dropped
        s.extra['recorder_ready'] = self.recorder_ready
        fault = station.trips.fault
        if fault:
            s.level = DiagnosticStatus.ERROR
            s.message = f'FAULT {fault.kind}: {fault.message}'
        elif self.lockstep is not None and self.lockstep.coasting:
            s.level = DiagnosticStatus.ERROR
            s.message = (f'command watchdog: no command for node.lockstep.command_grace, '
                         f'coasting with the valve at null ({self.lockstep.missing_commands} '
                         'missing commands)')
        elif station.watchdog.expired:
            s.level = DiagnosticStatus.WARN
            s.message = (f'command watchdog: no valid command for '
                         f'{station.watchdog.steps_since_command} steps, valve at null')
        elif self.lockstep is not None and not self.lockstep.started:
            s.message = 'waiting for the graph (lockstep start gate)'
        elif self.finished:
            s.message = f'stopped at t = {station.k * self.dt:g} s'
        else:
            s.message = f'running ({cfg.mode})'

    @property
    def finished(self):
        """Whether the plant reached ``node.stop_time``."""
        if self.lockstep is not None:
            return self.lockstep.finished
        return self.station.reached(stop_step(self.cfg.stop_time, self.dt))

    # -- publishing -------------------------------------------------------------------------
    def _publish_state(self, stamp_ns):
        """Publish the measurement of the current state stamped ``stamp_ns``."""
        meas = self.station.measure()
        # as bytes: a message object cost several times more (nodes/cdr.py)
        self.state_pub.publish(self.state_codec.encode(
            stamp_ns, (float(meas.angle),), (float(meas.speed),), (float(meas.torque),)))
        self.count(self.cfg.state_topic)

    def _publish_step(self, k, clock):
        """Lockstep: publish the state of step k, then /clock = t_k when ``clock``."""
        self._publish_state(k * self.dt_ns)
        if clock:
            self.clock_pub.publish(ClockMsg(clock=stamp_from_ns(k * self.dt_ns)))
            self.count('/clock')

    # -- the start gate ----------------------------------------------------------------------
    def _on_recorder_ready(self, msg):
        self.recorder_ready = bool(msg.data)

    def _recorder_row(self):
        return ('recorder matched with every publisher', int(self.recorder_ready),
                int(self.cfg.wait_recorder))

    def _gate_rows(self):
        """Return the lockstep start gate: what the graph has and what it needs."""
        cfg = self.cfg
        gate = cfg.lockstep
        return [
            ('state subscriptions', self.state_pub.get_subscription_count(),
             gate.wait_subscribers),
            ('/clock subscriptions', self.clock_pub.get_subscription_count(),
             gate.wait_clock_subscribers),
            ('command publishers', self.cmd_sub.get_publisher_count(),
             gate.wait_command_publishers),
            ('command subscriptions', self.count_subscribers(cfg.command_topic),
             gate.wait_command_subscribers),
            self._recorder_row()]

    # -- lockstep ---------------------------------------------------------------------------
    def _lockstep_command(self, msg, info):
        self.lockstep.command(msg.data)

    def _start_coast_timer(self):
        self.coast_timer = self.create_timer(self.dt, self.lockstep.coast_tick,
                                             clock=self.steady)

    def _stop_coast_timer(self):
        self.coast_timer.cancel()
        self.destroy_timer(self.coast_timer)
        self.coast_timer = None

    def _on_done(self, code):
        """End the run for the protocol: 0 at stop_time, 1 when the start gate timed out."""
        if code == 0:
            self._stopped()
            if not self.cfg.exit_when_done:
                return
        self._finish(code)

    def _stopped(self):
        """stop_time reached: the statistics of the run into the log and node.stats_file."""
        t_first = self.lockstep.t_first_step if self.lockstep else self.t_first_step
        wall = time.perf_counter() - t_first
        k = self.station.k
        rate = k / wall if wall > 0 else float('nan')
        self.status(self.stats)
        self.stats.extra['stepping_wall_s'] = wall
        self.stats.extra['steps_per_s'] = rate
        self.get_logger().info(f'reached stop_time: {k} steps, t = {k * self.dt:g} s, '
                               f'{wall:.3f} s wall, steps_per_s={rate:.1f}')
        self.write_stats()

    def _finish(self, code):
        """Let every subscriber acknowledge what was published, then end spinning."""
        for pub in (self.state_pub, self.clock_pub):
            pub.wait_for_all_acked(rclpy.duration.Duration(seconds=5.0))
        self.publish_diagnostics()
        self.diag_pub.wait_for_all_acked(rclpy.duration.Duration(seconds=1.0))
        self.finish(code)

    def destroy_node(self):
        """Destroy the take node too."""
        if self._take_node is not None:
            self._take_node.destroy_node()
            self._take_node = None
        super().destroy_node()

    # -- real time --------------------------------------------------------------------------
    def _drain(self):
        """Real time, poll: handle every command that arrived since the last tick."""
        handle = self.cmd_sub.handle
        while True:
            taken = handle.take_message(Float64, False)
            if taken is None:
                return
            self._realtime_command(*taken)

    def _realtime_command(self, msg, info):
        now = time.perf_counter()
        source_ns = seq = None
        if isinstance(info, dict):
            received = info.get('received_timestamp') or 0
            if received:
                # arrival time on the perf_counter scale (the middleware stamps system time)
                now -= max(0.0, (time.time_ns() - received) * 1e-9)
            source_ns = info.get('source_timestamp') or None
            seq = info.get('publication_sequence_number') or None
        verdict = self.station.take(msg.data)
        if verdict.accepted:
            self.station.hold(verdict.value)
        else:
            # an unusable command counts as missing: the last valid one stays until the
            # watchdog nulls the valve
            self.stats.rejected += 1
            self._log('warning', f'command {msg.data!r} rejected ({verdict.reason})',
                      throttle=1.0)
        latency = self.unanswered.answer(now, source_ns=source_ns, seq=seq)
        if latency is None:
            return
        self.stats.latency(latency)
        if verdict.accepted:
            self.station.answered(len(self.unanswered.waiting), verdict.value)
        if not self.unanswered.pending and self.t_first_step is not None \
                and not self.finished and not self.advanced:
            # the answer to the newest state: step now, publish at the tick; the tick
            # then only publishes, so the controller has the whole period to answer
            start = time.perf_counter()
            self.station.advance()
            self.advanced = True
            self.stats.computed(start)

    def _on_horizon(self, msg):
        stamp, ff = decode_horizon(msg, self.dt_ns, self.cfg.joint_name)
        if not self.station.set_horizon(stamp, ff):
            self._log('warning', 'command horizon rejected ('
                      + ('invalid' if ff is None else 'for an unknown state') + ')', throttle=1.0)

    def _realtime_ready(self):
        """Whether the first real-time step may go (the graph is complete and has settled)."""
        cfg = self.cfg
        if cfg.realtime_wait_subscribers == 0 and not cfg.wait_recorder:
            return True
        now = time.monotonic()
        if (self.state_pub.get_subscription_count() < cfg.realtime_wait_subscribers
                or self.cmd_sub.get_publisher_count() < min(1, cfg.realtime_wait_subscribers)
                or self.recorder_ready < cfg.wait_recorder):
            self._ready_since = None
            return False
        if self._ready_since is None:
            self._ready_since = now
        # discovery is two-way: let the controller's writer match this reader as well
        return now - self._ready_since >= cfg.lockstep.start_delay

    def _realtime_tick(self):
        if self.stop_reported:
            return
        if self.t_first_step is None and not self._realtime_ready():
            return
        now = self.stats.tick()
        if self._take_node is not None:
            self._drain()
        if self.t_first_step is None:
            self.t_first_step = now
            # the plant's time starts here: a reference that moved before this (a setpoint
            # sent while the plant waited for its readers) is a step for the controller
            self._log('info', f'{FIRST_STEP_LOG}: plant time starts')
        elif not self.advanced:
            # the command for the previous state is late: a miss; the station's rule decides
            self.stats.missed_deadlines += 1
            self.station.late()
            self.station.advance()
            self.stats.computed(now)
        self.advanced = False
        if self.cfg.realtime_catch_up:
            # the physics keeps the wall clock: step the periods this tick is late by
            due = int((now - self.t_first_step) / self.dt)
            stop = stop_step(self.cfg.stop_time, self.dt)
            self.station.catch_up(due if stop is None else min(due, stop))
            behind = due - self.station.k
            if behind > 0 and (stop is None or self.station.k < stop):
                # stopped for longer than the catch-up bound (SIGSTOP, a suspended VM): the
                # plant resumes from here instead of stepping the whole gap at once
                self.t_first_step += behind * self.dt
                self._log('warning', f'plant {behind * self.dt:.3f} s behind the wall clock '
                          'after a stall: not stepped, plant time resumes here', throttle=1.0)
        # the times before publishing: the answer can come back before publish() returns
        self.unanswered.published(time.perf_counter(), time.time_ns())
        stamp_ns = self.get_clock().now().nanoseconds
        self.station.published(stamp_ns)
        self._publish_state(stamp_ns)
        if self.finished:
            # also when the last step was taken on the answer, in the command callback
            self.stop_reported = True
            self._on_done(0)


def main(args=None):
    """Run plant_node (``ros2 run ehservo_ros plant_node --ros-args --params-file ...``)."""
    return run_node('plant_node', PlantNode, args)


if __name__ == '__main__':
    sys.exit(main())
