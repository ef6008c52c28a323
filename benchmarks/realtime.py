"""
Real-time mode at 1 kHz: deadline misses and command latency against a bare ping-pong.

``python benchmarks/realtime.py [--json] [--duration S] [--executor single|events|both]``

1. Ping-pong baseline (two processes, the stack's QoS): p50/p99 round trip.
2. The stack in real time (plant and controller at 1 kHz on wall-clock timers, command node,
   recorder when installed) for ``--duration`` s. The plant measures, for every step, the
   time from publishing the joint state to receiving the command computed from it (the
   command latency: plant -> controller -> plant, a round trip through the control law), and
   counts a missed deadline when that command has not arrived by the next 1 kHz tick (the
   plant then holds the previous command).

Run once per executor kind (``--executor both``: the default SingleThreadedExecutor, then
rclpy.experimental.EventsExecutor in every node and in the ping-pong).

JSON keys (per executor under its name when both are run, else top level):
``deadline_miss_pct`` (target < 1), ``latency_p50_us``, ``latency_p99_us``,
``pingpong_p99_us`` (target latency_p99_us <= 1.5 * pingpong_p99_us), ``pingpong_p50_us``,
``period_jitter_us``, ``steps``.
"""

import argparse
import json
import math
import os
from pathlib import Path
import sys
import tempfile

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ehservo_ros.rosenv import ensure_loopback  # noqa: E402

ensure_loopback()
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 101))

from ehservo_ros.cli.run import Experiment, recorder_available, run_experiment  # noqa: E402,I100
from ehservo_ros.nodes.pingpong import ping  # noqa: E402
from ehservo_ros.nodes.procs import NodeProcess  # noqa: E402
import numpy as np  # noqa: E402


def pingpong(count, executor):
    """Return the round trips of ``count`` pings [s] (pong in a child process)."""
    env = {'EHSERVO_PONG_EVENTS': '1'} if executor == 'events' else None
    pong = NodeProcess('pingpong', env=env)
    try:
        return ping(count, executor=executor)
    finally:
        pong.stop()


def stack(duration, executor, out, controller):
    """Run the stack in real time; return the run summary."""
    overrides = {n: {'node.executor': executor}
                 for n in ('plant_node', 'controller_node', 'command_node')}
    exp = Experiment({'name': f'bench_realtime_{executor}', 'mode': 'realtime',
                      'duration': duration, 'step': 0.001, 'controller': controller,
                      'profile': 'sine',
                      'signal': {'amplitude': math.radians(1.0), 'frequency': 13.0},
                      'record': True, 'timeout': 60 + 5 * duration, 'overrides': overrides})
    code, summary = run_experiment(exp, out, log=lambda *a: None)
    if code != 0:
        raise SystemExit(f'stack run failed: {summary["failure"]} (logs in {out})')
    return summary


def measure(executor, args, tmp):
    """Return the metrics of one executor kind."""
    # the baseline before and after the stack run (the load of a shared machine drifts)
    rtts = pingpong(args.pingpong, executor)
    summary = stack(args.duration, executor, Path(tmp) / executor, args.controller)
    rtts = np.array(rtts + pingpong(args.pingpong, executor))
    st = summary['plant_stats'] or {}
    steps = st.get('steps') or 0
    return {
        'deadline_miss_pct': 100.0 * st.get('missed_deadlines', 0) / steps if steps else None,
        'latency_p50_us': st.get('latency_p50_us'),
        'latency_p99_us': st.get('latency_p99_us'),
        'pingpong_p50_us': float(np.percentile(rtts, 50) * 1e6),
        'pingpong_p99_us': float(np.percentile(rtts, 99) * 1e6),
        'period_jitter_us': st.get('period_jitter_us'),
        'period_mean_us': st.get('period_mean_us'),
        'plant_compute_mean_us': st.get('compute_mean_us'),
        'steps': steps,
        # a loop this late can destabilise the axis: a trip ends the meaningful part
        'plant_fault': st.get('fault'),
        'commands_received': st.get('input_ok'),
    }


def main(argv=None):
    """Run the benchmark; print a table or JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--json', action='store_true', help='print JSON only')
    parser.add_argument('--duration', type=float, default=5.0, help='run time [s]')
    parser.add_argument('--pingpong', type=int, default=3000, help='round trips')
    parser.add_argument('--controller', default='pid', help='controller kind')
    parser.add_argument('--executor', choices=('single', 'events', 'both'), default='both')
    parser.add_argument('--out', help='keep the runs (logs, bags) in this folder')
    args = parser.parse_args(argv)
    kinds = ['single', 'events'] if args.executor == 'both' else [args.executor]
    with tempfile.TemporaryDirectory() as tmp:
        results = {k: measure(k, args, args.out or tmp) for k in kinds}
    if len(kinds) == 1:
        result = results[kinds[0]]
    else:
        result = dict(results['single'])
        result['events'] = results['events']
    result['recorder'] = recorder_available()
    result['controller'] = args.controller
    if args.json:
        print(json.dumps(result))
    else:
        for kind in kinds:
            print(f'[{kind}]')
            for key, value in results[kind].items():
                print(f'  {key:24s} {value:.4g}' if isinstance(value, float) else
                      f'  {key:24s} {value}')
        print(f'recorder: {result["recorder"]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
