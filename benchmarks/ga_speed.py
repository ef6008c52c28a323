"""
Run time of the seed's GA, vectorised over the population vs a plain per-individual loop.

Both codes run the same algorithm with the same seed in this one process, and must give the
same result (checked: the script fails otherwise). The ratio is what to quote; absolute times
depend on the machine and its load. Also measured here, because they decide the defaults
(issue 16 part 6): the GA alone on Table 2 at the seed's settings over ``--seeds`` seeds of
10 runs, with the defaults and with one choice at a time put back to the previous GA's
(``ga_alone``: the median of what ``--method ga`` returns, the median single run and how many
single runs reach Table 1's RMSE), and with ``--quality SEEDS`` the ga+lsq fit over several
seeds for the default and the previous settings.

Usage: ``python benchmarks/ga_speed.py [--json] [--seeds K] [--csv FILE] [--quality SEEDS]``.
"""

import argparse
import dataclasses
import json
from pathlib import Path
import sys
import time

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ehservo_ros.core.identification import (  # noqa: E402, I100
    GASettings, identify, LINEAR_GA, load_friction_csv, prepare_points, run_ga, run_ga_loop)

TABLE2 = '/work/shared/data/friction_table2.csv'


def _time(fn, repeat):
    best = float('inf')
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


# the GA before issue 16 part 6: linear genes, 1 / J roulette, one elite, rates down to 0.01
PREVIOUS = LINEAR_GA
VARIANTS = {
    'default': {},
    'linear_amplitudes': {'amplitude_coding': 'linear'},
    'linear_genes': {'amplitude_coding': 'linear', 'rate_coding': 'linear'},
    'inverse_fitness': {'fitness': 'inverse'},
    'elite_1': {'elite': 1},
    'rate_floor_0.01': {'rate_floor': 0.01},
    'previous': PREVIOUS,
}


def ga_alone(q, t, settings, seeds):
    """Return the GA-alone figures of ``settings`` over seeds 0..seeds-1 (10 runs each)."""
    picked, single, averaged = [], [], []
    for k in range(seeds):
        r = identify(q, t, 'ga', runs=10, seed=k, settings=settings)
        picked.append(r.rmse_nm)
        averaged.append(r.ga_mean.rmse_nm)
        single += [run.fit.rmse_nm for run in r.ga_runs]
    table1 = r.paper_table1.rmse_nm
    return {'seeds': seeds, 'ga_runs': 10,
            'median_rmse_nm': float(np.median(picked)), 'worst_rmse_nm': float(max(picked)),
            'median_single_run_rmse_nm': float(np.median(single)),
            'single_runs_at_or_below_table1': int(sum(x <= table1 for x in single)),
            'single_runs': len(single),
            'median_averaged_params_rmse_nm': float(np.median(averaged)),
            'table1_rmse_nm': table1}


def measure(csv=TABLE2, seed=0, repeat=3, seeds=10, quality_seeds=0):
    """Return the benchmark figures as a dict."""
    q, t = prepare_points(*load_friction_csv(csv))
    s = GASettings()
    t_vec, a = _time(lambda: run_ga(q, t, np.random.default_rng(seed), s), repeat)
    t_loop, b = _time(lambda: run_ga_loop(q, t, np.random.default_rng(seed), s), repeat)
    same = (a.fit.params == b.fit.params
            and bool(np.array_equal(a.best_sse_history, b.best_sse_history)))
    alone = {name: ga_alone(q, t, dataclasses.replace(s, **ov), seeds)
             for name, ov in VARIANTS.items()}
    out = {
        'population': s.population, 'generations': s.generations, 'points': int(q.size),
        'seed': seed, 'repeat': repeat,
        'vectorised_s': t_vec, 'loop_s': t_loop, 'speedup': t_loop / t_vec,
        'same_result': same, 'best_rmse_nm': a.fit.rmse_nm,
        'ga_alone': alone,
    }
    if quality_seeds:
        out['quality'] = {}
        for coding, cs in (('default', s), ('previous', dataclasses.replace(s, **PREVIOUS))):
            fits = [identify(q, t, 'ga+lsq', runs=10, seed=k, settings=cs)
                    for k in range(quality_seeds)]
            out['quality'][coding] = {
                'seeds': quality_seeds, 'ga_runs': 10,
                'rmse_nm': [f.rmse_nm for f in fits],
                'max_abs_error_nm': [f.max_abs_error_nm for f in fits],
                'at_or_below_table1': sum(f.rmse_nm <= f.paper_table1.rmse_nm for f in fits),
                'table1_rmse_nm': fits[0].paper_table1.rmse_nm,
            }
    return out


def main(argv=None):
    """Run the benchmark; return 0 if both codes gave the same result."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--json', action='store_true', help='print JSON')
    parser.add_argument('--csv', default=TABLE2, help='friction points (speed deg/s, N*m)')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--repeat', type=int, default=3, help='timings: best of this many')
    parser.add_argument('--seeds', type=int, default=10,
                        help='seeds (of 10 GA runs each) for the GA-alone figures')
    parser.add_argument('--quality', type=int, default=0, metavar='SEEDS',
                        help='also fit with ga+lsq for seeds 0..SEEDS-1, default and previous '
                             "GA settings, and count the fits at or below Table 1's RMSE")
    args = parser.parse_args(argv)
    res = measure(args.csv, args.seed, args.repeat, args.seeds, args.quality)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        print(f'GA, population {res["population"]}, {res["generations"]} generations, '
              f'{res["points"]} points, seed {res["seed"]} (best of {res["repeat"]}):')
        print(f'  vectorised {res["vectorised_s"] * 1e3:8.1f} ms')
        print(f'  loop       {res["loop_s"] * 1e3:8.1f} ms')
        print(f'  speed-up   {res["speedup"]:8.1f} x   same result: {res["same_result"]}')
        print('GA alone, seed settings, RMSE [N*m] over seeds of 10 runs: --method ga median '
              '(worst) | median single run, runs <= Table 1 | runs averaged (median)')
        for key, e in res['ga_alone'].items():
            print(f'  {key:18s} {e["median_rmse_nm"]:.4f} ({e["worst_rmse_nm"]:.4f}) | '
                  f'{e["median_single_run_rmse_nm"]:.4f}, '
                  f'{e["single_runs_at_or_below_table1"]}/{e["single_runs"]} | '
                  f'{e["median_averaged_params_rmse_nm"]:.4f}')
        for coding, qd in res.get('quality', {}).items():
            print(f'ga+lsq, {coding} GA settings, seeds 0..{qd["seeds"] - 1}: RMSE '
                  + ' '.join(f'{v:.4f}' for v in qd['rmse_nm'])
                  + f'; {qd["at_or_below_table1"]}/{qd["seeds"]} at or below Table 1 '
                  f'({qd["table1_rmse_nm"]:.4f})')
    if not res['same_result']:
        print('FAIL: vectorised and loop GA differ', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
