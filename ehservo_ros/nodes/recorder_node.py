"""
``recorder_node``: record the stack's topics into a rosbag2-compatible MCAP bag.

Subscriptions are raw (serialised CDR bytes are written as received, no decode/encode),
reliable, keep-last ``qos_depth`` (default 1000: at 1 kHz that is one second of messages the
recorder may fall behind before the middleware drops any). Log time is the node clock at
reception (sim time with ``use_sim_time``, as rosbag2 does) or, with ``time_source: header``,
the message's own header stamp for stamped types. In sim time the log time of a message is
the newest time seen on ``clock_topics`` before it, in publication order (``_poll``): a
``/clock`` message sets it, the header stamp of the others (default ``/joint_states``, the
plant's time in lockstep) only moves it forward. That keeps the log time of every step
exact when the plant publishes ``/clock`` only at every n-th step
(``node.lockstep.clock_every``).

The run's configuration goes into the bag: every ``config_files`` entry and every
``--params-file`` of this process as an attachment, the command line and the recorder's
parameters as the ``ehservo.run`` metadata record.

SIGINT and SIGTERM finish the bag (summary and ``metadata.yaml``). A bag is never
overwritten: an existing name gets a ``_1``, ``_2`` ... suffix. Counts are published on
``/diagnostics`` and returned by the ``~/stats`` service (``std_srvs/Trigger``; the message is
JSON: ``{"bag", "messages", "topics": {topic: count}, "errors"}``).

Run: ``ros2 run ehservo_ros recorder_node --ros-args --params-file config/recorder.yaml``
or ``python -m ehservo_ros.nodes.recorder_node --ros-args -p output_dir:=bags``.
"""

from dataclasses import dataclass
import json
import os
import shlex
import signal
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from ehservo_ros.bag import (BagError, BagWriter, has_header_stamp, message_class,
                             normalize_type, QosProfile, unique_bag_path)
from ehservo_ros.core.paramspec import param, ParameterError, to_flat
from ehservo_ros.nodes.paramsupport import ParamBinding
from ehservo_ros.rosenv import ensure_loopback
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

# DDS reads the discovery range when rclpy.init creates the context: set it before that.
ensure_loopback()

__all__ = ['DEFAULT_TOPICS', 'RecorderConfig', 'RecorderNode', 'StopRequested',
           'bag_qos_from_rclpy', 'main']

# The stack's topics and their types ('' = take the type from the ROS graph when it appears).
DEFAULT_TOPICS = {
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/valve_command': 'std_msgs/msg/Float64',
    '/reference': 'trajectory_msgs/msg/JointTrajectory',
    '/setpoint': 'std_msgs/msg/Float64',
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    # the controller's re-plan requests (core/governor.py), real time only
    '/reference_replan': 'sensor_msgs/msg/JointState',
}


@dataclass
class RecorderConfig:
    """
    Validated recorder parameters (see ``config/recorder.yaml`` for their meaning).

    Built by :func:`~ehservo_ros.core.paramspec.from_mapping` (the node: ``ParamBinding``);
    a bad value raises ``ParameterError`` naming the parameter, the value and the range.
    """

    output_dir: str = param('bags', 'folder in which the bag folder is created', 'path')
    bag_name: str = param('', "bag folder name; '' = rosbag2_YYYY_MM_DD-HH_MM_SS; never "
                          'overwritten')
    topics: tuple = param(tuple(DEFAULT_TOPICS), "topics to record ('' entries ignored)",
                          drop_empty=True)
    types: tuple = param((), "type per topic ('' = the stack's type, else from the ROS graph); "
                         "[] = all ''", item=str)
    chunk_size: int = param(256 * 1024, 'MCAP chunk size; a kill -9 loses at most the '
                            'current chunk', 'bytes', low=1024, high=64 * 1024 * 1024)
    compression: str = param('none', 'MCAP chunk compression', choices=('none', 'zstd', 'lz4'))
    qos_depth: int = param(1000, 'keep-last depth of the reliable subscriptions', 'messages',
                           low=1, high=100000)
    time_source: str = param('receive', 'log time: receive (node clock, sim time if '
                             'use_sim_time) or header stamp', choices=('receive', 'header'))
    clock_topics: tuple = param(('/clock', '/joint_states'), 'with use_sim_time: recorded '
                                'topics whose time (of /clock; else the header stamp) is the '
                                "log time of what follows ('' entries ignored)", item=str,
                                drop_empty=True)
    reorder_window: float = param(0.05, 'sim time, poll mode: messages are written in the '
                                  'order they were published (source timestamps), each held '
                                  'this long so that a delivery that came late falls in place',
                                  's', low=0.0, high=10.0)
    config_files: tuple = param((), 'parameter files of the run, stored in the bag as '
                                "attachments ('' entries ignored)", item=str, drop_empty=True)
    command_line: str = param('', "command line of the run to store ('' = this process's)")
    diagnostics_period: float = param(1.0, 'period of the counts on /diagnostics', 's',
                                      low=0.01, high=3600.0)
    discovery_period: float = param(0.2, 'period of the ROS graph check for topic types', 's',
                                    low=0.01, high=60.0)
    take_mode: str = param('poll', 'poll (drain every subscription each poll_period, in '
                           'reception order) or callback (one executor callback per message)',
                           choices=('poll', 'callback'))
    poll_period: float = param(0.005, 'period of the drain in poll mode', 's',
                               low=1e-4, high=1.0)
    wait_publishers: tuple = param((), "'topic=count' entries: once every listed topic's "
                                   'subscription is matched with at least count publishers, '
                                   'True goes out on ready_topic (at once when empty); a '
                                   "lockstep plant waits for it ('' entries ignored)",
                                   item=str, drop_empty=True)
    ready_topic: str = param('~/ready', 'readiness (std_msgs/Bool, transient local)')
    transient_local_topics: tuple = param((), 'recorded topics subscribed transient local: '
                                          "their publishers' history (keep-last qos_depth) "
                                          'reaches the bag even when a publisher matches the '
                                          'recorder after its first message; only for '
                                          'transient-local publishers (a volatile one would '
                                          "not match: '' entries ignored)",
                                          item=str, drop_empty=True)

    def check(self, prefix=''):
        """Refuse what the single-field specs cannot express (names, lengths, types)."""
        def bad(name, value, allowed):
            raise ParameterError(
                f'parameter {prefix + name!r} = {value!r} is not allowed: {allowed}')

        if not self.output_dir:
            bad('output_dir', self.output_dir, 'a non-empty folder path')
        if self.bag_name and ('/' in self.bag_name or self.bag_name in ('.', '..')):
            bad('bag_name', self.bag_name, 'a plain folder name (no "/")')
        if not self.topics:
            bad('topics', list(self.topics), 'at least one topic name')
        for topic in self.topics:
            if not topic.startswith('/') or ' ' in topic:
                bad('topics', topic, 'absolute topic names such as /joint_states')
        if len(set(self.topics)) != len(self.topics):
            bad('topics', list(self.topics), 'each topic once')
        for topic in self.transient_local_topics:
            if topic not in self.topics:
                bad('transient_local_topics', topic, f'one of topics {list(self.topics)}')
        for entry in self.wait_publishers:
            topic, _, count = entry.partition('=')
            if topic not in self.topics or not count.isdigit():
                bad('wait_publishers', entry, "'topic=count' with a recorded topic and an "
                    'integer count')
        if self.types and len(self.types) != len(self.topics):
            bad('types', list(self.types), f'empty or one type per topic ({len(self.topics)})')
        for msg_type in self.types:
            if msg_type:
                try:
                    normalize_type(msg_type)
                except ValueError:
                    bad('types', msg_type, "'pkg/msg/Type' or '' (from the graph)")

    def publishers_wanted(self):
        """Return ``{topic: count}`` of :attr:`wait_publishers`."""
        return {e.partition('=')[0]: int(e.partition('=')[2]) for e in self.wait_publishers}

    def topic_types(self):
        """Return ``{topic: type or ''}``: given, else the stack's, else '' (the graph's)."""
        types = self.types or [''] * len(self.topics)
        return {t: normalize_type(m or DEFAULT_TOPICS.get(t, '')) if (m or t in DEFAULT_TOPICS)
                else '' for t, m in zip(self.topics, types)}


def bag_qos_from_rclpy(qos):
    """Return the :class:`ehservo_ros.bag.QosProfile` of an rclpy ``QoSProfile``."""
    def name(policy):
        text = getattr(policy, 'name', str(policy)).lower()
        return 'best_available' if text == 'best_available' else text

    def ns(duration):
        value = int(getattr(duration, 'nanoseconds', 0))
        return min(max(value, 0), 2 ** 63 - 1)

    liveliness = name(qos.liveliness)
    return QosProfile(
        history=name(qos.history), depth=int(qos.depth), reliability=name(qos.reliability),
        durability=name(qos.durability), deadline_ns=ns(qos.deadline),
        lifespan_ns=ns(qos.lifespan), liveliness=liveliness,
        liveliness_lease_duration_ns=ns(qos.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions))


def _params_files(argv):
    """Return the ``--params-file`` paths of a ROS command line."""
    out = []
    for i, arg in enumerate(argv):
        if arg == '--params-file' and i + 1 < len(argv):
            out.append(argv[i + 1])
    return out


class RecorderNode(Node):
    """
    Record topics raw into a :class:`~ehservo_ros.bag.BagWriter` bag.

    Raises
    ------
    ParameterError
        An invalid parameter at start.
    BagError
        The bag cannot be created.

    """

    def __init__(self, **kwargs):
        super().__init__('recorder_node', **kwargs)
        self.config = ParamBinding(self, RecorderConfig, read_only=True).value
        self.failed = None
        self._subs = {}  # topic -> (type, subscription)
        self._pending = {}  # topic -> type, subscribed, not yet a bag channel
        self._counts = {}
        self._header_time = {}
        path = unique_bag_path(self.config.output_dir, self.config.bag_name or None)
        compression = None if self.config.compression == 'none' else self.config.compression
        self.bag = BagWriter(path, chunk_size=self.config.chunk_size, compression=compression)
        self._store_run_configuration()
        self._qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.config.qos_depth,
                               reliability=ReliabilityPolicy.RELIABLE,
                               durability=DurabilityPolicy.VOLATILE)
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        self._clock_topics = frozenset(self.config.clock_topics if self._sim_time else ())
        # timers on the steady clock: with use_sim_time a sim clock that stops (the end of a
        # lockstep run) must not stop the recorder taking messages or seeing a signal
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._sim_now = None
        self._held = []  # sim time: taken, not yet written (reorder_window)
        self._take_node = None
        if self.config.take_mode == 'poll':
            # subscriptions on a node no executor spins: the poll timer takes their messages
            self._take_node = rclpy.create_node(f'{self.get_name()}_take',
                                                context=self.context)
            self.create_timer(self.config.poll_period, self._poll, clock=self._steady)
        for topic, msg_type in self.config.topic_types().items():
            if msg_type:
                self._subscribe(topic, msg_type)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_service(Trigger, '~/stats', self._on_stats)
        self.create_timer(self.config.diagnostics_period, self._publish_diagnostics,
                          clock=self._steady)
        self.create_timer(self.config.discovery_period, self._discover, clock=self._steady)
        self.create_timer(0.02, _check_stop, clock=self._steady)
        # readiness: matched with every publisher it must record before a lockstep run starts
        self.ready = False
        self._ready_pub = self.create_publisher(Bool, self.config.ready_topic, QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self._ready_timer = self.create_timer(0.02, self._check_ready, clock=self._steady)
        self.get_logger().info(f'recording {len(self.config.topics)} topics to {self.bag.path}')

    def _store_run_configuration(self):
        argv = sys.argv
        original = getattr(sys, 'orig_argv', argv)  # with the interpreter and -m
        command_line = self.config.command_line or ' '.join(shlex.quote(a) for a in original)
        files = list(self.config.config_files) + [
            f for f in _params_files(argv) if f not in self.config.config_files]
        missing = []
        for path in files:
            try:
                with open(path, 'rb') as stream:
                    data = stream.read()
            except OSError as exc:
                missing.append(f'{path}: {exc.strerror}')
                self.get_logger().warn(f'config file {path!r} not stored: {exc.strerror}')
                continue
            self.bag.add_attachment(os.path.abspath(path), data, 'application/yaml')
        params = {name: list(value) if isinstance(value, tuple) else value
                  for name, value in to_flat(self.config).items()}
        self.bag.add_metadata('ehservo.run', {
            'command_line': command_line,
            'cwd': os.getcwd(),
            'config_files': json.dumps(files),
            'missing_config_files': json.dumps(missing),
            'recorder_parameters': json.dumps(params),
            'use_sim_time': str(self.get_parameter('use_sim_time').value).lower(),
            'wall_time_start_ns': str(time.time_ns()),
            'ros_domain_id': os.environ.get('ROS_DOMAIN_ID', ''),
            'hostname': os.uname().nodename,
        })

    # ----------------------------------------------------------------------- recording
    def _subscribe(self, topic, msg_type):
        cls = message_class(msg_type)
        self._header_time[topic] = (self.config.time_source == 'header'
                                    and has_header_stamp(msg_type))

        def callback(data, info, topic=topic):
            self._on_message(topic, data, info, self._sim_log_time(topic, data)
                             if self._clock_topics & self._subs.keys() else None)

        owner = self._take_node or self
        qos = self._qos
        if topic in self.config.transient_local_topics:
            # the reader's match can come before the writer's: a message published in
            # between would miss a volatile reader (1 in 100 lockstep bring-ups lost one)
            qos = QoSProfile(history=qos.history, depth=qos.depth, reliability=qos.reliability,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        sub = owner.create_subscription(cls, topic, callback, qos, raw=True)
        self._subs[topic] = (msg_type, sub)
        self._pending[topic] = msg_type
        self._counts.setdefault(topic, 0)

    def _offered_qos(self, topic):
        try:
            infos = self.get_publishers_info_by_topic(topic)
        except Exception:  # noqa: B902 - graph queries may fail during shutdown
            infos = []
        profiles = [bag_qos_from_rclpy(i.qos_profile) for i in infos]
        return profiles or [bag_qos_from_rclpy(self._qos)]

    def _poll(self, *, flush=False):
        """
        Take every waiting message and write it.

        Without sim time, in the order the middleware received them. With it, in the order
        they were published: a publisher serves its readers one after the other, so this
        recorder can receive the command answering state k after the plant has already
        published state k + 1 (measured: about one run in three of 200 steps). The source
        timestamps keep that order, and the log time then comes out t_k. ``flush`` writes
        what is still held (the stop).
        """
        batch = []
        limit = self.config.qos_depth
        for topic, (_, sub) in list(self._subs.items()):
            with sub.handle:
                for _ in range(limit):
                    taken = sub.handle.take_message(sub.msg_type, True)
                    if taken is None:
                        break
                    batch.append((taken[1].get('received_timestamp', 0), topic, taken[0],
                                  taken[1]))
        sim_clock = bool(self._clock_topics & self._subs.keys())
        if sim_clock:
            batch = self._release(batch, flush)
        else:
            batch.sort(key=lambda item: item[0])
        self._write_batch(batch, sim_clock)

    def _write_batch(self, batch, sim_clock):
        for received, topic, data, info in batch:
            log_time = None
            if sim_clock:
                log_time = self._sim_log_time(topic, data)
            elif not self._sim_time:
                log_time = received
            self._on_message(topic, data, info, log_time)

    def _release(self, batch, flush):
        """Sim time: return what may be written now, in publication order; hold the rest."""
        held = self._held + batch
        held.sort(key=lambda item: item[3].get('source_timestamp') or item[0])
        if flush:
            self._held = []
            return held
        cutoff = time.time_ns() - int(self.config.reorder_window * 1e9)
        n = 0
        while n < len(held) and (held[n][3].get('source_timestamp') or held[n][0]) <= cutoff:
            n += 1
        self._held = held[n:]
        return held[:n]

    def _sim_log_time(self, topic, data):
        """Sim time: the newest time of the clock topics so far (``clock_topics``)."""
        if topic in self._clock_topics and len(data) >= 12:
            stamp = _stamp_ns(data)
            # /clock sets the time (a replay may start it again); a stamp only moves it on
            if topic == '/clock' or self._sim_now is None or stamp > self._sim_now:
                self._sim_now = stamp
        if self._sim_now is None:
            self._sim_now = self.get_clock().now().nanoseconds
        return self._sim_now

    def _on_message(self, topic, data, info, log_time=None):
        if self.failed is not None:
            return
        if topic in self._pending:
            self.bag.add_topic(topic, self._pending.pop(topic), qos=self._offered_qos(topic))
        if self._header_time[topic] and len(data) >= 12:
            log_time = _stamp_ns(data)
        elif log_time is None:
            log_time = self.get_clock().now().nanoseconds
        try:
            self.bag.write(topic, data, log_time,
                           publish_time_ns=info.get('source_timestamp', log_time),
                           sequence=info.get('publication_sequence_number') or 0)
        except BagError as exc:
            self.failed = exc
            self.get_logger().error(f'recording stopped: {exc}')
            raise SystemExit(2) from None
        self._counts[topic] += 1

    def matched(self):
        """Return ``{topic: (matched publishers, wanted)}`` of ``wait_publishers``."""
        out = {}
        for topic, count in self.config.publishers_wanted().items():
            entry = self._subs.get(topic)
            out[topic] = (entry[1].get_publisher_count() if entry else 0, count)
        return out

    def _check_ready(self):
        """Say True on ready_topic once every wanted publisher is matched."""
        matched = self.matched()
        if any(have < need for have, need in matched.values()):
            return
        self._ready_timer.cancel()
        self.ready = True
        self._ready_pub.publish(Bool(data=True))
        self.get_logger().info('matched with every publisher: ' + ', '.join(
            f'{t} {have}/{need}' for t, (have, need) in matched.items()))

    def _discover(self):
        wanted = self.config.topic_types()
        for topic, types in self.get_topic_names_and_types():
            if topic not in wanted or not types:
                continue
            graph_type = normalize_type(types[0])
            current = self._subs.get(topic)
            if current is None:
                self.get_logger().info(f'{topic}: recording as {graph_type} (from the graph)')
                self._subscribe(topic, graph_type)
            elif current[0] != graph_type and graph_type not in types[1:] and \
                    self._counts.get(topic, 0) == 0 and topic in self._pending:
                self.get_logger().warn(
                    f'{topic} is published as {graph_type}, not {current[0]}: switching')
                (self._take_node or self).destroy_subscription(current[1])
                del self._subs[topic]
                del self._pending[topic]
                self._subscribe(topic, graph_type)

    # ----------------------------------------------------------------------- reporting
    def stats(self):
        """Return ``{'bag', 'messages', 'topics', 'errors'}`` of the recording so far."""
        return {'bag': str(self.bag.path), 'messages': sum(self._counts.values()),
                'topics': dict(self._counts),
                'errors': '' if self.failed is None else str(self.failed)}

    def _on_stats(self, request, response):
        response.success = self.failed is None
        response.message = json.dumps(self.stats())
        return response

    def _publish_diagnostics(self):
        stats = self.stats()
        status = DiagnosticStatus(
            level=DiagnosticStatus.OK if self.failed is None else DiagnosticStatus.ERROR,
            name='recorder_node: bag', hardware_id=str(self.bag.path),
            message='recording' if self.failed is None else f'failed: {self.failed}')
        status.values = [KeyValue(key='bag', value=stats['bag']),
                         KeyValue(key='messages', value=str(stats['messages']))]
        status.values += [KeyValue(key=f'count {t}', value=str(n))
                          for t, n in stats['topics'].items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)

    def _say(self, text, error=False):
        # after a signal the context is gone and rosout with it: then stderr only
        if self.context.ok():
            (self.get_logger().error if error else self.get_logger().info)(text)
        else:
            print(f'[recorder_node] {text}', file=sys.stderr)

    def close(self):
        """Finish the bag (safe twice); return the exit code (0 ok, 2 write failure)."""
        if self.bag.closed:
            return 0 if self.failed is None else 2
        try:
            if self.failed is None and self._held:
                self._write_batch(self._release([], True), True)
            if self.failed is None:
                # subscribed topics that got nothing are listed too, as rosbag2 does
                for topic, msg_type in list(self._pending.items()):
                    self.bag.add_topic(topic, msg_type, qos=[bag_qos_from_rclpy(self._qos)])
                    del self._pending[topic]
            self.bag.finish()
        except BagError as exc:
            self.failed = self.failed or exc
        if self.failed is not None:
            self._say(f'bag {self.bag.path} not finished: {self.failed}; recover it with '
                      f'`python -m ehservo_ros.bag {self.bag.path}`', error=True)
            return 2
        self._say(f'bag {self.bag.path} finished: {self.bag.message_count} messages')
        return 0


class StopRequested(Exception):
    """SIGINT or SIGTERM arrived: leave spin() between callbacks, never inside a write."""


_STOP = {'signal': None}


def _on_signal(signum, frame):
    """Note the signal; the 20 ms steady timer raises :class:`StopRequested`."""
    _STOP['signal'] = signum


def _check_stop():
    if _STOP['signal'] is not None:
        raise StopRequested(signal.Signals(_STOP['signal']).name)


def _stamp_ns(data):
    """Return the time stamp [ns] at the start of a CDR message (Header or Time first)."""
    order = 'little' if data[1] else 'big'
    sec = int.from_bytes(data[4:8], order, signed=True)
    return max(sec * 1_000_000_000 + int.from_bytes(data[8:12], order), 0)


def main(args=None):
    """Run the recorder until SIGINT/SIGTERM; return the exit code."""
    # Our own SIGINT/SIGTERM handlers: rclpy's would shut the context down at once, and the
    # messages still queued in the middleware could no longer be taken into the bag.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    node = None
    code = 0
    try:
        node = RecorderNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException, StopRequested):
        pass
    except SystemExit as exc:
        code = int(exc.code or 0)
    except (ParameterError, BagError, InvalidParameterValueException) as exc:
        print(f'recorder_node: {exc}', file=sys.stderr)
        code = 1
    finally:
        # nothing may interrupt finishing the bag
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if node is not None:
            if node.context.ok() and node.failed is None:
                node._poll(flush=True)  # what arrived before the stop
            code = node.close() or code
            if node._take_node is not None:
                node._take_node.destroy_node()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
