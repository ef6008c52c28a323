"""
The stack over a veth between two network namespaces against the same stack on loopback.

``python benchmarks/two_hosts.py [--json] [--duration S] [--lockstep-duration S]
[--rounds N] [--controller KIND] [--priority P] [--rate R]`` (root: ``ehservo_ros/netns.py``)

In every round (``--rounds``, default 3), loopback and veth in alternating order so that
the machine's load drifts into both:

1. Real time, 1 kHz, recorder on (plant + recorder on host a, controller + command node on
   host b over the veth; all on this machine's loopback for the baseline): the plant's
   command latency (joint state published -> its command received, a round trip through
   the control law) p50/p99 and its missed deadlines.
2. Lockstep for ``--lockstep-duration`` s of plant time: steps/s.

JSON keys (medians over the rounds; ``rounds`` has every round): ``loopback`` and ``veth``
(``latency_p50_us``, ``latency_p99_us``, ``deadline_miss_pct``, ``plant_fault``: the trips of
any round, ``lockstep_steps_per_s``), ``ratio_p99`` (veth p99 / loopback p99, per round),
``ratio_p50``, ``ratio_steps_per_s`` (veth / loopback), ``ok`` (every run finished). With
``--rate`` (e.g. ``16mbit``) each round also runs the real-time experiment on the veth
shaped by a token bucket of that rate in both directions (``tc ... tbf``), beside the free
veth: ``veth_tbf`` (its latency, misses, fault and the buckets' ``overlimits``) and
``ratio_tbf_p99``, ``ratio_tbf_p50`` (shaped / free veth, per round).
Timings on a shared machine are noisy: read the ratios, not the absolute numbers.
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

from ehservo_ros.netns import netns_unavailable, run_split, TwoHosts  # noqa: E402,I100


def experiment(mode, duration, controller, priority):
    """Return the ``experiment:`` mapping of one benchmark run."""
    overrides = {'plant_node': {}, 'controller_node': {}, 'command_node': {}}
    if mode == 'realtime':
        overrides['plant_node']['node.sched_priority'] = priority
        overrides['controller_node']['node.sched_priority'] = priority
        overrides['command_node']['node.sched_priority'] = max(0, priority - 10)
    return {'name': f'two_hosts_{mode}', 'mode': mode, 'duration': duration, 'step': 0.001,
            'controller': controller, 'profile': 'sine',
            'signal': {'amplitude': math.radians(1.0), 'frequency': 13.0}, 'record': True,
            'timeout': 60 + 10 * duration, 'overrides': overrides}


def one(where, mode, args, tmp):
    """Run one experiment on loopback (``where == 'loopback'``), the veth or the shaped veth."""
    data = experiment(mode, args.duration if mode == 'realtime' else args.lockstep_duration,
                      args.controller, args.priority)
    out = Path(tmp) / f'{where}_{mode}'
    if where in ('veth', 'veth_tbf'):
        with TwoHosts() as net:
            if where == 'veth_tbf':
                net.limit_rate(args.rate)
            code, summary = run_split(data, out, net)
            summary['overlimits'] = sum(q['overlimits'] for q in net.shaping().values())
    else:
        code, summary = run_split(data, out)
    if code != 0:
        print(f'{where} {mode}: FAILED: {summary["failure"]} (logs in {out})', file=sys.stderr)
    return code == 0, summary.get('plant_stats') or {}, summary


def median(values):
    """Return the median of the values that are not None (None if there are none)."""
    values = sorted(v for v in values if v is not None)
    if not values:
        return None
    mid = len(values) // 2
    return values[mid] if len(values) % 2 else 0.5 * (values[mid - 1] + values[mid])


def ratio(a, b):
    """Return a / b, or None when either is missing."""
    return a / b if a is not None and b else None


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[1])
    parser.add_argument('--json', action='store_true')
    parser.add_argument('--duration', type=float, default=5.0, help='real time [s]')
    parser.add_argument('--lockstep-duration', type=float, default=2.0,
                        help='lockstep plant time [s]')
    parser.add_argument('--rounds', type=int, default=3,
                        help='rounds (medians are reported, every round under rounds)')
    parser.add_argument('--controller', default='smc_plus')
    parser.add_argument('--priority', type=int, default=50,
                        help='SCHED_FIFO of plant and controller in real time (0: normal)')
    parser.add_argument('--rate', default=None,
                        help='also run real time on the veth shaped to this rate (tc tbf, '
                        "e.g. '16mbit')")
    args = parser.parse_args(argv)
    reason = netns_unavailable()
    if reason:
        print(f'two_hosts: {reason}', file=sys.stderr)
        return 2
    result = {'controller': args.controller, 'priority': args.priority, 'rate': args.rate,
              'ok': True, 'rounds': []}
    places = ('loopback', 'veth') + (('veth_tbf',) if args.rate else ())
    with tempfile.TemporaryDirectory(prefix='two_hosts_') as tmp:
        for r in range(args.rounds):
            # alternate the order: a load that drifts during a round hits every side
            order = places if r % 2 == 0 else places[::-1]
            this = {}
            for where in order:
                ok, st, summary = one(where, 'realtime', args, Path(tmp) / str(r))
                ok2, lst = True, {}
                if where != 'veth_tbf':
                    ok2, lst, _ = one(where, 'lockstep', args, Path(tmp) / str(r))
                steps = st.get('steps') or 0
                result['ok'] = result['ok'] and ok and ok2
                this[where] = {
                    'latency_p50_us': st.get('latency_p50_us'),
                    'latency_p99_us': st.get('latency_p99_us'),
                    'deadline_miss_pct': 100.0 * st.get('missed_deadlines', 0) / steps
                    if steps else None,
                    'steps': steps,
                    'plant_fault': st.get('fault'),
                }
                if where == 'veth_tbf':
                    this[where]['overlimits'] = summary.get('overlimits')
                else:
                    this[where]['lockstep_steps_per_s'] = lst.get('steps_per_s')
            lo, ve = this['loopback'], this['veth']
            this['ratio_p99'] = ratio(ve['latency_p99_us'], lo['latency_p99_us'])
            this['ratio_p50'] = ratio(ve['latency_p50_us'], lo['latency_p50_us'])
            this['ratio_steps_per_s'] = ratio(ve['lockstep_steps_per_s'],
                                              lo['lockstep_steps_per_s'])
            if args.rate:
                sh = this['veth_tbf']
                this['ratio_tbf_p99'] = ratio(sh['latency_p99_us'], ve['latency_p99_us'])
                this['ratio_tbf_p50'] = ratio(sh['latency_p50_us'], ve['latency_p50_us'])
            result['rounds'].append(this)
    rounds = result['rounds']
    for where in places:
        result[where] = {key: median([x[where][key] for x in rounds])
                         for key in rounds[0][where] if key != 'plant_fault'}
        faults = sorted({x[where]['plant_fault'] for x in rounds} - {'none'})
        result[where]['plant_fault'] = ', '.join(faults) or 'none'
    for key in ('ratio_p99', 'ratio_p50', 'ratio_steps_per_s') + (
            ('ratio_tbf_p99', 'ratio_tbf_p50') if args.rate else ()):
        result[key] = median([x[key] for x in rounds])
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for where in places:
            r = result[where]
            print(f'{where:8s}: latency p50 {r["latency_p50_us"]} us, p99 '
                  f'{r["latency_p99_us"]} us, misses {r["deadline_miss_pct"]} %, fault '
                  f'{r["plant_fault"]}, lockstep {r.get("lockstep_steps_per_s")} steps/s')
        print(f'ratio_p99 {result["ratio_p99"]}, ratio_steps_per_s '
              f'{result["ratio_steps_per_s"]}')
    return 0 if result['ok'] else 1


if __name__ == '__main__':
    sys.exit(main())
