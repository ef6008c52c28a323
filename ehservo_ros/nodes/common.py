"""
What every node of the stack shares: QoS, stamps, executors and the fatal-error exit.

The QoS of every data topic is reliable, keep-last with a deep queue (``qos_depth``,
default 1000), volatile; the reference topic is transient-local as well so that a controller
that joins late still receives the references already published (docs/interface.md).
"""

import contextlib
from dataclasses import dataclass
import gc
import os
from pathlib import Path
import signal
import sys
import time

from builtin_interfaces.msg import Time
from ehservo_ros.core.experiment import MODES
from ehservo_ros.core.paramspec import param, ParameterError
from ehservo_ros.nodes.rtsched import apply_scheduling, apply_slice, PRIORITY_MAX, SLICE_RANGE_US
from ehservo_ros.rosenv import ensure_loopback
import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

__all__ = [
    'EXECUTORS',
    'SHUTDOWN_SETTLE',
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
    'flush_publishers',
    'stop_requested',
    'stop_signals',
]

# wall time for a shutdown under way to show in the context [s] (see spin_until_done)
SHUTDOWN_SETTLE = 1.0
EXECUTORS = ('single', 'events')
# a folder: every node spun by spin_until_done writes ``<node name>.prof`` (cProfile) there
PROFILE_ENV = 'EHSERVO_PROFILE_DIR'
# wall time a node that stops waits for its readers to acknowledge what it published [s]
# (flush_publishers). A Fast DDS reader acknowledges on the writer's heartbeat, sent with
# the data now and then and every 3 s at the latest (WriterTimes.heartbeat_period): more
# than that; a reader that is gone costs the whole of it (the runner's SIGINT timeout,
# procs.stop_all, is 10 s)
STOP_ACK_TIMEOUT = 4.0
# not waited for at a stop: the periodic status and the parameter events are no record a
# run checks, and at their low rate an acknowledgement waits for the 3 s heartbeat
UNACKED_TOPICS = ('/diagnostics', '/parameter_events')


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
    sched_slice_us: float = param(
        0.0, 'normal priority: the time-sharing slice every thread asks for (0: the kernel '
        'default; EEVDF, Linux 6.12+): a shorter one lets the node preempt a busy process '
        'when its message comes, see rtsched', 'us', low=0.0, high=SLICE_RANGE_US[1])
    stats_file: str = param('', 'write the final loop statistics and the count of messages '
                            'published per topic to this JSON file at the end ("": none; '
                            'ehservo run reads it)', 'path')

    def check(self, prefix=''):
        """Refuse a slice the kernel would refuse (0, or in ``SLICE_RANGE_US``)."""
        low, high = SLICE_RANGE_US
        if self.sched_slice_us and not low <= self.sched_slice_us <= high:
            raise ParameterError(f"parameter '{prefix}sched_slice_us' = {self.sched_slice_us!r} "
                                 f'is not allowed: 0 (the default slice) or {low:g} <= value '
                                 f'<= {high:g}')


# the parameters of LoopNodeParams fixed once the node runs
LOOP_READ_ONLY = ('qos_depth', 'executor', 'sched_priority', 'sched_slice_us', 'stats_file')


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


def spin_until_done(node, kind='single', *, priority=0, slice_us=0.0):
    """
    Spin ``node`` until it sets ``node.done`` (a ``rclpy.task.Future``) or shutdown.

    ``priority`` > 0 first puts every thread of the process under SCHED_FIFO
    (:func:`ehservo_ros.nodes.rtsched.apply_scheduling`; a refusal is logged, not fatal);
    else ``slice_us`` > 0 asks for that time-sharing slice
    (:func:`ehservo_ros.nodes.rtsched.apply_slice`, the same).
    """
    executor = make_executor(kind)
    executor.add_node(node)
    # after the executor: its threads and the middleware's exist and are scheduled too
    if priority:
        _log_scheduling(node, apply_scheduling(priority),
                        f'SCHED_FIFO priority {priority} on every thread')
    elif slice_us:
        _log_scheduling(node, apply_slice(slice_us),
                        f'time-sharing slice {slice_us:g} us on every thread')
    try:
        with _profiled(node.get_name()):
            _spin(node, executor, kind)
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


def _log_scheduling(node, problems, done):
    """Log what could not be scheduled (a warning each), or ``done``."""
    for line in problems:
        node.get_logger().warning(line)
    if not problems:
        node.get_logger().info(done)


def _spin(node, executor, kind):
    done = getattr(node, 'done', None)
    # rclpy 7.1.6 (PyPI): EventsExecutor.spin() and spin_until_future_complete() dispatch
    # nothing here; spin_once() does (measured in benchmarks/realtime.py). For both kinds the
    # wait is bounded, so that a stop signal (run_node's handler) is taken within 0.1 s
    while node.context.ok() and (done is None or not done.done()) and stop_requested() is None:
        executor.spin_once(timeout_sec=0.1)


# the stop signal run_node's handler took (None: none yet)
_STOP = {'signal': None}


def _stop_signal(signum, frame):
    """
    SIGINT/SIGTERM: note it; the spin loop ends within 0.1 s, the context still up.

    Never raise here: the handler runs between two bytecodes of whatever callback is running,
    and the events executor turns an exception out of a callback into a fatal error.
    """
    _STOP['signal'] = signum


def stop_requested():
    """Return the stop signal taken by :func:`stop_signals` (``None``: none yet)."""
    return _STOP['signal']


@contextlib.contextmanager
def stop_signals():
    """
    Own SIGINT/SIGTERM for the block: a signal only ends the spin (:func:`stop_requested`).

    Also when the process was started with SIGINT ignored (a background job of a shell
    without job control: the runner's stop and Ctrl-C go by it). rclpy's handlers would shut
    the context down at once, dropping what is still in flight to the recorder, and a thread
    publishing at that moment would raise. A second signal during the stop (the flush, the
    statistics) only notes it again. The previous handlers come back at the end.
    """
    _STOP['signal'] = None
    previous = {sig: signal.signal(sig, _stop_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def flush_publishers(node, timeout=STOP_ACK_TIMEOUT):
    """
    Wait until every reliable reader has acknowledged what ``node`` published (``timeout``).

    A stop must not drop the messages still in flight: the run's completeness check counts
    every message a node says it published against the bag (issue 13). Returns the topics
    not acknowledged in time (``[]``: all were; a publisher without readers counts as
    acknowledged). :data:`UNACKED_TOPICS` are not waited for: with a 1 s timeout the
    publisher of ``/diagnostics`` could use it all waiting for the 3 s heartbeat, and the data
    topics after it were not waited for at all.
    """
    deadline = time.monotonic() + timeout
    late = []
    for pub in list(node.publishers):
        if pub.topic_name in UNACKED_TOPICS:
            continue
        left = max(0.0, deadline - time.monotonic())
        try:
            if not pub.wait_for_all_acked(Duration(seconds=left)):
                late.append(pub.topic_name)
        except RuntimeError:  # a context shut down meanwhile: nothing to wait for
            late.append(pub.topic_name)
    return late


@contextlib.contextmanager
def _profiled(name):
    """Profile the block with cProfile when ``EHSERVO_PROFILE_DIR`` names a folder."""
    folder = os.environ.get(PROFILE_ENV)
    if not folder:
        yield
        return
    import cProfile
    # CPU time of this thread (the callbacks run in it): a wait or a preemption is not a cost
    profile = cProfile.Profile(time.thread_time)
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

    ``rclpy.init``; build the node with ``factory()`` and spin it until it is done; a
    ``KeyboardInterrupt`` or ``ExternalShutdownException`` is a clean stop; an invalid
    parameter is one line naming it and exit code 2, not a traceback; the node is destroyed
    and rclpy shut down whatever happened. The node's ``exit_code`` attribute, if any, is
    the exit code of a run that ended by itself.
    """
    ensure_loopback()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    code = 0
    with stop_signals():
        try:
            node = factory()
            # a full collection scans every object alive, the imported modules and the node
            # included: a burst of missed deadlines once per real-time run (a temporary
            # trace, docs/realtime.md, "Where the misses came from"). Frozen, those are not
            # scanned (benchmarks/diagnostics_cost.py, full_collection_ratio).
            gc.freeze()
            params = node.cfg
            spin_until_done(node, params.executor,
                            priority=getattr(params, 'sched_priority', 0),
                            slice_us=getattr(params, 'sched_slice_us', 0.0))
            code = getattr(node, 'exit_code', 0)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except ParameterError as exc:
            print(f'{name}: parameter error: {exc}', file=sys.stderr)
            code = 2
        finally:
            if node is not None:
                late = flush_publishers(node) if node.context.ok() else []
                if late:
                    node.get_logger().warning(
                        f'stopping: not every reader acknowledged within '
                        f'{STOP_ACK_TIMEOUT:g} s what {name} published on {", ".join(late)} '
                        '(a reader gone or cut off)')
                if hasattr(node, 'write_stats'):
                    # the counts of what it published, for the run's completeness check
                    node.write_stats()
                node.destroy_node()
            rclpy.try_shutdown()
    return code
