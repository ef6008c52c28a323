"""
What one command horizon costs in Python: every period a point, or a point every 5th.

``python benchmarks/horizon_cost.py [--json] [--count N]``

For ``node.horizon.knot`` 1 and the default, on the 1 deg 5 Hz sine: the prediction
(:meth:`~ehservo_ros.core.timing.CommandHorizon.feedforward`), writing the message as the
controller does and reading it as the plant does (as bytes since 2026-12-23:
:func:`~ehservo_ros.nodes.horizon.encode_horizon` with ``raw=True``,
:func:`~ehservo_ros.nodes.horizon.decode_horizon`; before, rclpy message objects and
``rclpy.serialization``, which ``benchmarks/trajectory_codec.py`` still measures). CPU
time per horizon from the process clock, the two cases interleaved in one run; JSON
``{"knot_1": {...}, "knot_5": {...}, "ratio_full_vs_sparse"}`` with ``points`` (median and
90th percentile over 0.2-1.2 s of the sine) and ``predict_us``, ``encode_us``,
``decode_us`` per case.
"""

import argparse
import json
import math
from pathlib import Path
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ehservo_ros.core.plant_params import PlantParams  # noqa: E402
from ehservo_ros.core.signals import Sine  # noqa: E402
from ehservo_ros.core.timing import CommandHorizon, HorizonParams  # noqa: E402
from ehservo_ros.nodes.horizon import decode_horizon, encode_horizon  # noqa: E402
import numpy as np  # noqa: E402

DT_NS = 1_000_000


def cpu_us(fn, count):
    """Return the CPU time of one call of ``fn`` [us], the mean of ``count`` calls."""
    start = time.process_time()
    for _ in range(count):
        fn()
    return 1e6 * (time.process_time() - start) / count


def sine_predictor(knot=None):
    """Return the default horizon's predictor with ``knot`` (None: the default) and the sine."""
    hz = HorizonParams()
    pred = CommandHorizon('smc_plus', PlantParams(), dt=DT_NS / 1e9, steps=hz.steps,
                          every=hz.every, knot=hz.knot if knot is None else knot,
                          tolerance=hz.tolerance)
    return pred, Sine(amplitude=math.radians(1.0), frequency=5.0)


def measure(knot, count):
    """Return the costs of one horizon with ``knot`` [us of CPU] and its point counts."""
    pred, sig = sine_predictor(knot)
    points = []
    for t in np.arange(0.2, 1.2, 0.005):
        pred.feedforward(t, sig.evaluate(t))
        points.append(len(pred.knots))
    ref = sig.evaluate(0.6)
    ff = pred.feedforward(0.6, ref)
    knots = pred.knots
    data = encode_horizon(1, ff, DT_NS, knots=knots, raw=True)
    return {
        'points_median': float(np.median(points)),
        'points_p90': float(np.percentile(points, 90)),
        'predict_us': cpu_us(lambda: pred.feedforward(0.6, ref), count),
        'encode_us': cpu_us(lambda: encode_horizon(1, ff, DT_NS, knots=knots, raw=True),
                            count),
        'decode_us': cpu_us(lambda: decode_horizon(data, DT_NS), count),
    }


def main(argv=None):
    """Measure both cases (interleaved, twice; the second round reported)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--json', action='store_true', help='print JSON only')
    parser.add_argument('--count', type=int, default=400, help='horizons per figure')
    args = parser.parse_args(argv)
    sparse = HorizonParams().knot
    out = {}
    for _ in range(2):  # the first round warms the caches up
        out = {f'knot_{k}': measure(k, args.count) for k in (1, sparse)}
    full, part = out['knot_1'], out[f'knot_{sparse}']
    keys = ('encode_us', 'decode_us')
    out['ratio_full_vs_sparse'] = sum(full[k] for k in keys) / sum(part[k] for k in keys)
    if args.json:
        print(json.dumps(out))
        return 0
    for name in ('knot_1', f'knot_{sparse}'):
        r = out[name]
        print(f'{name}: points {r["points_median"]:g} (p90 {r["points_p90"]:g}), predict '
              f'{r["predict_us"]:.0f} us, encode {r["encode_us"]:.0f} us, decode '
              f'{r["decode_us"]:.0f} us')
    print(f'encode + decode, full / sparse: {out["ratio_full_vs_sparse"]:.1f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
