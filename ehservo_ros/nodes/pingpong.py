"""
The baseline of the benchmarks: a bare rclpy ping-pong between two processes.

``python -m ehservo_ros.nodes.pingpong`` runs the pong side (echoes ``/bench_ping`` to
``/bench_pong``, ``std_msgs/Float64``, the stack's QoS); :func:`ping` runs the ping side in
the calling process and returns the round-trip times; :func:`measure` runs both sides in
child processes. Same QoS, executor kinds and scheduling as the stack, so a ratio against it
measures what the stack adds. ``measure(..., recorded=True)`` runs the stack's recorder_node
on both topics beside the two sides: what recording alone costs the same round trip.

Environment of the child processes: ``EHSERVO_PONG_EVENTS=1`` (pong on the EventsExecutor),
``EHSERVO_PING`` (a JSON object of :func:`ping`'s keywords: this process is the ping side and
prints ``rtts=[...]``), ``EHSERVO_PINGPONG_PRIORITY`` (SCHED_FIFO priority of either side,
:mod:`ehservo_ros.nodes.rtsched`).
"""

import json
import os
from pathlib import Path
import re
import sys
import tempfile
import time

from ehservo_ros.nodes.common import data_qos, EXECUTORS, make_executor, spin_until_done
from ehservo_ros.nodes.procs import NodeProcess
from ehservo_ros.nodes.rtsched import apply_scheduling
from ehservo_ros.rosenv import ensure_loopback
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from std_msgs.msg import Float64

__all__ = ['PongNode', 'ping', 'measure', 'main']

PING, PONG = '/bench_ping', '/bench_pong'


class PongNode(Node):
    """Echo every ping."""

    def __init__(self, **kwargs):
        super().__init__('bench_pong', **kwargs)
        self.pub = self.create_publisher(Float64, PONG, data_qos())
        self.create_subscription(Float64, PING, self._echo, data_qos())

    def _echo(self, msg):
        self.pub.publish(msg)


def ping(count=2000, *, warmup=200, executor='single', timeout=60.0, period=0.0, priority=0,
         readers=1):
    """
    Send ``count`` pings one after the other; return the round-trip times [s].

    Needs a pong process on the same domain (:func:`main`). ``executor`` is ``'single'`` or
    ``'events'``. ``period`` > 0 sends a ping every ``period`` seconds from a timer (the
    stack's 1 kHz rhythm, each ping from a waiting process) instead of as soon as the previous
    pong is back; a ping whose pong has not come by the next tick is sent anyway and its round
    trip still measured. ``priority`` > 0 runs every thread under SCHED_FIFO. ``readers``:
    subscriptions on each topic (the pong side, observers) to wait for before the first ping.
    """
    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node('bench_ping', context=context)
    rtts = []
    state = {'n': 0, 'sent': {}}
    pub = node.create_publisher(Float64, PING, data_qos())

    def send():
        n = state['n']
        state['sent'][n] = time.perf_counter()
        state['n'] += 1
        pub.publish(Float64(data=float(n)))

    def on_pong(msg):
        now = time.perf_counter()
        n = int(msg.data)
        sent = state['sent'].pop(n, None)
        if sent is not None and n >= warmup:
            rtts.append(now - sent)
        if not period and state['n'] < count + warmup:
            send()

    def on_tick():
        if state['n'] < count + warmup:
            send()

    node.create_subscription(Float64, PONG, on_pong, data_qos())
    ex = make_executor(executor if executor in EXECUTORS else 'single', context=context)
    ex.add_node(node)
    try:
        if priority:
            for line in apply_scheduling(priority):
                print(f'ping: {line}', file=sys.stderr)
        deadline = time.monotonic() + timeout
        while (pub.get_subscription_count() < readers or node.count_publishers(PONG) == 0
               or node.count_subscribers(PONG) < readers) and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        t_end = time.monotonic() + 0.5
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        if period:
            node.create_timer(period, on_tick)
        else:
            send()
        while len(rtts) < count and time.monotonic() < deadline and \
                (period or state['sent'] or state['n'] < count + warmup):
            ex.spin_once(timeout_sec=0.5)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    return rtts


def measure(count, executor='single', *, period=0.0, priority=0, timeout=120.0,
            recorded=False):
    """
    Run pong and ping in two child processes; return the ping side's round trips [s].

    Both sides use ``executor`` and ``priority`` (see :func:`ping`); the calling process keeps
    its own scheduling. ``recorded``: a recorder_node (the stack's defaults, normal
    scheduling) records both topics into a temporary bag meanwhile.
    """
    env = {'EHSERVO_PINGPONG_PRIORITY': str(int(priority))}
    if executor == 'events':
        env['EHSERVO_PONG_EVENTS'] = '1'
    with tempfile.TemporaryDirectory(prefix='ehservo-ping-') as log_dir:
        recorder = _recorder(log_dir) if recorded else None
        try:
            return _measure(count, executor, period, priority, timeout, env, log_dir,
                            readers=2 if recorded else 1)
        finally:
            if recorder is not None:
                recorder.stop()


def _recorder(folder):
    """Start a recorder_node on the ping-pong topics; return its process."""
    params = Path(folder) / 'recorder.yaml'
    params.write_text(
        'recorder_node:\n  ros__parameters:\n'
        f'    output_dir: {json.dumps(str(Path(folder) / "bag"))}\n'
        f'    topics: {json.dumps([PING, PONG])}\n'
        f'    types: {json.dumps(["std_msgs/msg/Float64"] * 2)}\n')
    return NodeProcess('recorder_node', [params], log_dir=folder)


def _measure(count, executor, period, priority, timeout, env, log_dir, readers):
    """Run the pong side, then the ping side; return the ping side's round trips [s]."""
    pong = NodeProcess('pingpong', env=env)
    try:
        opts = {'count': int(count), 'executor': executor, 'period': float(period),
                'priority': int(priority), 'readers': int(readers)}
        env = dict(env, EHSERVO_PING=json.dumps(opts))
        pinger = NodeProcess('pingpong', env=env, log_dir=log_dir)
        code = pinger.wait(timeout)
        if code is None:
            pinger.stop()
        found = re.findall(r'^rtts=(\[.*\])$', pinger.output(), re.MULTILINE)
        if code != 0 or not found:
            raise RuntimeError(f'ping side failed (exit {code}): {pinger.output()[-2000:]}')
        return json.loads(found[-1])
    finally:
        pong.stop()


def main(args=None):
    """Run the pong side (or the ping side, see the module docstring)."""
    ensure_loopback()
    opts = os.environ.get('EHSERVO_PING')
    if opts:
        rtts = ping(**json.loads(opts))
        print('rtts=' + json.dumps(rtts), flush=True)
        return 0
    rclpy.init(args=args)
    node = None
    kind = 'events' if '--events' in sys.argv or os.environ.get('EHSERVO_PONG_EVENTS') \
        else 'single'
    try:
        node = PongNode()
        spin_until_done(node, kind,
                        priority=int(os.environ.get('EHSERVO_PINGPONG_PRIORITY') or 0))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
