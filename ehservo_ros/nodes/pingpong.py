"""
The baseline of the benchmarks: a bare rclpy ping-pong between two processes.

``python -m ehservo_ros.nodes.pingpong`` runs the pong side (echoes ``/bench_ping`` to
``/bench_pong``, ``std_msgs/Float64``, the stack's QoS); :func:`ping` runs the ping side in
the calling process and returns the round-trip times. Same QoS and executor kinds as the
stack, so a ratio against it measures what the stack adds.
"""

import os
import sys
import time

from ehservo_ros.nodes.common import data_qos, EXECUTORS, make_executor, spin_until_done
from ehservo_ros.rosenv import ensure_loopback
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from std_msgs.msg import Float64

__all__ = ['PongNode', 'ping', 'main']

PING, PONG = '/bench_ping', '/bench_pong'


class PongNode(Node):
    """Echo every ping."""

    def __init__(self, **kwargs):
        super().__init__('bench_pong', **kwargs)
        self.pub = self.create_publisher(Float64, PONG, data_qos())
        self.create_subscription(Float64, PING, self._echo, data_qos())

    def _echo(self, msg):
        self.pub.publish(msg)


def ping(count=2000, *, warmup=200, executor='single', timeout=60.0):
    """
    Send ``count`` pings one after the other; return the round-trip times [s].

    Needs a pong process on the same domain (:func:`main`). ``executor`` is ``'single'`` or
    ``'events'``.
    """
    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node('bench_ping', context=context)
    rtts = []
    state = {'sent': 0.0, 'n': 0}
    pub = node.create_publisher(Float64, PING, data_qos())

    def on_pong(msg):
        now = time.perf_counter()
        if state['n'] >= warmup:
            rtts.append(now - state['sent'])
        state['n'] += 1
        if state['n'] < count + warmup:
            state['sent'] = time.perf_counter()
            pub.publish(Float64(data=float(state['n'])))

    node.create_subscription(Float64, PONG, on_pong, data_qos())
    ex = make_executor(executor if executor in EXECUTORS else 'single', context=context)
    ex.add_node(node)
    try:
        deadline = time.monotonic() + timeout
        while (pub.get_subscription_count() == 0 or node.count_publishers(PONG) == 0) and \
                time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        t_end = time.monotonic() + 0.5
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        state['sent'] = time.perf_counter()
        pub.publish(Float64(data=0.0))
        while state['n'] < count + warmup and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.5)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return rtts


def main(args=None):
    """Run the pong side: ``python -m ehservo_ros.nodes.pingpong [--ros-args ...]``."""
    ensure_loopback()
    rclpy.init(args=args)
    node = None
    kind = 'events' if '--events' in sys.argv or os.environ.get('EHSERVO_PONG_EVENTS') \
        else 'single'
    try:
        node = PongNode()
        spin_until_done(node, kind)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
