"""
``replay_node``: republish a bag's topics with their recorded timing.

Messages are published raw (the recorded CDR bytes; rclpy's ``Publisher.publish`` accepts
``bytes``), in log-time order, at ``rate`` times the recorded speed, from ``start_offset``
seconds into the bag, optionally only some ``topics``, optionally in a ``loop``. With
``publish_clock`` the node publishes ``/clock`` from the bag's log times (every
``clock_period`` of bag time and before each message), so nodes with ``use_sim_time`` follow
the bag; a recorded ``/clock`` topic is then not replayed.

Publishers are reliable, keep-last ``qos_depth``, with the durability the bag recorded.
``~/stats`` (``std_srvs/Trigger``) returns JSON ``{"published": {topic: n}, "done": bool,
"loops": n}``.

Run: ``ehservo replay BAG [--rate 2]`` or
``ros2 run ehservo_ros replay_node --ros-args -p bag:=BAG -p rate:=2.0``.
"""

from dataclasses import dataclass
import json
import sys
import threading
import time

from ehservo_ros.bag import BagError, BagReader, message_class
from ehservo_ros.core.paramspec import param, ParameterError
from ehservo_ros.nodes.common import flush_publishers, stop_requested, stop_signals
from ehservo_ros.nodes.paramsupport import ParamBinding
from ehservo_ros.rosenv import ensure_loopback
import rclpy
from rclpy.duration import Duration
from rclpy.exceptions import InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

# DDS reads the discovery range when rclpy.init creates the context: set it before that.
ensure_loopback()

__all__ = ['ReplayConfig', 'ReplayNode', 'main']


@dataclass
class ReplayConfig:
    """
    Validated replay parameters (see ``config/replay.yaml``).

    Built by :func:`~ehservo_ros.core.paramspec.from_mapping` (the node: ``ParamBinding``);
    a bad value raises ``ParameterError`` naming the parameter, the value and the range.
    """

    bag: str = param('', 'bag folder (or .mcap file) to replay; required', 'path')
    rate: float = param(1.0, 'time scale of the replay: 2.0 = twice as fast as recorded',
                        low=1e-3, high=1e3)
    start_offset: float = param(0.0, 'skip this much of the start of the bag', 's',
                                low=0.0, high=1e7)
    topics: tuple = param((), "topics to replay ('' entries ignored); none = all", item=str,
                          drop_empty=True)
    loop: bool = param(False, 'start again at the end of the bag')
    publish_clock: bool = param(False, 'publish /clock from the bag log time')
    clock_period: float = param(0.01, 'bag time between /clock messages', 's',
                                low=1e-4, high=10.0)
    qos_depth: int = param(1000, 'keep-last depth of the reliable publishers', 'messages',
                           low=1, high=100000)
    wait_for_subscribers: float = param(0.0, 'wait up to this long for a subscriber on every '
                                        'topic', 's', low=0.0, high=3600.0)
    settle_time: float = param(0.3, 'then this long more, so that every subscriber has also '
                               'matched the publisher (discovery is two-way)', 's', low=0.0,
                               high=60.0)
    exit_at_end: bool = param(True, 'stop the node when the bag is done (unless loop)')

    def check(self, prefix=''):
        """Refuse a replay without a bag."""
        if not self.bag:
            raise ParameterError(f'parameter {prefix + "bag"!r} = {self.bag!r} is not allowed: '
                                 'a bag folder or .mcap file')


class ReplayNode(Node):
    """
    Republish a bag; :meth:`play` runs the replay (in a thread of its own in :func:`main`).

    Raises
    ------
    ParameterError
        An invalid parameter at start.
    BagError
        The bag cannot be read.

    """

    def __init__(self, **kwargs):
        super().__init__('replay_node', **kwargs)
        self.config = ParamBinding(self, ReplayConfig, read_only=True).value
        self.reader = BagReader(self.config.bag)
        channels = self.reader.channels()
        wanted = set(self.config.topics) or set(channels)
        unknown = sorted(wanted - set(channels))
        if unknown:
            raise ParameterError(f"parameter 'topics' = {unknown!r} is not allowed: topics "
                                 f'of the bag are {sorted(channels)}')
        if self.config.publish_clock:
            wanted.discard('/clock')
        self._pubs = {}
        for topic in sorted(wanted):
            info = channels[topic]
            durability = DurabilityPolicy.VOLATILE
            if info['qos'] and all(q.durability == 'transient_local' for q in info['qos']):
                durability = DurabilityPolicy.TRANSIENT_LOCAL
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.config.qos_depth,
                             reliability=ReliabilityPolicy.RELIABLE, durability=durability)
            self._pubs[topic] = self.create_publisher(message_class(info['type']), topic, qos)
        self._clock_pub = None
        if self.config.publish_clock:
            self._clock_pub = self.create_publisher(
                Clock, '/clock', QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.published = dict.fromkeys(self._pubs, 0)
        self.loops = 0
        self.done = False
        self._stop = threading.Event()
        self.create_service(Trigger, '~/stats', self._on_stats)
        self.get_logger().info(
            f'replaying {len(self._pubs)} topics of {self.config.bag} at rate '
            f'{self.config.rate:g}')

    def _on_stats(self, request, response):
        response.success = True
        response.message = json.dumps({'published': self.published, 'done': self.done,
                                       'loops': self.loops})
        return response

    def wait_for_subscribers(self):
        """Wait up to ``wait_for_subscribers`` s until every publisher has a subscriber."""
        end = time.monotonic() + self.config.wait_for_subscribers
        pubs = list(self._pubs.values())
        while time.monotonic() < end and not self._stop.is_set():
            if all(p.get_subscription_count() > 0 for p in pubs):
                return True
            time.sleep(0.02)
        return all(p.get_subscription_count() > 0 for p in pubs)

    def stop(self):
        """Ask :meth:`play` to return."""
        self._stop.set()

    def _sleep_until(self, target):
        while not self._stop.is_set():
            delay = target - time.monotonic()
            if delay <= 0:
                return True
            self._stop.wait(min(delay, 0.05))
        return False

    def _publish_clock(self, log_time_ns):
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(int(log_time_ns), 1_000_000_000)
        self._clock_pub.publish(msg)

    def play(self):
        """Replay the bag (and loop if asked); return when done or stopped."""
        if self.config.wait_for_subscribers > 0 and self.wait_for_subscribers():
            # a publisher that counts its subscriber can still be unknown to that subscriber:
            # the reliable history then reaches it in one burst when it matches, not at the
            # bag's pace (test_replay's slope 0.03 instead of 0.25, a fresh clone's CI,
            # 2026-12-24)
            self._stop.wait(self.config.settle_time)
        rate = self.config.rate
        offset_ns = int(round(self.config.start_offset * 1e9))
        clock_step = int(round(self.config.clock_period * 1e9))
        first_ns = None
        for item in self.reader.messages():
            first_ns = item.log_time_ns
            break
        while first_ns is not None and not self._stop.is_set():
            start_ns = first_ns + offset_ns
            wall0 = time.monotonic()
            next_clock = start_ns
            for item in self.reader.messages(list(self._pubs), start_ns=start_ns):
                if self._clock_pub is not None:
                    # /clock at every clock_period of bag time up to this message, then it
                    while next_clock < item.log_time_ns:
                        if not self._sleep_until(wall0 + (next_clock - start_ns) / 1e9 / rate):
                            return
                        self._publish_clock(next_clock)
                        next_clock += clock_step
                if not self._sleep_until(wall0 + (item.log_time_ns - start_ns) / 1e9 / rate):
                    return
                if self._clock_pub is not None:
                    self._publish_clock(item.log_time_ns)
                    next_clock = item.log_time_ns + clock_step
                self._pubs[item.topic].publish(item.data)
                self.published[item.topic] += 1
            self.loops += 1
            if not self.config.loop:
                break
        # reliable delivery of the tail before the node may shut down
        for pub in self._pubs.values():
            pub.wait_for_all_acked(Duration(seconds=5.0))
        self.done = True


def main(args=None):
    """Replay until the bag ends (or SIGINT/SIGTERM); return the exit code."""
    # Our own SIGINT/SIGTERM handlers (as the loop nodes, nodes/common.py): rclpy's would
    # shut the context down under the player thread while it publishes (RCLError there)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    code = 0
    player = None
    with stop_signals():
        try:
            node = ReplayNode()
            player = threading.Thread(target=node.play, name='replay', daemon=True)
            player.start()
            ends = node.config.exit_at_end and not node.config.loop
            while node.context.ok() and stop_requested() is None and not (
                    ends and not player.is_alive()):
                rclpy.spin_once(node, timeout_sec=0.1)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except (ParameterError, BagError, InvalidParameterValueException) as exc:
            print(f'replay_node: {exc}', file=sys.stderr)
            code = 1
        finally:
            if node is not None:
                node.stop()
                if player is not None:
                    player.join(timeout=10.0)
                if node.context.ok():
                    # what a stopped replay published reaches its readers (play() waits at
                    # the end of the bag itself)
                    flush_publishers(node)
                node.destroy_node()
            rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
