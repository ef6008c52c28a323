"""
``ehservo suite``: the seed's experiments through the ROS stack, and the paper's tables.

This is what ``make run`` does, on two machines. First the seed's machine
(``config/plant_seed.yaml``, calibrated to the seed's Table 4 PID row by ``ehservo
calibrate-seed``, docs/seed_machine.md): the seed's experiments (the 0.001 deg/s ramp and the
1 deg sines at 13, 14, 15 and 16 Hz) with ``pid`` and ``smc_paper`` from
``config/experiments/seed/``; its Table 4 and Table 5 are printed beside the seed's with the
per-cell differences and the double-ten headline. Then the second, physical machine, the
reference plant (``config/plant.yaml``): the same experiments for ``pid``, ``smc_paper`` and
``smc_plus`` from ``config/experiments/``. Every experiment runs as ``ehservo run`` in
lockstep, each a separate bring-up of the nodes with the recorder on, and only the recorded
bags are analysed. A tripped run is marked in every table, its metrics left empty.

Runs go to ``runs/<timestamp>-suite/<experiment>/`` (``seed_<experiment>`` for the seed's
machine; ``runs/latest`` links the newest),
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

__all__ = ['SUITE', 'CONTROLLERS', 'SEED_CONTROLLERS', 'MACHINES', 'suite_experiments',
           'seed_experiments', 'add_parser']

ROOT = Path(__file__).resolve().parents[2]
SUITE = ('ramp', 'sine_13hz', 'sine_14hz', 'sine_15hz', 'sine_16hz')
CONTROLLERS = ('pid', 'smc_paper', 'smc_plus')
# the seed's two controllers on the seed's machine
SEED_CONTROLLERS = ('pid', 'smc_paper')
SEED_DIR = ROOT / 'config' / 'experiments' / 'seed'
MACHINES = ('seed', 'reference')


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


def seed_experiments(controllers=SEED_CONTROLLERS, experiments=SUITE):
    """Return the seed machine's experiment files (those of ``controllers`` it has)."""
    kinds = [k for k in controllers if k in SEED_CONTROLLERS]
    return suite_experiments(kinds, experiments, SEED_DIR) if kinds else []


SEED_TITLE = ("The seed's machine (config/plant_seed.yaml: calibrated to the seed's Table 4 "
              'PID row by `ehservo calibrate-seed`, docs/seed_machine.md)')
REFERENCE_TITLE = ('Second machine: the reference plant (config/plant.yaml, the physical '
                   'plant of shared/reference-plant.md)')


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
    """Run the suite; return the exit code (non-zero if any run failed, tripped or is invalid)."""
    from ..analysis import analyze_bag, format_reproduction, format_summary, write_report
    try:
        # (run folder, experiment file, machine), the seed's machine first
        runs = []
        if 'seed' in args.machines:
            runs += [(f'seed_{c.stem}', c, 'seed')
                     for c in seed_experiments(args.controllers, args.experiments)]
        if 'reference' in args.machines:
            runs += [(c.stem, c, 'reference')
                     for c in suite_experiments(args.controllers, args.experiments)]
    except FileNotFoundError as exc:
        print(f'ehservo suite: {exc}', file=sys.stderr)
        return 2
    if not runs:
        print('ehservo suite: no experiment selected', file=sys.stderr)
        return 2
    configs = [c for _, c, _ in runs]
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
        index, (name, config, _) = item
        # a job's domain is fixed by its slot, so two running stacks never share one
        domain = domains[index % jobs]
        code, wall = _run_one(config, out / name, domain, args.mode)
        print(f'  {name:<29} {"ok" if code == 0 else f"FAILED ({code})":<12} '
              f'{wall:6.1f} s wall', flush=True)
        return name, code

    # slot i only ever runs items i, i + jobs, ... so domains never overlap in time
    def slot(i):
        return [work((k, r)) for k, r in enumerate(runs) if k % jobs == i]

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        for done in pool.map(slot, range(jobs)):
            results.update(dict(done))
    failed = sorted(name for name, code in results.items() if code != 0)
    analyses = {'seed': [], 'reference': []}
    for name, _, machine in runs:
        bag = out / name / 'bag'
        if name in failed or not bag.exists():
            continue
        try:
            analyses[machine].append(analyze_bag(bag))
        except (OSError, ValueError) as exc:
            print(f'ehservo suite: cannot analyse {bag}: {exc}', file=sys.stderr)
            failed.append(name)
    sections = []
    if analyses['seed']:
        sections.append(f'# 1. {SEED_TITLE}\n\n'
                        + format_reproduction(analyses['seed'], title='Seed machine'))
    if analyses['reference']:
        sections.append(f'# 2. {REFERENCE_TITLE}\n\n'
                        + format_summary(analyses['reference'], compare=False))
    print()
    print('\n\n'.join(sections))
    every = analyses['seed'] + analyses['reference']
    invalid = {a.name: a.metrics['status'] for a in every if not a.metrics.get('valid', True)}
    reasons = {name: _failure(out / name) for name in failed}
    report = write_report(every, out / 'report', plots=args.plots, preamble=sections[:1],
                          summary=sections[-1] if analyses['reference'] else '',
                          failed=reasons) if every or failed else None
    (out / 'suite.json').write_text(json.dumps({
        'runs': dict(sorted(results.items())),
        'machines': {m: [n for n, _, mm in runs if mm == m] for m in MACHINES},
        'failed': failed, 'failures': reasons, 'invalid': invalid,
        'wall_s': time.monotonic() - t0,
        'analyses': [a.to_dict() for a in every]}, indent=1, default=str))
    for name, status in sorted(invalid.items()):
        print(f'ehservo suite: {name}: {status} (marked in every table, metrics left empty)')
    print()
    print(f'ehservo suite: {len(configs) - len(failed)}/{len(configs)} runs analysed in '
          f'{time.monotonic() - t0:.0f} s; bags and report in {out}'
          + (f' ({report})' if report else ''))
    if failed:
        print('ehservo suite: FAILED: ' + '; '.join(f'{n} ({reasons[n]})' for n in failed)
              + f' (logs in {out}/<experiment>/)', file=sys.stderr)
    if invalid:
        # a tripped or stopped run is a result that did not happen: the suite says so
        names = '; '.join(f'{n} ({why})' for n, why in sorted(invalid.items()))
        print(f'ehservo suite: INVALID: {names}', file=sys.stderr)
    return 1 if failed or invalid else 0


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
    parser.add_argument('--machines', nargs='+', choices=MACHINES, default=list(MACHINES),
                        help="plants to run on: the seed's machine (config/plant_seed.yaml) "
                             'and the reference plant (default: %(default)s)')
    parser.add_argument('--mode', choices=('lockstep', 'realtime'),
                        help="override the experiments' mode (default: lockstep)")
    parser.add_argument('--plots', action='store_true',
                        help='add PNG plots to the report (slower)')
    parser.set_defaults(func=run_suite)
    return parser
