"""
Soak run of the whole stack in real time: deadline misses, memory growth and message loss.

``python benchmarks/soak.py [--json] [--seconds N] [--controller KIND] [--executor KIND]``

Runs plant, controller, command node and recorder (``ehservo run``'s machinery, real time,
1 kHz, a slow 1 deg sine) for ``--seconds`` (default 180) and samples the resident memory
(RSS, psutil) of every node process once a second. Reported, with the targets of issue 7:

* ``deadline_miss_pct``: share of plant ticks whose command had not arrived by the next tick
  (plant_node's ``missed_deadlines`` / ``steps``).
* ``rss_growth_pct``: per node, the median RSS over the last 20 % of the run against the
  median over 10-30 % of it (after start-up); target: every node within 5 %.
* ``lost``: joint states published (plant_node's ``steps``: one state per tick) minus
  joint states recorded (the bag's ``metadata.yaml``); target 0. For ``/valve_command``
  only ``commands_recorded_minus_received`` is given: the bag's count minus the commands
  the plant took (it stops taking at ``stop_time`` while the controller still answers the
  last states, so a small positive number is expected and is not a loss).

Before the run a ROS domain with no other node on it is chosen (``ROS_DOMAIN_ID``, tried
in turn): on a shared machine another stack on the same domain would be recorded too.
``foreign_traffic`` says if it happened anyway (more joint states recorded than published,
or ``/clock`` recorded in real time, where the stack publishes none).

Not part of the test suite (it takes minutes); timings on a shared machine are noisy.
"""

import argparse
import json
import math
import os
from pathlib import Path
import sys
import tempfile
import threading
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ehservo_ros.rosenv import ensure_loopback  # noqa: E402

ensure_loopback()

from ehservo_ros.cli.run import Experiment, run_experiment  # noqa: E402,I100
import numpy as np  # noqa: E402
import psutil  # noqa: E402
import yaml  # noqa: E402

NODES = ('plant_node', 'controller_node', 'command_node', 'recorder_node')
TARGET_RSS_PCT = 5.0


def quiet_domain(tries=8, listen=1.5):
    """Return a ROS_DOMAIN_ID on which no node is seen for ``listen`` s (set in os.environ)."""
    import rclpy
    first = int(os.environ.get('ROS_DOMAIN_ID') or 1 + os.getpid() % 101)
    for i in range(tries):
        domain = 1 + (first - 1 + 13 * i) % 101
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain)
        try:
            node = rclpy.create_node('soak_probe', context=context)
            time.sleep(listen)
            others = [n for n in node.get_node_names() if n != 'soak_probe']
            node.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)
        if not others:
            os.environ['ROS_DOMAIN_ID'] = str(domain)
            return domain
    raise SystemExit(f'soak: no quiet ROS domain found in {tries} tries')


def node_processes():
    """Return ``{node: psutil.Process}`` of this process's node children."""
    out = {}
    for child in psutil.Process().children(recursive=True):
        try:
            cmd = ' '.join(child.cmdline())
        except psutil.Error:
            continue
        for node in NODES:
            if f'ehservo_ros.nodes.{node}' in cmd:
                out[node] = child
    return out


def sample_rss(stop, samples, period=1.0):
    """Sample every node's RSS [bytes] into ``samples[node]`` as ``(t, rss)`` until stop."""
    t0 = time.monotonic()
    procs = {}
    while not stop.wait(period):
        if len(procs) < len(NODES):
            procs.update(node_processes())
        for node, proc in procs.items():
            try:
                samples.setdefault(node, []).append((time.monotonic() - t0,
                                                     proc.memory_info().rss))
            except psutil.Error:
                pass


def growth(series, seconds):
    """Return the RSS growth [%] from 10-30 % of the run to its last 20 %, and the medians."""
    early = [r for t, r in series if 0.1 * seconds <= t <= 0.3 * seconds]
    late = [r for t, r in series if t >= 0.8 * seconds]
    if not early or not late:
        return None, None, None
    a, b = float(np.median(early)), float(np.median(late))
    return 100.0 * (b - a) / a, a, b


def recorded_counts(bag):
    """Return ``{topic: message_count}`` from a bag's metadata.yaml."""
    meta = yaml.safe_load((Path(bag) / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    return {t['topic_metadata']['name']: t['message_count']
            for t in info['topics_with_message_count']}


def soak(seconds, controller, executor, out, priority=0):
    """Run the soak; return the result dict."""
    overrides = {n: {'node.executor': executor}
                 for n in ('plant_node', 'controller_node', 'command_node')}
    for node in ('plant_node', 'controller_node'):
        overrides[node]['node.sched_priority'] = priority
    # the reference is on the data path too: below the loop, above everything else
    overrides['command_node']['node.sched_priority'] = max(0, priority - 10)
    # no step before controller and recorder listen: every state published can be recorded
    overrides['plant_node']['node.realtime_wait_subscribers'] = 2
    exp = Experiment({'name': 'soak', 'mode': 'realtime', 'duration': seconds,
                      'controller': controller, 'profile': 'sine',
                      'signal': {'amplitude': math.radians(1.0), 'frequency': 1.0},
                      'record': True, 'timeout': 120 + 2 * seconds, 'overrides': overrides})
    samples, stop = {}, threading.Event()
    sampler = threading.Thread(target=sample_rss, args=(stop, samples), daemon=True)
    sampler.start()
    try:
        code, summary = run_experiment(exp, out, log=lambda *a: None)
    finally:
        stop.set()
        sampler.join(5)
    st = summary.get('plant_stats') or {}
    steps = st.get('steps') or 0
    rss = {}
    for node in NODES:
        pct, first, last = growth(samples.get(node, []), seconds)
        rss[node] = {'growth_pct': pct, 'early_mb': first and first / 2 ** 20,
                     'late_mb': last and last / 2 ** 20,
                     'samples': len(samples.get(node, []))}
    received = sum(st.get(f'input_{k}', 0) for k in ('ok', 'clamped', 'non_finite', 'absurd'))
    recorded = recorded_counts(summary['bag']) if summary.get('bag') else {}
    lost = steps - recorded.get('/joint_states', 0)
    worst = max((v['growth_pct'] for v in rss.values() if v['growth_pct'] is not None),
                default=None)
    return {
        'exit_code': code,
        'seconds': seconds,
        'controller': controller,
        'executor': executor,
        'steps': steps,
        'deadline_miss_pct': 100.0 * st.get('missed_deadlines', 0) / steps if steps else None,
        'plant_fault': st.get('fault'),
        'rss_growth_pct': {n: v['growth_pct'] for n, v in rss.items()},
        'rss': rss,
        'rss_growth_worst_pct': worst,
        'joint_states_published': steps,
        'joint_states_recorded': recorded.get('/joint_states', 0),
        'lost': lost,
        'commands_received': received,
        'commands_recorded_minus_received': recorded.get('/valve_command', 0) - received,
        'recorded': recorded,
        'targets_met': {'no_loss': lost == 0 and steps > 0,
                        'memory_flat': worst is not None and abs(worst) <= TARGET_RSS_PCT},
        'foreign_traffic': recorded.get('/joint_states', 0) > steps
        or recorded.get('/clock', 0) > 0,
        'ros_domain_id': int(os.environ['ROS_DOMAIN_ID']),
        'out': str(out),
    }


def main(argv=None):
    """Run the soak benchmark; print a table or JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--json', action='store_true', help='print JSON only')
    parser.add_argument('--seconds', type=float, default=180.0, help='run time [s]')
    parser.add_argument('--controller', default='pid', help='controller kind')
    parser.add_argument('--executor', choices=('single', 'events'), default='events')
    parser.add_argument('--priority', type=int, default=0,
                        help='SCHED_FIFO priority of plant and controller, command node 10 '
                        'below (0: normal)')
    parser.add_argument('--out', help='keep the run (logs, bag) in this folder')
    args = parser.parse_args(argv)
    quiet_domain()
    with tempfile.TemporaryDirectory() as tmp:
        result = soak(args.seconds, args.controller, args.executor,
                      Path(args.out) if args.out else Path(tmp) / 'soak', args.priority)
    result['priority'] = args.priority
    if args.json:
        print(json.dumps(result))
        return 0
    for key in ('exit_code', 'seconds', 'steps', 'deadline_miss_pct', 'plant_fault',
                'rss_growth_worst_pct', 'joint_states_published', 'joint_states_recorded',
                'lost', 'commands_recorded_minus_received', 'foreign_traffic',
                'ros_domain_id', 'targets_met'):
        print(f'{key:22s} {result[key]}')
    for node, v in result['rss'].items():
        pct = 'n/a' if v['growth_pct'] is None else f'{v["growth_pct"]:.2f}'
        print(f'  {node:18s} RSS {v["early_mb"] or 0:7.1f} -> {v["late_mb"] or 0:7.1f} MB'
              f'  growth {pct} %  ({v["samples"]} samples)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
