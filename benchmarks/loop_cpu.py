"""
The CPU floor of rclpy at 1 kHz: a bare timer-driven publisher and one subscriber.

``python benchmarks/loop_cpu.py [--json] [--seconds S]``

Two processes exchange ``std_msgs/Float64`` at 1 kHz (the publisher's timer, the
subscriber's callback; nothing else) with each executor kind; each reports the CPU it used
over ``S`` seconds after a 2 s warm-up, from its own process clock (every thread, the
middleware's too), as % of one core: a ratio of CPU to wall time, which the machine's
load changes little. It is the floor under each 1 kHz topic of the stack: compare it with
``cpu_pct`` of ``benchmarks/realtime.py`` (plant, controller and command node each
publish one topic and take one or two at 1 kHz). JSON: ``{"events": {"publisher_pct",
"subscriber_pct", "received"}, "single": {...}, "ratio_single_vs_events"}``.
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ehservo_ros.rosenv import child_env, ensure_loopback  # noqa: E402

ensure_loopback()
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 101))

ROLE = r"""
import json, sys, time
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from std_msgs.msg import Float64
role, kind, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
rclpy.init()
node = rclpy.create_node('loop_cpu_' + role)
received = [0]
if role == 'publisher':
    pub = node.create_publisher(Float64, '/loop_cpu', 100)
    msg = Float64(data=1.0)
    node.create_timer(0.001, lambda: pub.publish(msg))
else:
    node.create_subscription(Float64, '/loop_cpu', lambda m: received.__setitem__(
        0, received[0] + 1), 100)
executor = EventsExecutor() if kind == 'events' else SingleThreadedExecutor()
executor.add_node(node)


def spin(duration):
    end = time.monotonic() + duration
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.1)


spin(2.0)
cpu, wall = time.process_time(), time.monotonic()
start = received[0]
spin(seconds)
print(json.dumps({'pct': 100.0 * (time.process_time() - cpu) / (time.monotonic() - wall),
                  'received': received[0] - start}))
"""


def measure(kind, seconds):
    """Return the publisher's and the subscriber's CPU [% of a core] with executor ``kind``."""
    procs = {role: subprocess.Popen([sys.executable, '-c', ROLE, role, kind, str(seconds)],
                                    env=child_env(), stdout=subprocess.PIPE, text=True)
             for role in ('subscriber', 'publisher')}
    out = {role: json.loads(p.communicate(timeout=seconds + 60)[0]) for role, p in
           procs.items()}
    return {'publisher_pct': out['publisher']['pct'], 'subscriber_pct': out['subscriber']['pct'],
            'received': out['subscriber']['received']}


def main(argv=None):
    """Measure both executors; print JSON or a table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--json', action='store_true', help='print JSON only')
    parser.add_argument('--seconds', type=float, default=8.0, help='measured time [s]')
    args = parser.parse_args(argv)
    out = {kind: measure(kind, args.seconds) for kind in ('events', 'single')}
    out['ratio_single_vs_events'] = (
        (out['single']['publisher_pct'] + out['single']['subscriber_pct'])
        / (out['events']['publisher_pct'] + out['events']['subscriber_pct']))
    if args.json:
        print(json.dumps(out))
        return 0
    for kind in ('events', 'single'):
        r = out[kind]
        print(f'{kind:7s} publisher {r["publisher_pct"]:5.1f} %  subscriber '
              f'{r["subscriber_pct"]:5.1f} % of a core ({r["received"]} received)')
    print(f'single / events: {out["ratio_single_vs_events"]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
