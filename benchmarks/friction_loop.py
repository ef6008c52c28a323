"""
The friction pipeline closed: experiment -> points -> identification -> SMC feed-forward.

Two friction experiments run through the offline closed loop (smc_plus holding each speed,
both directions): the ten speeds of ``config/experiments/friction_table2.yaml`` (Table 2's
range, 0.03..1 deg/s) and those of ``friction_lowspeed.yaml`` (0.001..1 deg/s). Each set of
points is identified (``ga+lsq``, 10 runs, seed 0; the low-speed points also with the GA's
``rate_coding='log'``), compared with the plant's true friction, and then smc_plus and
smc_paper run with each identified model, the true model and none, on the 0.001 deg/s ramp
and the 1 deg 15 Hz sine: ONE table.

Run: ``PYTHONPATH=. python benchmarks/friction_loop.py [--json] [--subtract-viscous]``
"""

import argparse
import json
from pathlib import Path

from ehservo_ros.cli.identify import compare_table
from ehservo_ros.core.friction_experiment import (compare_to_truth, feedforward_comparison,
                                                  run_offline_experiment)
from ehservo_ros.core.identification import GASettings, identify
from ehservo_ros.core.plant_params import PlantParams
from ehservo_ros.core.signals import DEG
import numpy as np
import yaml

__all__ = ['main', 'experiment_speeds']

ROOT = Path(__file__).resolve().parents[1]
EXPERIMENTS = (('identified, Table 2 range', 'friction_table2', 'linear'),
               ('identified, low speeds', 'friction_lowspeed', 'linear'),
               ('identified, low speeds, log rates', 'friction_lowspeed', 'log'))


def experiment_speeds(name):
    """Return the positive speeds [deg/s] of ``config/experiments/NAME.yaml``."""
    exp = yaml.safe_load((ROOT / 'config' / 'experiments' / f'{name}.yaml').read_text())
    speeds = np.array(exp['experiment']['signal']['speeds'], dtype=float) / DEG
    return tuple(float(v) for v in speeds if v > 0), float(exp['experiment']['signal']['dwell'])


def main(argv=None):
    """Run both experiments, identify, close the loop; print the table (or JSON); return 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--json', action='store_true')
    parser.add_argument('--subtract-viscous', action='store_true',
                        help='subtract the plant B_m omega from the measured torque')
    parser.add_argument('--runs', type=int, default=10)
    args = parser.parse_args(argv)
    plant = PlantParams()
    visc = plant.hydraulics.viscous_damping if args.subtract_viscous else 0.0
    models, fits = {}, {}
    points = {}
    for label, name, coding in EXPERIMENTS:
        speeds, dwell = experiment_speeds(name)
        if name not in points:
            points[name] = run_offline_experiment(speeds, dwell=dwell, viscous_damping=visc)
        ext = points[name]
        q, tq = ext.arrays()
        res = identify(q, tq, method='ga+lsq', runs=args.runs, seed=0,
                       settings=GASettings(rate_coding=coding))
        truth = compare_to_truth(res.params, plant.friction, plant.hydraulics.viscous_damping,
                                 q_min=min(speeds), q_max=max(speeds))
        models[label] = res.params
        fits[label] = {'experiment': name, 'rate_coding': coding, 'points': len(ext.steady),
                       'rejected': len(ext.rejected), 'fit_rmse_nm': res.rmse_nm,
                       'fit_max_nm': res.max_abs_error_nm, 'params': res.to_dict()['params'],
                       'truth': truth.as_dict()}
    rows = feedforward_comparison(models, plant_params=plant)
    if args.json:
        print(json.dumps({'viscous_subtracted': args.subtract_viscous, 'fits': fits,
                          'rows': rows}, indent=2))
        return 0
    for label, f in fits.items():
        c = f['truth']
        print(f'{label} ({f["experiment"]}: {f["points"]} points, {f["rejected"]} rejected): '
              f'fit RMSE {f["fit_rmse_nm"]:.3g} N*m; over {c["q_min"]:g}..{c["q_max"]:g} '
              f'deg/s vs T_f + B omega RMSE {c["rmse_tf_b"]:.3g} / max {c["max_tf_b"]:.3g}, '
              f'vs T_f RMSE {c["rmse_tf"]:.3g} / max {c["max_tf"]:.3g} N*m; at 0.001 deg/s '
              f'{c["model_slow"]:.3f} vs true T_f {c["truth_slow_tf"]:.3f} N*m')
    print(compare_table(rows))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
