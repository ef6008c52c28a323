"""
``ehservo suite``: the seed's experiments through the ROS stack, and the paper's tables.

This is what ``make run`` does. Every experiment of the suite (the 0.001 deg/s ramp and the
1 deg sines at 13, 14, 15 and 16 Hz, for ``pid``, ``smc_paper`` and ``smc_plus``) runs as
``ehservo run config/experiments/<name>.yaml`` in lockstep, each a separate bring-up of the
nodes with the recorder on. Then the recorded bags alone are analysed and Table 4 and
Table 5 of the seed are printed beside the project's rows, with the double-ten bandwidths.

Runs go to ``runs/<timestamp>-suite/<experiment>/`` (``runs/latest`` links the newest),
with a markdown report in ``report/``. ``--jobs 2`` (the default) runs two experiments at
a time; each job gets its own ``ROS_DOMAIN_ID`` (see :func:`_domain_ids`) so the two
stacks cannot cross-talk.
"""

import argparse
from concurrent.futures import ThreadPoolExecutor
import json
import os
from pathlib import Path
import subprocess
import sys
import time

from .run import link_latest
from ..rosenv import child_env

__all__ = ['SUITE', 'CONTROLLERS', 'suite_experiments', 'add_parser']

ROOT = Path(__file__).resolve().parents[2]
SUITE = ('ramp', 'sine_13hz', 'sine_14hz', 'sine_15hz', 'sine_16hz')
CONTROLLERS = ('pid', 'smc_paper', 'smc_plus')


def suite_experiments(controllers=CONTROLLERS, experiments=SUITE, config_dir=None):
    """Return the experiment files of the suite, in run order."""
    config_dir = Path(config_dir) if config_dir else ROOT / 'config' / 'experiments'
    files = []
    for name in experiments:
        for kind in controllers:
            path = config_dir / f'{name}_{kind}.yaml'
            if not path.is_file():
                raise FileNotFoundError(f'suite experiment {path} is missing')
            files.append(path)
    return files


def _domain_ids(jobs):
    """
    Return one ROS_DOMAIN_ID per job.

    With ``ROS_DOMAIN_ID`` set, job 0 uses it and the others the ids above it. Unset, the
    default domain 0 is where every other ROS process of the machine talks, so the jobs take
    ids derived from this process's id instead (a recorder subscribed to every topic would
    otherwise record another stack's messages). Fast DDS on one host is safe up to 101.
    """
    user = os.environ.get('ROS_DOMAIN_ID')
    base = int(user) if user else 1 + (os.getpid() * 7) % 101
    return [base] + [1 + (base + i - 1) % 101 for i in range(1, jobs)]


def _run_one(config, out, domain_id, mode):
    cmd = [sys.executable, '-m', 'ehservo_ros.cli', 'run', str(config), '--out', str(out)]
    if mode:
        cmd += ['--mode', mode]
    env = child_env({'ROS_DOMAIN_ID': domain_id})
    env['PYTHONPATH'] = os.pathsep.join(
        p for p in (str(ROOT), env.get('PYTHONPATH', '')) if p)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    with open(out / 'run.log', 'w') as log:
        code = subprocess.call(cmd, stdout=log, stderr=subprocess.STDOUT, env=env,
                               stdin=subprocess.DEVNULL)
    return code, time.monotonic() - t0


def _failure(run_dir):
    """Return why the run in ``run_dir`` failed, from its summary.json."""
    try:
        summary = json.loads((run_dir / 'summary.json').read_text())
    except (OSError, ValueError):
        return 'no summary.json (see run.log)'
    return summary.get('failure') or 'analysis failed'


def run_suite(args):
    """Run the suite; return the exit code (non-zero if any run or analysis failed)."""
    from ..analysis import analyze_bag, format_summary, write_report
    try:
        configs = suite_experiments(args.controllers, args.experiments)
    except FileNotFoundError as exc:
        print(f'ehservo suite: {exc}', file=sys.stderr)
        return 2
    stamp = time.strftime('%Y%m%d-%H%M%S')
    out = Path(args.out) if args.out else Path.cwd() / 'runs' / f'{stamp}-suite'
    out.mkdir(parents=True, exist_ok=True)
    if not args.out:
        link_latest(out)
    jobs = max(1, min(args.jobs, len(configs)))
    domains = _domain_ids(jobs)
    print(f'ehservo suite: {len(configs)} experiments through the ROS stack (lockstep, '
          f'{jobs} at a time) -> {out}', flush=True)
    t0 = time.monotonic()
    results = {}

    def work(item):
        index, config = item
        # a job's domain is fixed by its slot, so two running stacks never share one
        domain = domains[index % jobs]
        code, wall = _run_one(config, out / config.stem, domain, args.mode)
        print(f'  {config.stem:<24} {"ok" if code == 0 else f"FAILED ({code})":<12} '
              f'{wall:6.1f} s wall', flush=True)
        return config.stem, code

    # slot i only ever runs items i, i + jobs, ... so domains never overlap in time
    def slot(i):
        return [work((k, c)) for k, c in enumerate(configs) if k % jobs == i]

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        for done in pool.map(slot, range(jobs)):
            results.update(dict(done))
    failed = sorted(name for name, code in results.items() if code != 0)
    analyses = []
    for config in configs:
        bag = out / config.stem / 'bag'
        if config.stem in failed or not bag.exists():
            continue
        try:
            analyses.append(analyze_bag(bag))
        except (OSError, ValueError) as exc:
            print(f'ehservo suite: cannot analyse {bag}: {exc}', file=sys.stderr)
            failed.append(config.stem)
    summary = format_summary(analyses, compare=False)
    print()
    print(summary)
    reasons = {name: _failure(out / name) for name in failed}
    report = write_report(analyses, out / 'report', plots=args.plots, failed=reasons) \
        if analyses or failed else None
    (out / 'suite.json').write_text(json.dumps({
        'runs': dict(sorted(results.items())),
        'failed': failed, 'failures': reasons, 'wall_s': time.monotonic() - t0,
        'analyses': [a.to_dict() for a in analyses]}, indent=1, default=str))
    print()
    print(f'ehservo suite: {len(configs) - len(failed)}/{len(configs)} runs analysed in '
          f'{time.monotonic() - t0:.0f} s; bags and report in {out}'
          + (f' ({report})' if report else ''))
    if failed:
        print('ehservo suite: FAILED: ' + '; '.join(f'{n} ({reasons[n]})' for n in failed)
              + f' (logs in {out}/<experiment>/)', file=sys.stderr)
        return 1
    return 0


def add_parser(subparsers):
    """Register ``ehservo suite``."""
    parser = subparsers.add_parser(
        'suite', help="the seed's experiments through the ROS stack, and Tables 4 and 5",
        description=__doc__.split('\n\n', 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--out', help='output folder (default runs/<timestamp>-suite)')
    parser.add_argument('--jobs', type=int, default=2,
                        help='experiments run at a time, each in its own ROS domain '
                             '(default 2, one per core)')
    parser.add_argument('--controllers', nargs='+', default=list(CONTROLLERS),
                        help='controllers to run (default: %(default)s)')
    parser.add_argument('--experiments', nargs='+', default=list(SUITE),
                        help='experiments to run (default: %(default)s)')
    parser.add_argument('--mode', choices=('lockstep', 'realtime'),
                        help="override the experiments' mode (default: lockstep)")
    parser.add_argument('--plots', action='store_true',
                        help='add PNG plots to the report (slower)')
    parser.set_defaults(func=run_suite)
    return parser
