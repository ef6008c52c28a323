"""
Lockstep bring-ups in a loop: every recorded bag must hold every message of every topic.

``python benchmarks/bringup.py [--json] [--count N] [--duration S] [--keep DIR]``

Runs ``--count`` (default 50) recorded lockstep bring-ups of the whole stack (plant,
controller, command and recorder nodes as processes, ``ehservo run``'s machinery) of
``--duration`` s of plant time each (default 0.2: a bring-up is mostly discovery), and checks
each bag against what every publisher says it sent (``ehservo_ros.cli.run.check_completeness``:
``/joint_states``, ``/valve_command``, ``/reference``, ``/clock``). A failed run is reported
with the runner's message and the tail of the log of each node that failed; ``--keep DIR``
keeps the whole folder of each failed run (bag, logs, statistics) in ``DIR``.

JSON keys: ``bringups`` (runs made), ``complete`` (bags with every topic complete; the target
is all of them), ``failed`` (``{run: failure}`` of the others), ``wall_s`` (mean wall time of
one bring-up) and ``duration_s``.
"""

import argparse
import json
import math
import os
from pathlib import Path
import shutil
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ehservo_ros.rosenv import ensure_loopback  # noqa: E402

ensure_loopback()
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 101))

from ehservo_ros.cli.run import Experiment, run_experiment  # noqa: E402,I100


def bringups(count, duration, keep=None):
    """Run ``count`` recorded lockstep bring-ups; return the result dict."""
    exp = Experiment({'name': 'bringup', 'mode': 'lockstep', 'duration': duration,
                      'step': 0.001, 'controller': 'smc_plus', 'profile': 'sine',
                      'signal': {'amplitude': math.radians(1.0), 'frequency': 15.0},
                      'record': True})
    complete, failed, walls = 0, {}, []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(count):
            start = time.monotonic()
            lines = []
            code, summary = run_experiment(exp, Path(tmp) / f'run{i:03d}', log=lines.append)
            walls.append(time.monotonic() - start)
            rows = summary.get('completeness') or {}
            whole = code == 0 and rows and all(
                r['published'] is not None and r['recorded'] >= r['published']
                for r in rows.values())
            if whole:
                complete += 1
            else:
                # the failure and the tail of the log of every node that failed
                failed[f'run{i:03d}'] = '\n'.join(lines[1:])
                if keep:
                    shutil.copytree(Path(tmp) / f'run{i:03d}', Path(keep) / f'run{i:03d}',
                                    dirs_exist_ok=True)
    return {'bringups': count, 'complete': complete, 'failed': failed,
            'wall_s': sum(walls) / len(walls) if walls else None, 'duration_s': duration}


def main():
    """Run the benchmark; print the result."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--json', action='store_true', help='print JSON only')
    parser.add_argument('--count', type=int, default=50, help='bring-ups (default 50)')
    parser.add_argument('--duration', type=float, default=0.2,
                        help='plant time of each run [s] (default 0.2)')
    parser.add_argument('--keep', default=None, help='keep failed runs in this folder')
    args = parser.parse_args()
    res = bringups(args.count, args.duration, args.keep)
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        print(f'{res["complete"]} of {res["bringups"]} bags complete '
              f'({res["wall_s"]:.1f} s wall per bring-up)')
        for name, why in res['failed'].items():
            print(f'  {name}: {why}')
    return 0 if res['complete'] == res['bringups'] else 1


if __name__ == '__main__':
    sys.exit(main())
