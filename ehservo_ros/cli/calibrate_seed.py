"""
``ehservo calibrate-seed``: identify the seed's machine from its Table 4 PID row.

Fits the input gain ``b`` and the valve lag of the seed plant by least squares, for each
candidate control period, so that the seed's printed PID (P = 410, I = 30, D = 18.5) on it
gives the seed's Table 4 PID row (``core/seed_machine.py``, ``docs/seed_machine.md``); then
runs the seed's SMC on the best plant against Table 4's SMC row (a validation, not fitted).

Examples::

    ehservo calibrate-seed                          # every period, table
    ehservo calibrate-seed --periods 1e-4 --json
    ehservo calibrate-seed --out-yaml config/plant_seed.yaml
"""

import json
import sys

__all__ = ['add_parser', 'render_yaml', 'run']


def add_parser(subparsers):
    """Register the ``calibrate-seed`` subcommand."""
    from ..core.seed_machine import PERIODS
    p = subparsers.add_parser(
        'calibrate-seed', help="identify the seed's plant (b, valve lag, period) from its "
        'Table 4 PID row', description=__doc__.split('\n\n', 1)[1].split('\n\n')[0])
    p.add_argument('--periods', type=float, nargs='+', default=list(PERIODS),
                   help='control periods to try [s] (default: %(default)s)')
    p.add_argument('--params', default=None,
                   help='controller parameter file (default: config/controller_seed.yaml)')
    p.add_argument('--max-nfev', type=int, default=40,
                   help='largest number of sweeps per period (default: %(default)s)')
    p.add_argument('--out-yaml', metavar='FILE', help='write the fitted plant as a plant_node '
                   'parameter file')
    p.add_argument('--json', action='store_true', help='print JSON')
    p.set_defaults(func=run)
    return p


def _default_params():
    from pathlib import Path
    return str(Path(__file__).resolve().parents[2] / 'config' / 'controller_seed.yaml')


def _yaml_float(value):
    """Return ``repr(value)`` in a form YAML 1.1 reads as a float (``5e-05`` is a string)."""
    text = repr(float(value))
    mantissa, sep, exponent = text.partition('e')
    if sep and '.' not in mantissa:
        text = f'{mantissa}.0e{exponent}'
    return text


def render_yaml(cal, command):
    """Return the plant_node parameter file of a calibration's best plant."""
    from ..core.paramspec import to_flat
    best = cal.best
    flat = to_flat(cal.plant)
    lines = [
        "# The seed's machine (docs/seed_machine.md): reference physics, linearised orifice",
        '# (seed eq. 1, 27), b, valve lag and period fitted to the seed Table 4 PID row.',
        f'# Written by: {command}',
        f'# b = {best.b:.6g} rad/(s^3 V), valve lag 2 z/w = {best.valve_lag:.6g} s, '
        f'period {best.period:g} s, cost {best.cost:.4g}',
        'plant_node:',
        '  ros__parameters:',
    ]
    groups = {}
    for key, value in flat.items():
        group, name = key.split('.', 1)
        groups.setdefault(group, []).append((name, value))
    for group, items in groups.items():
        lines.append(f'    {group}:')
        for name, value in items:
            text = _yaml_float(value) if isinstance(value, float) else (
                value if isinstance(value, str) else str(value).lower()
                if isinstance(value, bool) else str(value))
            lines.append(f'      {name}: {text}')
    lines += ['    node:', '      mode: lockstep', '      joint_name: axis',
              '      command_topic: /valve_command', '      state_topic: /joint_states',
              '      stop_time: 0.0', '']
    return '\n'.join(lines)


def _rows_text(rows, family):
    from ..core.seed_machine import SEED_TABLE4
    out = [f'    {"f [Hz]":>6} {"amp %":>7} {"seed":>6} {"diff":>6}  {"phase deg":>9} '
           f'{"seed":>7} {"diff":>6}  double ten (seed)']
    for r in rows:
        a, p = SEED_TABLE4[float(r.frequency_hz)][family]
        ok = abs(a) < 10.0 and abs(p) < 10.0
        out.append(f'    {r.frequency_hz:6.1f} {r.amplitude_error_pct:+7.2f} {a:+6.1f} '
                   f'{r.amplitude_error_pct - a:+6.2f}  {r.phase_error_deg:+9.3f} {p:+7.3f} '
                   f'{r.phase_error_deg - p:+6.2f}  {"pass" if r.passes else "FAIL"} '
                   f'({"pass" if ok else "FAIL"})')
    return out


def run(args):
    """Run the calibration; print the fit, residuals and validation; return the exit code."""
    from pathlib import Path
    from ..core.controllers import load_controller_config
    from ..core.paramspec import ParameterError
    from ..core.seed_machine import calibrate_seed
    try:
        config = load_controller_config(args.params or _default_params())
        cal = calibrate_seed(periods=args.periods, config=config, max_nfev=args.max_nfev)
    except (ParameterError, ValueError, OSError) as exc:
        print(f'ehservo calibrate-seed: error: {exc}', file=sys.stderr)
        return 2
    if args.out_yaml:
        command = 'ehservo calibrate-seed ' + ' '.join(sys.argv[2:]) \
            if len(sys.argv) > 2 else 'ehservo calibrate-seed'
        Path(args.out_yaml).write_text(render_yaml(cal, command))
    if args.json:
        print(json.dumps(cal.as_dict(), indent=2))
        return 0
    print('seed plant calibration: least squares on the seed Table 4 PID row (residuals '
          'weighted 1/1.5 per point of %, 1/1 per deg)')
    print(f'  {"period [s]":>10} {"b [rad/(s^3 V)]":>16} {"valve lag [s]":>13} '
          f'{"w_sv [rad/s]":>12} {"cost":>8} {"sweeps":>6}')
    for f in cal.fits:
        mark = '  <- best' if f is cal.best else ''
        print(f'  {f.period:10.2g} {f.b:16.1f} {f.valve_lag:13.3g} '
              f'{f.valve_natural_frequency:12.0f} {f.cost:8.3f} {f.evaluations:6d}{mark}')
    print('  PID on the best plant (fitted):')
    print('\n'.join(_rows_text(cal.best.rows, 'PID')))
    for kind, rows in cal.validation.items():
        print(f'  {kind} on the best plant (validation, not fitted):')
        print('\n'.join(_rows_text(rows, 'SMC')))
    if cal.readings:
        print("  readings of the seed's SMC on the best plant (cost as the PID fit's; "
              'amplitude % / phase deg at 13, 14, 15, 16 Hz):')
        for name, (rows, cost) in sorted(cal.readings.items(), key=lambda kv: kv[1][1]):
            cells = ' '.join(f'{r.amplitude_error_pct:+6.2f}/{r.phase_error_deg:+5.2f}'
                             for r in rows)
            print(f'    {cost:8.2f}  {cells}  {name}')
    for bound in cal.bounds:
        what = 'free b ratio' if bound.gain_ratio != 1.0 else 'exact b'
        cells = ' '.join(f'{a:+6.2f}/{p:+5.2f}' for a, p in
                         zip(bound.amplitude_error_pct, bound.phase_error_deg))
        print(f'  linear bound ({what}; valve lag {bound.valve_lag:.3g} s, delay '
              f'{bound.delay:.3g} s, reach gain {bound.reach_gain:.3g}, b ratio '
              f'{bound.gain_ratio:.3g}): cost {bound.cost:.2f}  {cells}')
    if args.out_yaml:
        print(f'  plant written to {args.out_yaml}')
    return 0
