"""
What every node of the stack shares: QoS, stamps, executors and the fatal-error exit.

The QoS of every data topic is reliable, keep-last with a deep queue (``qos_depth``,
default 1000), volatile; the reference topic is transient-local as well so that a controller
that joins late still receives the references already published (docs/interface.md).
"""

import contextlib
from dataclasses import dataclass
import os
from pathlib import Path
import signal
import sys
import time

from builtin_interfaces.msg import Time
from ehservo_ros.core.experiment import MODES
from ehservo_ros.core.paramspec import param, ParameterError
from ehservo_ros.nodes.rtsched import apply_scheduling, PRIORITY_MAX
from ehservo_ros.rosenv import ensure_loopback
import rclpy
import rclpy.duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

__all__ = [
    'EXECUTORS',
    'LOOP_READ_ONLY',
    'LoopNodeParams',
    'MODES',
    'data_qos',
    'stamp_from_ns',
    'ns_from_stamp',
    'step_ns',
    'make_executor',
    'spin_until_done',
    'run_node',
    'StopSignal',
    'wait_published_acked',
]

# wall time for a shutdown under way to show in the context [s] (see spin_until_done)
SHUTDOWN_SETTLE = 1.0
EXECUTORS = ('single', 'events')
# wall time a node that stops waits for its readers to acknowledge what it published [s]
# (wait_published_acked). A Fast DDS reader acknowledges on the writer's heartbeat, sent
# with the data now and then and every 3 s at the latest (WriterTimes.heartbeat_period):
# more than that; a reader that is gone costs the whole of it (the runner's SIGINT timeout,
# procs.stop_all, is 10 s)
STOP_ACK_TIMEOUT = 4.0
# not waited for at a stop: the periodic status and the parameter events are no record a
# run checks, and at their low rate an acknowledgement waits for the 3 s heartbeat
UNACKED_TOPICS = ('/diagnostics', '/parameter_events')
# a folder: every node spun by spin_until_done writes ``<node name>.prof`` (cProfile) there
PROFILE_ENV = 'EHSERVO_PROFILE_DIR'


@dataclass(frozen=True)
class LoopNodeParams:
    """The ``node.*`` parameters every loop node (plant, controller, command) has."""

    qos_depth: int = param(1000, 'keep-last depth of every topic', '-', low=1, high=100000)
    diagnostics_period: float = param(1.0, 'wall-clock period of /diagnostics', 's',
                                      low=0.01, high=3600.0)
    executor: str = param('events', 'rclpy executor (events: rclpy.experimental.EventsExecutor, '
                          'about twice the lockstep rate of single)', '-', choices=EXECUTORS)
    sched_priority: int = param(0, 'SCHED_FIFO priority of every thread of the process '
                                '(0: normal scheduling; needs CAP_SYS_NICE, see rtsched)', '-',
                                low=0, high=PRIORITY_MAX)
    stats_file: str = param('', 'write the final loop statistics and the count of messages '
                            'published per topic to this JSON file at the end ("": none; '
                            'ehservo run reads it)', 'path')


# the parameters of LoopNodeParams fixed once the node runs
LOOP_READ_ONLY = ('qos_depth', 'executor', 'sched_priority', 'stats_file')


def data_qos(depth=1000, *, transient_local=False):
    """Return the QoS of the stack's data topics: reliable, keep-last ``depth``."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=int(depth),
        reliability=ReliabilityPolicy.RELIABLE,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient_local
                    else DurabilityPolicy.VOLATILE))


def stamp_from_ns(ns):
    """Return a ``builtin_interfaces/Time`` for an integer time in nanoseconds."""
    ns = int(ns)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def ns_from_stamp(stamp):
    """Return the integer nanoseconds of a ``builtin_interfaces/Time``."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def step_ns(dt):
    """Return a control period [s] in integer nanoseconds (stamps of step k are k * this)."""
    return int(round(dt * 1e9))


def make_executor(kind='single', context=None):
    """
    Return an executor by name.

    ``'single'`` is rclpy's ``SingleThreadedExecutor``; ``'events'`` is the
    ``EventsExecutor`` of ``rclpy.experimental`` (Jazzy).
    """
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


class StopSignal:
    """
    SIGINT and SIGTERM noted, not acted on: spinning stops and the node ends in order.

    rclpy's own handlers shut the context down inside the signal, and with it every
    publisher: what a node had published a moment before (rmw_fastrtps publishes
    asynchronously) and what a reader had not acknowledged yet (the backlog after a
    partition) was lost with the process, and the run's bag came out short of what the node
    said it published. With this handler the node stops spinning, waits for its readers
    (:func:`wait_published_acked`) and then shuts down.
    """

    def __init__(self):
        self.signum = None

    def install(self):
        """Take SIGINT and SIGTERM (also when started with SIGINT ignored, a background job)."""
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._note)

    def _note(self, signum, frame):
        self.signum = signum

    @property
    def received(self):
        """Whether SIGINT or SIGTERM arrived."""
        return self.signum is not None


def wait_published_acked(node, timeout=STOP_ACK_TIMEOUT):
    """
    Wait until every reader acknowledged what ``node`` published, ``timeout`` [s] in all.

    Returns the topics not acknowledged in time (``[]``: all were; a best-effort publisher,
    or one without readers, counts as acknowledged; :data:`UNACKED_TOPICS` are not waited
    for). Needs the node's context still valid.
    """
    deadline = time.monotonic() + timeout
    late = []
    for pub in list(node.publishers):
        if pub.topic_name in UNACKED_TOPICS:
            continue
        left = max(0.0, deadline - time.monotonic())
        try:
            if not pub.wait_for_all_acked(rclpy.duration.Duration(seconds=left)):
                late.append(pub.topic_name)
        except RuntimeError:  # rclpy's RCLError: the context went away meanwhile
            late.append(pub.topic_name)
    return late


def spin_until_done(node, kind='single', *, priority=0, stop=None):
    """
    Spin ``node`` until it sets ``node.done`` (a ``rclpy.task.Future``) or shutdown.

    ``priority`` > 0 first puts every thread of the process under SCHED_FIFO
    (:func:`ehservo_ros.nodes.rtsched.apply_scheduling`; a refusal is logged, not fatal).
    ``stop`` (a :class:`StopSignal`) ends spinning too, within 0.1 s of the signal.
    """
    executor = make_executor(kind)
    executor.add_node(node)
    # after the executor: its threads and the middleware's exist and are scheduled too
    if priority:
        problems = apply_scheduling(priority)
        for line in problems:
            node.get_logger().warning(line)
        if not problems:
            node.get_logger().info(f'SCHED_FIFO priority {priority} on every thread')
    try:
        with _profiled(node.get_name()):
            _spin(node, executor, kind, stop)
    except RuntimeError:  # rclpy's RCLError is a RuntimeError
        # SIGINT/SIGTERM shut the context down while a callback was publishing, or while the
        # executor was taking a message (pybind11 then fails to convert the destroyed
        # handle and raises a bare RuntimeError): a clean stop either way. rclpy's signal
        # handler may destroy the handles a moment before the context reads as shut down
        deadline = time.monotonic() + SHUTDOWN_SETTLE
        while node.context.ok() and time.monotonic() < deadline:
            time.sleep(0.01)
        if node.context.ok():
            raise
        raise ExternalShutdownException() from None
    finally:
        executor.remove_node(node)
        executor.shutdown()


def _spin(node, executor, kind, stop=None):
    done = getattr(node, 'done', None)

    def running():
        return (node.context.ok() and (done is None or not done.done())
                and (stop is None or not stop.received))

    if kind == 'events' or stop is not None:
        # rclpy 7.1.6 (PyPI): EventsExecutor.spin() and spin_until_future_complete()
        # dispatch nothing here; spin_once() does (measured in benchmarks/realtime.py). A
        # signal's Python handler runs between two spin_once() calls: at most 0.1 s apart
        while running():
            executor.spin_once(timeout_sec=0.1)
    elif done is None:
        executor.spin()
    else:
        executor.spin_until_future_complete(done)


@contextlib.contextmanager
def _profiled(name):
    """Profile the block with cProfile when ``EHSERVO_PROFILE_DIR`` names a folder."""
    folder = os.environ.get(PROFILE_ENV)
    if not folder:
        yield
        return
    import cProfile
    profile = cProfile.Profile()
    profile.enable()
    try:
        yield
    finally:
        profile.disable()
        Path(folder).mkdir(parents=True, exist_ok=True)
        profile.dump_stats(str(Path(folder) / f'{name}.prof'))


def run_node(name, factory, args=None):
    """
    Run one node the way ros2/demos demo_nodes_py (jazzy) does; return the exit code.

    ``rclpy.init``; build the node with ``factory()`` and spin it until it is done or
    SIGINT/SIGTERM arrives (:class:`StopSignal`, a clean stop: exit code 0); wait for the
    readers to acknowledge what it published (:func:`wait_published_acked`); an invalid
    parameter is one line naming it and exit code 2, not a traceback; the node is destroyed
    and rclpy shut down whatever happened. The node's ``exit_code`` attribute, if any, is
    the exit code of a run that ended by itself.
    """
    ensure_loopback()
    stop = StopSignal()
    stop.install()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    code = 0
    try:
        node = factory()
        params = node.node_params.value
        spin_until_done(node, params.executor, priority=getattr(params, 'sched_priority', 0),
                        stop=stop)
        done = getattr(node, 'done', None)
        if done is not None and done.done():
            code = getattr(node, 'exit_code', 0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterError as exc:
        print(f'{name}: parameter error: {exc}', file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            late = wait_published_acked(node) if node.context.ok() else []
            if late:
                node.get_logger().warning(
                    f'stopping: not every reader acknowledged within {STOP_ACK_TIMEOUT:g} s '
                    f'what {name} published on {", ".join(late)} (a reader gone or cut off)')
            if hasattr(node, 'write_stats'):
                # the counts of what it published, for the run's completeness check
                node.write_stats()
            node.destroy_node()
        rclpy.try_shutdown()
    return code
