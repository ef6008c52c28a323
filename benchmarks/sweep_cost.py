"""
Cost of the offline sweep: the whole 4-controller sweep as ONE batch vs one frequency alone.

The batch is every controller of :data:`CONTROLLERS` at 1..30 Hz in 1 Hz steps (120 plants as
the columns of one array), each long enough to settle (``settle_time`` + at least
``periods`` periods of the lowest frequency). The baseline is one controller at one
frequency, simulated for the same time. Both run in this process, one after the other;
the figure to quote is the ratio, not the seconds (the machine is shared).

Run: ``PYTHONPATH=. python benchmarks/sweep_cost.py [--json]``
"""

import argparse
import json
import time

from ehservo_ros.core.controllers import CONTROLLERS
from ehservo_ros.core.sweep import sine_sweep

__all__ = ['main']


def main(argv=None):
    """Run the benchmark and print a summary (or JSON); return 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--json', action='store_true')
    parser.add_argument('--f-max', type=int, default=30)
    args = parser.parse_args(argv)
    freqs = [float(f) for f in range(1, args.f_max + 1)]
    settle, periods = 0.5, 3.0
    duration = settle + max(0.2, periods / min(freqs))
    t0 = time.perf_counter()
    batch = sine_sweep(list(CONTROLLERS), freqs, settle_time=settle, periods=periods)
    t_batch = time.perf_counter() - t0
    t0 = time.perf_counter()
    # one frequency alone, same simulated time (window chosen so the durations agree)
    sine_sweep('smc_plus', [15.0], settle_time=settle, periods=0.0, window=duration - settle)
    t_single = time.perf_counter() - t0
    n = len(CONTROLLERS) * len(freqs)
    out = {
        'columns': n,
        'simulated_s': duration,
        'control_steps': int(round(duration / 1e-3)),
        'batch_wall_s': round(t_batch, 3),
        'single_wall_s': round(t_single, 3),
        'batch_over_single': round(t_batch / t_single, 2),
        'speedup_vs_serial': round(n * t_single / t_batch, 1),
        'passing_rows': {k: sum(r.passes for r in rows) for k, rows in batch.items()},
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f'{n} plants x {duration:g} s in one batch: {t_batch:.2f} s; one plant alone: '
              f'{t_single:.2f} s; batch/single = {out["batch_over_single"]}, i.e. '
              f'{out["speedup_vs_serial"]}x faster than {n} single runs')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
