"""
Plant simulation speed: simulated seconds per wall second, batch cost, RK4 baseline.

All figures come from one run on this machine (timings are noisy on a shared host; the
ratios are measured side by side). Scenario: the default plant at default settings, 1 kHz
control, a 15 Hz valve-command sine of 0.6 V (about 1 deg at the shaft, the speed crosses
zero 30 times a second). Also reported: the creep case (0.001 deg/s, every inner step in
the stiff friction band), a 64-plant batch (same sine, 64 phases) relative to one plant
(scalar path, and numpy batch of one), and classic RK4 at 100 kHz on the same sine.

Usage: ``python benchmarks/plant_speed.py [--json] [--seconds S]``.
"""

import argparse
import json
import math
from pathlib import Path
import sys
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ehservo_ros.core.paramspec import update  # noqa: E402
from ehservo_ros.core.plant import PlantSimulator  # noqa: E402
from ehservo_ros.core.plant_params import PlantParams  # noqa: E402
import numpy as np  # noqa: E402

DT = 1e-3
AMP_V = 0.6
F_HZ = 15.0


def _wall_per_step(sim, steps, command):
    start = time.perf_counter()
    for k in range(steps):
        sim.step(command(k))
    return (time.perf_counter() - start) / steps


def measure(seconds=2.0):
    """Run every scenario once; return the figures as a dict."""
    params = PlantParams()
    steps = int(round(seconds / DT))

    def sine(k):
        return AMP_V * math.sin(2.0 * math.pi * F_HZ * k * DT)

    scalar = _wall_per_step(PlantSimulator(params), steps, sine)
    creep_params = update(params, {'load.constant': -10.6})
    creep = _wall_per_step(PlantSimulator(creep_params), steps, lambda k: 0.0)

    n = 64
    phases = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    bsteps = max(steps // 4, 50)
    batch64 = _wall_per_step(PlantSimulator(params, batch=n), bsteps,
                             lambda k: AMP_V * np.sin(2.0 * math.pi * F_HZ * k * DT + phases))
    batch1 = _wall_per_step(PlantSimulator(params, batch=1), bsteps,
                            lambda k: np.array([sine(k)]))

    rk4 = update(params, {'integrator.method': 'rk4', 'integrator.substeps': 100})
    rsteps = max(steps // 20, 20)
    rk4_wall = _wall_per_step(PlantSimulator(rk4), rsteps, sine)
    return {
        'scenario': f'default plant, 1 kHz control, {AMP_V} V {F_HZ:g} Hz valve sine '
                    f'(~1 deg), {seconds:g} s simulated',
        'realtime_factor': DT / scalar,
        'realtime_factor_creep': DT / creep,
        'batch64_cost_ratio': batch64 / scalar,
        'batch64_cost_ratio_vs_numpy_batch1': batch64 / batch1,
        'batch64_plant_steps_per_s': n / batch64,
        'rk4_100khz_realtime_factor': DT / rk4_wall,
        'speedup_vs_rk4_100khz': rk4_wall / scalar,
        'wall_per_step_us': {'scalar': scalar * 1e6, 'creep': creep * 1e6,
                             'batch64': batch64 * 1e6, 'batch1': batch1 * 1e6,
                             'rk4_100khz': rk4_wall * 1e6},
    }


def main(argv=None):
    """Run the benchmark and print a summary (or JSON)."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--json', action='store_true', help='print JSON')
    parser.add_argument('--seconds', type=float, default=2.0,
                        help='simulated seconds for the single-plant runs (default 2)')
    args = parser.parse_args(argv)
    res = measure(args.seconds)
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    print(res['scenario'])
    print(f'  one plant, hybrid (default): {res["realtime_factor"]:7.1f} x real time '
          f'(target >= 10)')
    print(f'  one plant, creep 0.001 deg/s: {res["realtime_factor_creep"]:6.1f} x real time')
    print(f'  classic RK4 at 100 kHz:       {res["rk4_100khz_realtime_factor"]:6.2f} x real '
          f'time (hybrid is {res["speedup_vs_rk4_100khz"]:.1f} x faster)')
    print(f'  64-plant batch: {res["batch64_cost_ratio"]:.1f} x the cost of one scalar plant '
          f'(target <= 3), {res["batch64_cost_ratio_vs_numpy_batch1"]:.2f} x a numpy batch '
          f'of one; {res["batch64_plant_steps_per_s"]:.0f} plant-steps/s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
