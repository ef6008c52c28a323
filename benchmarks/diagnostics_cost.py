"""
What a node's periodic work outside the loop costs: diagnostics and Python's full collection.

``python benchmarks/diagnostics_cost.py [--json] [--repeat N]``

Two pauses of a node's only thread showed as bursts of missed deadlines in real time at
SCHED_FIFO (docs/realtime.md, "Where the misses came from"). Both are measured here as
ratios within one run (timings on this machine are noisy; no bare time is reported):

* ``diagnostics_ratio``: :meth:`LoopStats.summary` (every ``/diagnostics`` message) with
  full windows of :data:`~ehservo_ros.nodes.loopstats.WINDOW` samples, on Python lists as
  before (the baseline, a copy of that code here) against the ring buffers it uses now
  (:class:`~ehservo_ros.nodes.loopstats.SampleWindow`); ``> 1``: the ring buffers are that
  many times cheaper. ``same_numbers``: whether both give the same summary.
* ``full_collection_ratio``: ``gc.collect()`` in a process that has imported the nodes'
  modules, before and after ``gc.freeze()`` (what ``run_node`` calls once the node is
  built); ``tracked_objects`` and ``frozen_objects`` beside it.
"""

import argparse
import gc
import json
import math
from pathlib import Path
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ehservo_ros.rosenv import ensure_loopback  # noqa: E402

ensure_loopback()

# the modules a node holds, for the collection's measurement
import ehservo_ros.nodes.controller_node  # noqa: E402,F401,I100
from ehservo_ros.nodes.loopstats import LoopStats, WINDOW  # noqa: E402
import ehservo_ros.nodes.plant_node  # noqa: E402,F401
import numpy as np  # noqa: E402


def list_summary(periods, compute, latency):
    """Return the timing part of the summary as computed on Python lists (the baseline)."""
    def pct(samples, q):
        return float(np.percentile(samples, q)) if samples else float('nan')
    return {
        'period_mean_us': float(np.mean(periods)) * 1e6,
        'period_jitter_us': float(np.std(periods)) * 1e6,
        'period_max_us': float(np.max(periods)) * 1e6,
        'compute_mean_us': float(np.mean(compute)) * 1e6,
        'compute_p99_us': pct(compute, 99) * 1e6,
        'compute_max_us': float(np.max(compute)) * 1e6,
        'latency_p50_us': pct(latency, 50) * 1e6,
        'latency_p99_us': pct(latency, 99) * 1e6,
    }


def median_time(call, repeat):
    """Return the median time of ``repeat`` calls of ``call()`` [s] (process CPU time)."""
    times = []
    for _ in range(repeat):
        start = time.process_time()
        call()
        times.append(time.process_time() - start)
    return float(np.median(times))


def diagnostics(repeat):
    """Return the list and ring-buffer summary times and whether their numbers agree."""
    rng = np.random.default_rng(1)
    periods, compute, latency = (rng.lognormal(mu, 0.3, WINDOW).tolist()
                                 for mu in (-6.9, -9.0, -8.2))
    stats = LoopStats('ehservo/bench', period=1e-3)
    stats.tick(0.0)
    now = 0.0
    for p, c, lat in zip(periods, compute, latency):
        now += p
        stats.tick(now)
        stats._compute.add(c)
        stats.latency(lat)
    ring = {k: v for k, v in stats.summary().items() if k in list_summary([1], [1], [1])}
    same = all(math.isclose(ring[k], v, rel_tol=1e-9)
               for k, v in list_summary(periods, compute, latency).items())
    old = median_time(lambda: list_summary(periods, compute, latency), repeat)
    new = median_time(stats.summary, repeat)
    return old, new, same


def collection(repeat):
    """Return gc.collect() times before and after gc.freeze(), and the object counts."""
    tracked = len(gc.get_objects())
    before = median_time(gc.collect, repeat)
    gc.freeze()
    frozen = gc.get_freeze_count()
    after = median_time(gc.collect, repeat)
    gc.unfreeze()
    return before, after, tracked, frozen


def main():
    """Run the benchmark; print a table or JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--json', action='store_true')
    parser.add_argument('--repeat', type=int, default=50, help='timed calls of each')
    args = parser.parse_args()
    old, new, same = diagnostics(args.repeat)
    before, after, tracked, frozen = collection(max(5, args.repeat // 5))
    out = {'diagnostics_ratio': old / new if new > 0 else None, 'same_numbers': same,
           'full_collection_ratio': before / after if after > 0 else None,
           'tracked_objects': tracked, 'frozen_objects': frozen, 'window': WINDOW,
           'repeat': args.repeat}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for key, value in out.items():
            print(f'{key:24s} {value:.3g}' if isinstance(value, float) else f'{key:24s} {value}')
    return 0 if same else 1


if __name__ == '__main__':
    sys.exit(main())
