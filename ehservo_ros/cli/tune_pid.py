"""
``ehservo tune-pid``: the ``pid_tuned`` gains from a reproducible rule (``core/tuning.py``).

Maximises the double-ten bandwidth of the sampled, linearised loop (valve, ZOH, PID with the
derivative on the measured speed) subject to a gain margin >= 6 dB and a phase margin >= 45
deg, on a deterministic grid. Prints the gains, margins and linear bandwidth per plant, and
the margins of the seed's printed PID (P = 410, I = 30, D = 18.5) beside them.

Examples::

    ehservo tune-pid                                        # reference and seed plant
    ehservo tune-pid --plant config/plant_seed.yaml --json
"""

import json
import sys

__all__ = ['add_parser', 'run']


def add_parser(subparsers):
    """Register the ``tune-pid`` subcommand."""
    p = subparsers.add_parser(
        'tune-pid', help='pid_tuned gains: max double-ten bandwidth at GM >= 6 dB, PM >= 45 '
        'deg', description=__doc__.split('\n\n', 1)[1].split('\n\n')[0])
    p.add_argument('--plant', action='append', default=None,
                   help='plant parameter file (repeatable; default: config/plant.yaml and '
                   'config/plant_seed.yaml)')
    p.add_argument('--min-gm-db', type=float, default=6.0, help='gain margin [dB]')
    p.add_argument('--min-pm-deg', type=float, default=45.0, help='phase margin [deg]')
    p.add_argument('--points', type=int, default=41, help='grid points per gain')
    p.add_argument('--json', action='store_true', help='print JSON')
    p.set_defaults(func=run)
    return p


def run(args):
    """Tune every plant; print the gains; return the exit code."""
    from pathlib import Path
    from ..core.paramspec import ParameterError
    from ..core.plant_params import load_plant_params
    from ..core.tuning import loop_margins, tune_pid
    root = Path(__file__).resolve().parents[2] / 'config'
    plants = args.plant or [str(root / 'plant.yaml'), str(root / 'plant_seed.yaml')]
    out = []
    try:
        for path in plants:
            plant = load_plant_params(path)
            dt = plant.integrator.step
            tuned = tune_pid(plant, min_gm_db=args.min_gm_db, min_pm_deg=args.min_pm_deg,
                             points=args.points)
            seed = loop_margins(plant, 410.0, 30.0, 18.5, dt)
            out.append({'plant': path, 'period_s': dt, **tuned.as_dict(),
                        'seed_pid_margins': seed.__dict__})
    except (ParameterError, ValueError, OSError) as exc:
        print(f'ehservo tune-pid: error: {exc}', file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(out if len(out) > 1 else out[0], indent=2))
        return 0
    for r in out:
        s = r['seed_pid_margins']
        print(f"{r['plant']} (period {r['period_s']:g} s):")
        print(f"  pid_tuned: kp = {r['kp']:.6g} V/rad, ki = {r['ki']:.6g} V/(rad s), "
              f"kd = {r['kd']:.6g} V s/rad (derivative on the speed)")
        print(f"  margins: GM {r['gain_margin_db']:.2f} dB, PM {r['phase_margin_deg']:.1f} "
              f"deg at {r['crossover_hz']:.2f} Hz; linear double-ten bandwidth "
              f"{r['linear_bandwidth_hz']:.1f} Hz ({r['feasible']} of {r['candidates']} "
              'grid points meet the margins)')
        print(f"  seed PID (410, 30, 18.5): {'stable' if s['stable'] else 'UNSTABLE'}, GM "
              f"{s['gain_margin_db']:.2f} dB, PM {s['phase_margin_deg']:.1f} deg at "
              f"{s['crossover_hz']:.2f} Hz")
    return 0
