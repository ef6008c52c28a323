"""
Run time of the seed's GA, vectorised over the population vs a plain per-individual loop.

Both codes run the same algorithm with the same seed in this one process, and must give the
same result (checked: the script fails otherwise). The ratio is what to quote; absolute times
depend on the machine and its load. Also measured here, because it decides a default: the
GA's fit on Table 2 with and without elitism (``elite`` 1 vs 0) over the same seeds, and with
``--quality SEEDS`` the ga+lsq fit over several seeds for both rate codings.

Usage: ``python benchmarks/ga_speed.py [--json] [--runs K] [--csv FILE] [--quality SEEDS]``.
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
    ga_identify, GASettings, identify, load_friction_csv, prepare_points, run_ga, run_ga_loop)

TABLE2 = '/work/shared/data/friction_table2.csv'


def _time(fn, repeat):
    best = float('inf')
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def measure(csv=TABLE2, seed=0, repeat=3, runs=20, quality_seeds=0):
    """Return the benchmark figures as a dict."""
    q, t = prepare_points(*load_friction_csv(csv))
    s = GASettings()
    t_vec, a = _time(lambda: run_ga(q, t, np.random.default_rng(seed), s), repeat)
    t_loop, b = _time(lambda: run_ga_loop(q, t, np.random.default_rng(seed), s), repeat)
    same = (a.fit.params == b.fit.params
            and bool(np.array_equal(a.best_sse_history, b.best_sse_history)))
    elitism = {}
    for elite in (0, 1):
        _, _, per_run = ga_identify(q, t, runs, seed, dataclasses.replace(s, elite=elite))
        rmse = np.array([r.fit.rmse_nm for r in per_run])
        elitism[f'elite_{elite}'] = {'median_rmse_nm': float(np.median(rmse)),
                                     'best_rmse_nm': float(rmse.min()),
                                     'worst_rmse_nm': float(rmse.max())}
    out = {
        'population': s.population, 'generations': s.generations, 'points': int(q.size),
        'seed': seed, 'repeat': repeat,
        'vectorised_s': t_vec, 'loop_s': t_loop, 'speedup': t_loop / t_vec,
        'same_result': same, 'best_rmse_nm': a.fit.rmse_nm,
        'elitism_runs': runs, 'elitism': elitism,
    }
    if quality_seeds:
        out['quality'] = {}
        for coding in ('linear', 'log'):
            cs = dataclasses.replace(s, rate_coding=coding)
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
    parser.add_argument('--runs', type=int, default=20, help='GA runs for the elitism figures')
    parser.add_argument('--quality', type=int, default=0, metavar='SEEDS',
                        help='also fit with ga+lsq for seeds 0..SEEDS-1, rate coding linear '
                             "and log, and count the fits at or below Table 1's RMSE")
    args = parser.parse_args(argv)
    res = measure(args.csv, args.seed, args.repeat, args.runs, args.quality)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        print(f'GA, population {res["population"]}, {res["generations"]} generations, '
              f'{res["points"]} points, seed {res["seed"]} (best of {res["repeat"]}):')
        print(f'  vectorised {res["vectorised_s"] * 1e3:8.1f} ms')
        print(f'  loop       {res["loop_s"] * 1e3:8.1f} ms')
        print(f'  speed-up   {res["speedup"]:8.1f} x   same result: {res["same_result"]}')
        print(f'elitism over {res["elitism_runs"]} runs (GA alone, RMSE [N*m]):')
        for key, e in res['elitism'].items():
            print(f'  {key}: median {e["median_rmse_nm"]:.4f}, best {e["best_rmse_nm"]:.4f}, '
                  f'worst {e["worst_rmse_nm"]:.4f}')
        for coding, qd in res.get('quality', {}).items():
            print(f'ga+lsq, rate coding {coding}, seeds 0..{qd["seeds"] - 1}: RMSE '
                  + ' '.join(f'{v:.4f}' for v in qd['rmse_nm'])
                  + f'; {qd["at_or_below_table1"]}/{qd["seeds"]} at or below Table 1 '
                  f'({qd["table1_rmse_nm"]:.4f})')
    if not res['same_result']:
        print('FAIL: vectorised and loop GA differ', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
