"""
Analysis time per bag against the time to just read the bag, measured in one run.

Two synthetic 1 kHz sine bags (1 s and 60 s; joint states, valve command, reference and
diagnostics, written by ``rosbags``) are read three ways, each timed (best of ``--repeat``):

* ``raw``: iterate the MCAP records without decoding (the floor of any reader);
* ``read``: :func:`ehservo_ros.analysis.read_bag`, decoding into arrays (the baseline);
* ``analyze``: :func:`ehservo_ros.analysis.analyze_bag` (read, detect, metrics);
* ``report``: ``analyze`` plus :func:`write_report` with every PNG.

Times are CPU seconds of this process (``time.process_time``: the work is single-threaded,
and CPU time is far less disturbed than wall-clock time by other jobs on a shared machine);
ratios are against ``read`` from the same run. Run: ``python benchmarks/analysis.py [--json]``.
"""

import argparse
import json
import math
from pathlib import Path
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from ehservo_ros.analysis import analyze_bag, read_bag, write_report  # noqa: E402
from ehservo_ros.analysis.synth import synthetic_run, write_bag  # noqa: E402
from mcap.stream_reader import StreamReader  # noqa: E402


def _best(func, repeat):
    best = math.inf
    for _ in range(repeat):
        t0 = time.process_time()
        func()
        best = min(best, time.process_time() - t0)
    return best


def _raw(path):
    n = 0
    for file in sorted(Path(path).glob('*.mcap')):
        with open(file, 'rb') as stream:
            for _ in StreamReader(stream).records:
                n += 1
    return n


def measure(duration, folder, repeat):
    """Return the timings of one bag of ``duration`` seconds written into ``folder``."""
    run = synthetic_run('sine', {'amplitude': math.radians(1.0), 'frequency': 13.0},
                        duration=duration, gain=0.95, lag_deg=3.0)
    bag = write_bag(Path(folder) / f'sine_{duration:g}s_pid', run, controller='pid')
    data = read_bag(bag)
    messages = sum(count for _, count in data.topics.values())
    raw = _best(lambda: _raw(bag), repeat)
    read = _best(lambda: read_bag(bag), repeat)
    analyze = _best(lambda: analyze_bag(bag), repeat)
    out = Path(folder) / f'report_{duration:g}s'
    report = _best(lambda: write_report([analyze_bag(bag)], out), max(1, repeat // 2))
    a = analyze_bag(bag)
    return {'duration_s': duration, 'messages': messages,
            'bag_mb': sum(f.stat().st_size for f in Path(bag).glob('*.mcap')) / 1e6,
            'raw_s': raw, 'read_s': read, 'analyze_s': analyze, 'report_s': report,
            'raw_over_read': raw / read, 'analyze_over_read': analyze / read,
            'report_over_read': report / read,
            'read_msgs_per_s': messages / read,
            'check_amplitude_error_pct': a.metrics['amplitude_error_pct']}


def main(argv=None):
    """Run the benchmark; print a table or JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--json', action='store_true', help='print JSON')
    parser.add_argument('--repeat', type=int, default=3, help='timed runs per stage (best)')
    parser.add_argument('--durations', type=float, nargs='+', default=[1.0, 60.0],
                        help='bag lengths [s] at 1 kHz')
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix='ehservo-bench-analysis-') as tmp:
        rows = [measure(d, tmp, max(1, args.repeat)) for d in args.durations]
    result = {'benchmark': 'analysis', 'rate_hz': 1000.0, 'clock': 'process_time',
              'bags': rows}
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    print(f'{"bag":>6} {"msgs":>7} {"raw s":>7} {"read s":>7} {"analyze s":>9} '
          f'{"report s":>8} {"analyze/read":>12} {"report/read":>11}')
    for r in rows:
        print(f'{r["duration_s"]:>5g}s {r["messages"]:>7d} {r["raw_s"]:>7.3f} '
              f'{r["read_s"]:>7.3f} {r["analyze_s"]:>9.3f} {r["report_s"]:>8.3f} '
              f'{r["analyze_over_read"]:>12.2f} {r["report_over_read"]:>11.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
