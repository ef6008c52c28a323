"""
``ehservo sweep``: the seed's Table 4 (sine sweep, double-ten bandwidth) and Table 5 (ramp).

Examples::

    ehservo sweep --controller smc_plus --amplitude-deg 1
    ehservo sweep --controller pid --json
    ehservo sweep --ramp                       # every controller, friction ff on and off
"""

import json

__all__ = ['add_parser', 'companion_params', 'run']


def add_parser(subparsers):
    """Register the ``sweep`` subcommand."""
    from ..core.controllers import CONTROLLERS
    p = subparsers.add_parser(
        'sweep', help='offline sine sweep (double-ten bandwidth) or ramp (creep) study',
        description='Closed-loop offline sweeps of the reference plant (core/sweep.py).')
    p.add_argument('--controller', choices=CONTROLLERS, action='append',
                   help='controller kind (repeat for several; default: smc_plus, or all '
                   'with --ramp)')
    p.add_argument('--amplitude-deg', type=float, default=1.0, help='sine amplitude [deg]')
    p.add_argument('--f-min', type=float, default=1.0, help='first sweep frequency [Hz]')
    p.add_argument('--f-max', type=float, default=30.0, help='last sweep frequency [Hz]')
    p.add_argument('--f-step', type=float, default=1.0, help='sweep step [Hz]')
    p.add_argument('--resolution', type=float, default=0.1, help='bisection resolution [Hz]')
    p.add_argument('--settle-time', type=float, default=0.5, help='settling time [s]')
    p.add_argument('--plant', default=None, help='plant parameter file (default: reference)')
    p.add_argument('--params', default=None, help='controller parameter file '
                   '(controller_node: ros__parameters:); default: the controller file that '
                   'belongs to --plant (plant_<name>.yaml -> controller_<name>.yaml beside '
                   'it, e.g. config/controller_seed.yaml for the seed plant), else the '
                   'defaults')
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help='override a controller parameter, e.g. '
                   'smc_plus.orifice_compensation=false (repeatable)')
    p.add_argument('--plant-set', action='append', default=[], metavar='NAME=VALUE',
                   help='change the simulated plant only (the controllers keep the model of '
                   '--plant): a model-mismatch study, e.g. hydraulics.inertia=3.3')
    p.add_argument('--ramp', action='store_true', help='ramp study instead of a sine sweep')
    p.add_argument('--rate-deg-s', type=float, default=0.001, help='ramp speed [deg/s]')
    p.add_argument('--duration', type=float, default=5.0, help='ramp duration [s]')
    p.add_argument('--timing', action='append', default=[], metavar='NAME=VALUE',
                   help='real-time timing faults (core/timing.py TimingParams: latency, '
                   'jitter, stall_rate, stall_mean, stall_max, loss, repeat_after, seed), '
                   'e.g. --timing stall_rate=20 --timing stall_mean=0.006; none: lockstep')
    p.add_argument('--hold', choices=('last', 'horizon', 'null'), default='horizon',
                   help="with --timing: the plant's rule for a missing command")
    p.add_argument('--json', action='store_true', help='print JSON')
    p.set_defaults(func=run)
    return p


def _overrides(items):
    """Parse ``NAME=VALUE`` items (YAML scalars: true, 1.5, sign) into a dict."""
    import yaml
    from ..core.paramspec import ParameterError
    out = {}
    for item in items:
        name, sep, value = item.partition('=')
        if not sep or not name:
            raise ParameterError(f'--set {item!r}: expected NAME=VALUE')
        parsed = yaml.safe_load(value)
        if isinstance(parsed, str):
            try:  # YAML 1.1 reads 5.6e8 (no dot, no sign) as a string
                parsed = float(parsed)
            except ValueError:
                pass
        out[name.strip()] = parsed
    return out


def companion_params(plant):
    """
    Return the controller file that belongs to a plant file, or None.

    ``plant_<name>.yaml`` pairs with ``controller_<name>.yaml`` in the same folder: the
    seed's machine (``config/plant_seed.yaml``) is calibrated with the seed's PID as read in
    ``config/controller_seed.yaml`` (docs/seed_machine.md), and sweeping one without the
    other would not be that machine.
    """
    from pathlib import Path
    if not plant:
        return None
    path = Path(plant)
    if not path.name.startswith('plant_'):
        return None
    pair = path.with_name('controller_' + path.name[len('plant_'):])
    return str(pair) if pair.is_file() else None


def _fmt(x, spec):
    return 'nan' if x != x else format(x, spec)


def run(args):
    """Run the sweep or ramp study; print a table or JSON; return 0 (2 on bad input)."""
    from ..core.controllers import CONTROLLERS, load_controller_config
    from ..core.paramspec import ParameterError
    from ..core.plant_params import load_plant_params
    from ..core.sweep import ramp_study, sweep_bandwidth
    try:
        plant = load_plant_params(args.plant)
        params = args.params or companion_params(args.plant)
        if params and not args.params and not args.json:
            print(f'controller parameters: {params} (the controller file of {args.plant})')
        config = load_controller_config(params)
        if args.set:
            from ..core.paramspec import update
            config = update(config, _overrides(args.set))
        model = plant
        if args.plant_set:
            from ..core.paramspec import update as update_params
            plant = update_params(plant, _overrides(args.plant_set))
        if args.ramp:
            kinds = args.controller or list(CONTROLLERS)
            rows = ramp_study(kinds, rate_deg_s=args.rate_deg_s, duration=args.duration,
                              plant_params=plant, config=config, model_params=model)
            return _print_ramp(rows, args)
        timing = {}
        if args.timing:
            from ..core.paramspec import from_mapping
            from ..core.timing import TimingParams
            timing = {'timing': from_mapping(TimingParams, _overrides(args.timing)),
                      'hold': args.hold}
        results = [sweep_bandwidth(k, amplitude_deg=args.amplitude_deg, f_min=args.f_min,
                                   f_max=args.f_max, f_step=args.f_step,
                                   resolution=args.resolution, plant_params=plant,
                                   config=config, settle_time=args.settle_time,
                                   model_params=model, **timing)
                   for k in (args.controller or ['smc_plus'])]
    except (ParameterError, ValueError) as exc:
        print(f'ehservo sweep: error: {exc}')
        return 2
    if args.json:
        out = [r.as_dict() for r in results]
        print(json.dumps(out[0] if len(out) == 1 else out, indent=2))
        return 0
    for res in results:
        limit = '' if res.f_limit_hz is None else f', actuator limit {res.f_limit_hz:.1f} Hz'
        print(f'{res.controller}: double-ten bandwidth {res.bandwidth_hz:.1f} Hz at '
              f'{res.amplitude_deg:g} deg{limit}')
        print(f'  {"f [Hz]":>7} {"amp err [%]":>11} {"phase [deg]":>11} {"distort [%]":>11} '
              f'{"sat [%]":>7}  double ten')
        for r in res.rows:
            print(f'  {r.frequency_hz:7.1f} {_fmt(r.amplitude_error_pct, "11.2f")} '
                  f'{_fmt(r.phase_error_deg, "11.2f")} {_fmt(r.distortion_pct, "11.2f")} '
                  f'{r.saturated_pct:7.1f}  {"pass" if r.passes else "FAIL"}')
    return 0


def _print_ramp(rows, args):
    if args.json:
        print(json.dumps({'rate_deg_s': args.rate_deg_s, 'duration_s': args.duration,
                          'rows': [r.as_dict() for r in rows]}, indent=2))
        return 0
    unit = rows[0].unit if rows else 'deg'
    print(f'ramp {args.rate_deg_s:g} deg/s for {args.duration:g} s; errors e = r - theta in '
          f'{unit} (MSE in {unit}^2), MAPE as a fraction')
    print(f'  {"controller":<10} {"fric ff":>7} {"MSE":>10} {"MAE":>10} {"RMSE":>10} '
          f'{"MAPE":>8} {"max|e|":>10}  creep (reversals/stalls, speed/ref min..max)')
    for r in rows:
        print(f'  {r.controller:<10} {"on" if r.friction_feedforward else "off":>7} '
              f'{r.mse:10.3e} {r.mae:10.3e} {r.rmse:10.3e} {_fmt(r.mape, "8.4f")} '
              f'{r.max_abs_error:10.3e}  {"CREEP" if r.creep else "none"} '
              f'({r.reversals}/{r.stalls}, {r.min_speed_ratio:.2f}..{r.max_speed_ratio:.2f})')
    return 0
