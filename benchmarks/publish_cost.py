"""
What one publish costs the publishing node, by number of subscribing processes.

``python benchmarks/publish_cost.py [--json] [--count N] [--subscribers 0 1 2]``

Publishes ``sensor_msgs/JointState`` (one joint, as plant_node does) with the stack's state
QoS (reliable, keep-last 1000, transient-local) at 1 kHz and times each ``publish()`` call,
with 0, 1 and 2 other processes subscribed. Every subscriber on the joint state topic
(the controller, the recorder) is paid for inside the plant's publish, on the real-time
critical path. JSON: ``{"<n>": {"p50_us": .., "p99_us": ..}}`` per subscriber count and
``per_subscriber_p50_us`` (the slope).
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ehservo_ros.rosenv import child_env, ensure_loopback  # noqa: E402

ensure_loopback()
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 101))

from ehservo_ros.nodes.common import data_qos  # noqa: E402,I100
import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

TOPIC = '/bench_publish_cost'
SUBSCRIBER = f"""
import sys, time
sys.path.insert(0, {str(ROOT)!r})
import rclpy
from rclpy.executors import ExternalShutdownException
from ehservo_ros.nodes.common import data_qos
from sensor_msgs.msg import JointState
rclpy.init()
node = rclpy.create_node('bench_subscriber')
node.create_subscription(JointState, {TOPIC!r}, lambda msg: None, data_qos())
end = time.monotonic() + float(sys.argv[1])
try:
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)
except (KeyboardInterrupt, ExternalShutdownException):
    pass  # stopped by the benchmark (SIGTERM)
"""


def measure(node, subscribers, count):
    """Return the publish times [s] with ``subscribers`` subscribing processes."""
    procs = [subprocess.Popen([sys.executable, '-c', SUBSCRIBER, str(count / 1000 + 30)],
                              env=child_env()) for _ in range(subscribers)]
    pub = node.create_publisher(JointState, TOPIC, data_qos(transient_local=True))
    try:
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() < subscribers and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        time.sleep(0.5)
        msg = JointState()
        msg.name = ['axis']
        times = []
        for k in range(count):
            msg.position, msg.velocity, msg.effort = [float(k)], [0.0], [0.0]
            start = time.perf_counter()
            pub.publish(msg)
            times.append(time.perf_counter() - start)
            time.sleep(0.001)
        return times
    finally:
        node.destroy_publisher(pub)
        for p in procs:
            p.terminate()
            p.wait(10)


def main(argv=None):
    """Run the benchmark; print a table or JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--json', action='store_true', help='print JSON only')
    parser.add_argument('--count', type=int, default=3000, help='publishes per case')
    parser.add_argument('--subscribers', type=int, nargs='+', default=[0, 1, 2])
    args = parser.parse_args(argv)
    rclpy.init()
    node = rclpy.create_node('bench_publisher')
    result = {}
    try:
        for n in args.subscribers:
            t = np.array(measure(node, n, args.count)) * 1e6
            result[str(n)] = {'p50_us': float(np.percentile(t, 50)),
                              'p99_us': float(np.percentile(t, 99))}
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    ns = sorted(args.subscribers)
    if len(ns) > 1:
        p50 = [result[str(n)]['p50_us'] for n in ns]
        result['per_subscriber_p50_us'] = float(np.polyfit(ns, p50, 1)[0])
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f'{key:24s} {value}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
