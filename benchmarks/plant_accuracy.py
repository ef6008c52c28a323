"""
Plant integrator accuracy per regime: default settings against a tight stiff solve.

Each case drives the default plant (``core/plant.py``, ``integrator`` defaults) and
:func:`~ehservo_ros.core.plant_model.stiff_reference` (``solve_ivp`` Radau, rtol 1e-10,
analytic Jacobian, restarted at every 1 ms control instant) with the same held valve
commands for 1 s and reports the largest angle and speed differences:

* ``sine``: 0.6 V 15 Hz valve sine (about 1 deg, 30 zero-speed crossings a second);
* ``creep``: zero command and a 10.6 N*m drive, creep at 0.001 deg/s (stiff friction band);
* ``pid_13hz``: the valve commands of sine_13hz_pid in the offline loop (saturated +-10 V,
  spool past its stop, reversals with ``|p_L|`` above 0.95 P_s);
* ``square``: +-10 V reversals every 0.1 s (the cross-port relief valves crack);
* ``square_no_relief``: the same without relief valves (``|p_L|`` to 2.65 P_s).

The stiff solve takes about a minute per case. Usage:
``python benchmarks/plant_accuracy.py [--json] [--case NAME ...]``.
"""

import argparse
import json
import math
from pathlib import Path
import sys
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ehservo_ros.core.closed_loop import simulate  # noqa: E402
from ehservo_ros.core.paramspec import update  # noqa: E402
from ehservo_ros.core.plant import PlantSimulator  # noqa: E402
from ehservo_ros.core.plant_model import stiff_reference  # noqa: E402
from ehservo_ros.core.plant_params import PlantParams  # noqa: E402
from ehservo_ros.core.signals import Sine  # noqa: E402
import numpy as np  # noqa: E402

DT = 1e-3
STEPS = 1000


def _commands(case):
    """Return ``(overrides, commands)`` of a case."""
    k = np.arange(STEPS)
    if case == 'sine':
        return {}, 0.6 * np.sin(2.0 * math.pi * 15.0 * k * DT)
    if case == 'creep':
        return {'load.constant': -10.6}, np.zeros(STEPS)
    if case == 'pid_13hz':
        signal = Sine(amplitude=math.radians(1.0), frequency=13.0, fade_in=3.0)
        return {}, simulate(PlantParams(), 'pid', signal, STEPS * DT).u[0]
    square = np.where((k // 100) % 2 == 0, 10.0, -10.0)
    if case == 'square':
        return {}, square
    if case == 'square_no_relief':
        return {'hydraulics.relief_ratio': 0.0}, square
    raise ValueError(f'unknown case {case!r}')


CASES = ('sine', 'creep', 'pid_13hz', 'square', 'square_no_relief')


def measure(case):
    """Run one case; return its figures as a dict."""
    overrides, u = _commands(case)
    params = update(PlantParams(), overrides)
    start = time.perf_counter()
    ref = stiff_reference(params, u, dt=DT)
    ref_wall = time.perf_counter() - start
    sim = PlantSimulator(params)
    got = [sim.x.copy()]
    start = time.perf_counter()
    for uk in u:
        got.append(sim.step(uk).copy())
    wall = time.perf_counter() - start
    got = np.array(got).T
    ps = params.hydraulics.supply_pressure
    flips = np.flatnonzero(np.diff(np.sign(ref[3])) != 0)
    return {
        'angle_error_rad': float(np.abs(got[0] - ref[0]).max()),
        'final_angle_error_rad': float(abs(got[0, -1] - ref[0, -1])),
        'speed_error_rad_s': float(np.abs(got[1] - ref[1]).max()),
        'travel_rad': float(np.ptp(ref[0])),
        'peak_pressure_over_supply': float(np.abs(ref[2]).max() / ps),
        'spool_reversals_above_0p95_supply': int(np.count_nonzero(
            np.abs(ref[2, flips]) > 0.95 * ps)),
        'realtime_factor': STEPS * DT / wall,
        'reference_wall_s': ref_wall,
    }


def main(argv=None):
    """Run the cases and print a table (or JSON)."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--json', action='store_true', help='print JSON')
    parser.add_argument('--case', action='append', choices=CASES,
                        help='run only this case (repeatable; default all)')
    args = parser.parse_args(argv)
    res = {case: measure(case) for case in (args.case or CASES)}
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    print('case              angle err [rad]  speed err [rad/s]  travel [rad]  peak |p_L|/P_s')
    for case, r in res.items():
        print(f'{case:17s} {r["angle_error_rad"]:15.2e}  {r["speed_error_rad_s"]:17.2e}  '
              f'{r["travel_rad"]:12.4g}  {r["peak_pressure_over_supply"]:14.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
