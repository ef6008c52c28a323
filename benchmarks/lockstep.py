"""
Lockstep throughput of the full stack against a bare rclpy ping-pong, measured in one run.

``python benchmarks/lockstep.py [--json] [--duration S] [--controller KIND]``

1. Ping-pong baseline: two processes echo a ``std_msgs/Float64`` with the stack's QoS
   (reliable, keep-last 1000); round trips per second over ``--pingpong`` round trips.
2. The stack: ``ehservo run`` machinery in lockstep (plant, controller, command node, and the
   recorder when it is installed) for ``--duration`` s of plant time; steps per second of the
   plant's stepping phase (start-up excluded), from the plant's own log.
3. Context: the cost of one core plant step (``PlantSimulator.step``) in this process; the
   same ping-pong with the stack's recorder_node recording both topics (what recording alone
   costs a round trip); the stack once more without the recorder.

The ping-pong uses the stack's executor (rclpy.experimental.EventsExecutor, every node's
default) and ``--priority`` (SCHED_FIFO for plant, controller and both ping-pong sides; 0:
normal scheduling, the default, as ``ehservo run`` runs lockstep).

JSON keys: ``steps_per_s``, ``pingpong_rt_per_s``, ``ratio`` (= steps_per_s /
pingpong_rt_per_s; target >= 0.5; the ping-pong runs before and after the stack and
``pingpong_rt_per_s`` pools both), ``pingpong_single_rt_per_s`` and ``ratio_vs_single``
(the same against a SingleThreadedExecutor ping-pong), ``pingpong_recorded_rt_per_s`` and
``ratio_vs_recorded`` (against the recorded ping-pong, before and after pooled),
``steps_per_s_unrecorded`` and ``ratio_unrecorded`` (the stack without the recorder, against
the bare ping-pong), and ``pingpong_before_rt_per_s``, ``pingpong_after_rt_per_s``,
``plant_step_us``, ``recorder``, ``controller``, ``priority``, ``executor``.
"""

import argparse
import json
import math
import os
from pathlib import Path
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ehservo_ros.rosenv import ensure_loopback  # noqa: E402

ensure_loopback()
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 101))

from ehservo_ros.cli.run import Experiment, recorder_available, run_experiment  # noqa: E402,I100
from ehservo_ros.core.plant import PlantSimulator  # noqa: E402
from ehservo_ros.core.plant_params import load_plant_params  # noqa: E402
from ehservo_ros.nodes.pingpong import measure as pingpong  # noqa: E402


def plant_step_us(n=300):
    """Return the mean cost of one core plant step [us]."""
    sim = PlantSimulator(load_plant_params(ROOT / 'config' / 'plant.yaml'))
    start = time.perf_counter()
    for k in range(n):
        sim.step(math.sin(0.01 * k))
    return (time.perf_counter() - start) / n * 1e6


def stack(duration, controller, out, priority=0, *, record=True, executor='events'):
    """Run the stack in lockstep; return the run summary."""
    exp = Experiment({'name': 'bench_lockstep', 'mode': 'lockstep', 'duration': duration,
                      'step': 0.001, 'controller': controller, 'profile': 'sine',
                      'signal': {'amplitude': math.radians(1.0), 'frequency': 13.0},
                      'record': record, 'timeout': 60 + 200 * duration,
                      'overrides': {
                          'plant_node': {'node.sched_priority': priority,
                                         'node.executor': executor},
                          'controller_node': {'node.sched_priority': priority,
                                              'node.executor': executor},
                          'command_node': {'node.executor': executor}}})
    code, summary = run_experiment(exp, out, log=lambda *a: None)
    if code != 0:
        raise SystemExit(f'stack run failed: {summary["failure"]} (logs in {out})')
    return summary


def main(argv=None):
    """Run the benchmark; print a table or JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--json', action='store_true', help='print JSON only')
    parser.add_argument('--duration', type=float, default=2.0, help='plant time [s]')
    parser.add_argument('--pingpong', type=int, default=3000, help='round trips')
    parser.add_argument('--controller', default='pid', help='controller kind')
    parser.add_argument('--executor', choices=('events', 'single'), default='events',
                        help="the stack's executor (node.executor of plant, controller and "
                        'command node); the ping-pongs stay as they are')
    parser.add_argument('--priority', type=int, default=0,
                        help='SCHED_FIFO priority of plant, controller and ping-pong '
                        '(0: normal scheduling)')
    parser.add_argument('--out', help='folder for the stack run (default: a temp folder)')
    args = parser.parse_args(argv)
    # the baseline before and after the stack run: on a shared machine the load drifts
    # with the stack's executor (EventsExecutor, the nodes' default) and, for reference, rclpy's
    # default SingleThreadedExecutor
    before = pingpong(args.pingpong, 'events', priority=args.priority)
    recorded = pingpong(args.pingpong, 'events', priority=args.priority, recorded=True)
    single = pingpong(args.pingpong, 'single', priority=args.priority)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out) if args.out else Path(tmp) / 'run'
        summary = stack(args.duration, args.controller, out, args.priority,
                        executor=args.executor)
        bare = stack(args.duration, args.controller, Path(tmp) / 'unrecorded', args.priority,
                     executor=args.executor, record=False)
    after = pingpong(args.pingpong, 'events', priority=args.priority)
    recorded += pingpong(args.pingpong, 'events', priority=args.priority, recorded=True)
    single += pingpong(args.pingpong, 'single', priority=args.priority)
    rt_per_s = (len(before) + len(after)) / (sum(before) + sum(after))
    single_rt_per_s = len(single) / sum(single)
    recorded_rt_per_s = len(recorded) / sum(recorded)
    steps = summary['steps_per_s']
    unrecorded = bare['steps_per_s']
    result = {
        'steps_per_s': steps,
        'pingpong_rt_per_s': rt_per_s,
        'pingpong_before_rt_per_s': len(before) / sum(before),
        'pingpong_after_rt_per_s': len(after) / sum(after),
        'ratio': steps / rt_per_s if steps else None,
        'pingpong_single_rt_per_s': single_rt_per_s,
        'ratio_vs_single': steps / single_rt_per_s if steps else None,
        'pingpong_recorded_rt_per_s': recorded_rt_per_s,
        'ratio_vs_recorded': steps / recorded_rt_per_s if steps else None,
        'steps_per_s_unrecorded': unrecorded,
        'ratio_unrecorded': unrecorded / rt_per_s if unrecorded else None,
        'plant_step_us': plant_step_us(),
        'recorder': recorder_available(),
        'controller': args.controller,
        'priority': args.priority,
        'executor': args.executor,
        'steps': summary['steps'],
        'plant_compute_mean_us': (summary.get('plant_stats') or {}).get('compute_mean_us'),
        'plant_latency_p50_us': (summary.get('plant_stats') or {}).get('latency_p50_us'),
    }
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f'{key:28s} {value:.4g}' if isinstance(value, float) else
                  f'{key:28s} {value}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
