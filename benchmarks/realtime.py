"""
Real-time mode at 1 kHz: deadline misses and command latency against a bare ping-pong.

``python benchmarks/realtime.py [--json] [--duration S] [--rounds N] [--priority P]
[--executor single|events|both] [--controller KIND] [--set NODE:PARAM=VALUE]``

Per round, for each executor kind:

1. Ping-pong baselines (two processes, the stack's QoS and executor): paced at the stack's
   1 kHz from a timer with the stack's SCHED_FIFO priority (like for like: each ping leaves a
   waiting process, as each joint state does), and back to back at normal priority (the
   middleware's best case, ``pingpong_b2b_*``). Both run before and after the stack; their
   samples are pooled.
2. The stack in real time (plant and controller at 1 kHz on wall-clock timers at SCHED_FIFO
   ``--priority`` where permitted, command node 10 below, recorder at normal priority when
   installed) for ``--duration``
   s. The plant measures, for every step, the time from publishing the joint state to
   receiving the command computed from it (the command latency: plant -> controller ->
   plant, a round trip through the control law; commands are paired with states by
   :class:`ehservo_ros.nodes.loopstats.AnswerTracker`), and counts a missed deadline when
   that command has not arrived by the next 1 kHz tick (the plant then steps with the
   previous command).

Each key is the median over ``--rounds`` (default 3) rounds; ``rounds`` lists the key figures
of every round. ``--executor both`` runs the SingleThreadedExecutor, then
rclpy.experimental.EventsExecutor, in every node and in the ping-pong.

JSON keys (per executor under its name when both are run, else top level):
``deadline_miss_pct`` (target < 1), ``latency_p50_us``, ``latency_p99_us``,
``pingpong_p99_us`` (target latency_p99_us <= 1.5 * pingpong_p99_us; ``p99_ratio`` is that
quotient), ``pingpong_p50_us``, ``pingpong_b2b_p50_us``, ``pingpong_b2b_p99_us``,
``state_age_p50_us``/``p99_us`` (joint state on arrival at the controller: the first half of
the round trip), ``controller_compute_mean_us``, ``period_jitter_us``, ``steps``,
``plant_faults``; top level also ``priority``, ``recorder``, ``controller``.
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
from ehservo_ros.nodes.pingpong import measure as pingpong  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402


STEP = 0.001


def stack(duration, executor, out, controller, priority=0, sets=()):
    """Run the stack in real time; return the run summary."""
    overrides = {n: {'node.executor': executor}
                 for n in ('plant_node', 'controller_node', 'command_node', 'recorder_node')}
    del overrides['recorder_node']['node.executor']
    for node in ('plant_node', 'controller_node'):
        overrides[node]['node.sched_priority'] = priority
    # the reference is on the data path too: below the loop, above everything else
    overrides['command_node']['node.sched_priority'] = max(0, priority - 10)
    for item in sets:
        name, _, value = item.partition('=')
        node, _, key = name.partition(':')
        overrides[node][key] = yaml.safe_load(value)
    exp = Experiment({'name': f'bench_realtime_{executor}', 'mode': 'realtime',
                      'duration': duration, 'step': STEP, 'controller': controller,
                      'profile': 'sine',
                      'signal': {'amplitude': math.radians(1.0), 'frequency': 13.0},
                      'record': True, 'timeout': 60 + 5 * duration, 'overrides': overrides})
    code, summary = run_experiment(exp, out, log=lambda *a: None)
    if code != 0:
        raise SystemExit(f'stack run failed: {summary["failure"]} (logs in {out})')
    return summary


def controller_stats(summary):
    """Return the controller's last diagnostics recorded in the run's bag ({} if none)."""
    if not summary.get('bag'):
        return {}
    from ehservo_ros.analysis.bagdata import read_bag
    last = {}
    for _, name, _, values in read_bag(summary['bag']).diagnostics:
        if name == 'ehservo/controller_node':
            last = values
    out = {}
    for key, value in last.items():
        try:
            out[key] = float(value)
        except (TypeError, ValueError):
            out[key] = value
    return out


def measure(executor, args, tmp):
    """Return the metrics of one executor kind."""
    # the baselines before and after the stack run (the load of a shared machine drifts):
    # paced at the stack's rate with its executor and priority (like for like), and
    # back to back at normal priority (the middleware's best case)
    paced = pingpong(args.pingpong, executor, period=STEP, priority=args.priority)
    b2b = pingpong(args.pingpong, executor)
    summary = stack(args.duration, executor, Path(tmp) / executor, args.controller,
                    args.priority, args.set)
    paced = np.array(paced + pingpong(args.pingpong, executor, period=STEP,
                                      priority=args.priority))
    b2b = np.array(b2b + pingpong(args.pingpong, executor))
    st = summary['plant_stats'] or {}
    ctl = controller_stats(summary)
    steps = st.get('steps') or 0
    return {
        'deadline_miss_pct': 100.0 * st.get('missed_deadlines', 0) / steps if steps else None,
        'latency_p50_us': st.get('latency_p50_us'),
        'latency_p99_us': st.get('latency_p99_us'),
        'pingpong_p50_us': float(np.percentile(paced, 50) * 1e6),
        'pingpong_p99_us': float(np.percentile(paced, 99) * 1e6),
        'pingpong_b2b_p50_us': float(np.percentile(b2b, 50) * 1e6),
        'pingpong_b2b_p99_us': float(np.percentile(b2b, 99) * 1e6),
        'period_jitter_us': st.get('period_jitter_us'),
        'period_mean_us': st.get('period_mean_us'),
        'plant_compute_mean_us': st.get('compute_mean_us'),
        'steps': steps,
        # a loop this late can destabilise the axis: a trip ends the meaningful part
        'plant_fault': st.get('fault'),
        'controller_compute_mean_us': ctl.get('compute_mean_us'),
        'controller_compute_p99_us': ctl.get('compute_p99_us'),
        'controller_late_states': ctl.get('late_states'),
        'state_age_p50_us': ctl.get('latency_p50_us'),
        'state_age_p99_us': ctl.get('latency_p99_us'),
        'commands_received': st.get('input_ok'),
    }


def combine(rounds):
    """Return the median of every numeric key over the rounds, with the rounds' key figures."""
    out = {}
    for key, value in rounds[0].items():
        values = [r[key] for r in rounds if isinstance(r.get(key), (int, float))
                  and not isinstance(r.get(key), bool)]
        if isinstance(value, (int, float)) and not isinstance(value, bool) and values:
            out[key] = float(np.median(values))
        else:
            out[key] = value
    for r in rounds:
        r['p99_ratio'] = r['latency_p99_us'] / r['pingpong_p99_us']
    out['p99_ratio'] = float(np.median([r['p99_ratio'] for r in rounds]))
    out['plant_faults'] = [r['plant_fault'] for r in rounds]
    out['rounds'] = [{k: r[k] for k in ('deadline_miss_pct', 'latency_p99_us',
                                        'pingpong_p99_us', 'p99_ratio')} for r in rounds]
    return out


def main(argv=None):
    """Run the benchmark; print a table or JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--json', action='store_true', help='print JSON only')
    parser.add_argument('--duration', type=float, default=5.0, help='run time [s]')
    parser.add_argument('--rounds', type=int, default=3,
                        help='baseline + stack rounds per executor (medians reported)')
    parser.add_argument('--pingpong', type=int, default=2000, help='round trips per baseline')
    parser.add_argument('--controller', default='smc_plus', help='controller kind')
    parser.add_argument('--executor', choices=('single', 'events', 'both'), default='both')
    parser.add_argument('--priority', type=int, default=50,
                        help='SCHED_FIFO priority of plant, controller and ping-pong, command '
                        'node 10 below (0: normal scheduling)')
    parser.add_argument('--set', action='append', default=[], metavar='NODE:PARAM=VALUE',
                        help='a further parameter, e.g. plant_node:node.realtime_take=poll')
    parser.add_argument('--out', help='keep the runs (logs, bags) in this folder')
    args = parser.parse_args(argv)
    kinds = ['single', 'events'] if args.executor == 'both' else [args.executor]
    with tempfile.TemporaryDirectory() as tmp:
        results = {k: combine([measure(k, args, Path(args.out or tmp) / f'round{r}')
                               for r in range(args.rounds)]) for k in kinds}
    if len(kinds) == 1:
        result = results[kinds[0]]
    else:
        result = dict(results['single'])
        result['events'] = results['events']
    result.update(recorder=recorder_available(), controller=args.controller,
                  priority=args.priority, rounds_per_executor=args.rounds)
    if args.json:
        print(json.dumps(result))
    else:
        for kind in kinds:
            print(f'[{kind}] (median of {args.rounds} rounds)')
            for key, value in results[kind].items():
                print(f'  {key:28s} {value:.4g}' if isinstance(value, float) else
                      f'  {key:28s} {value}')
        print(f'recorder: {result["recorder"]}, priority: {args.priority}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
