"""
``ehservo identify``: fit the seed's friction model (eq. 8) to constant-speed friction points.

Input is a CSV of ``(speed [deg/s], torque [N*m])`` pairs, friction-experiment bags
(``--bags DIR``: steady-speed points extracted by :mod:`ehservo_ros.core.friction_experiment`)
or the same experiment run through the offline closed loop (``--simulate``);
:func:`load_points` is where a source plugs in. Outputs: a summary (text or ``--json``),
optionally a ROS parameter file with the identified ``k1..k6`` (``--out-yaml``, by default
in the ``plant_node: friction`` form that ``controller_node``'s ``node.plant_file`` loads as
its model), a plot of data vs model (``--plot``); with bags or ``--simulate`` the model is
compared with the simulated plant's true friction, and ``--compare`` closes the loop with it.
"""

import argparse
import json
from pathlib import Path
import sys

import numpy as np

from ..core.controllers import CONTROLLERS
from ..core.friction import friction_torque_deg
from ..core.friction_experiment import (compare_to_truth, DEFAULT_SPEEDS_DEG_S,
                                        ExtractionSettings, feedforward_comparison,
                                        run_offline_experiment)
from ..core.identification import (GASettings, identify, load_friction_csv, METHODS,
                                   PARAM_NAMES)
from ..core.paramspec import from_mapping, ParameterError, validate
from ..core.plant_params import load_plant_params

__all__ = ['add_parser', 'compare_table', 'load_points', 'render_yaml', 'torque_at',
           'write_plot', 'run']

# controller_node builds its model from node.plant_file (plant_node section): this form of
# the file is what it loads as-is (the rest of the model stays the reference plant)
DEFAULT_NODE = 'plant_node'
DEFAULT_KEY = 'friction'


def add_parser(subparsers):
    """Register ``identify`` and set its ``func``."""
    p = subparsers.add_parser(
        'identify',
        help='identify the friction model k1..k6 (seed eq. 8) from (speed, torque) points',
        description=(
            'Fit the continuous friction model of the seed (eq. 8) to constant-speed friction '
            "points with the seed's genetic algorithm (sec. 3.2), a least-squares refinement, "
            'or both. SPEED IS IN deg/s, as in the seed (k2, k3, k5 multiply deg/s; k6 is '
            'N*m per deg/s); torque in N*m. Zero-speed rows (break-away values; the '
            'odd-symmetric model is 0 there) are left out unless --include-zero.'),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument('--csv', metavar='FILE',
                     help='CSV with header velocity_deg_s,torque_nm (speed in deg/s, torque '
                          'in N*m); lines starting with # are comments')
    src.add_argument('--bags', metavar='DIR',
                     help='friction-experiment bag folder, or a folder holding bags (e.g. '
                          'the runs of `ehservo run config/experiments/friction_*.yaml`): '
                          'steady-speed points from /joint_states (velocity, effort = D_m '
                          'p_L, seed eq. 9), plateaus detected in the speed')
    src.add_argument('--simulate', action='store_true',
                     help='run the friction experiment through the offline closed loop '
                          '(one plant per speed of --speeds, both directions) and use its '
                          'points')
    p.add_argument('--speeds', metavar='SPEEDS', type=_speeds, default=DEFAULT_SPEEDS_DEG_S,
                   help='--simulate: comma-separated speeds [deg/s], each run both ways')
    p.add_argument('--dwell', type=float, default=1.0,
                   help='--simulate: time at each speed [s] (the second half is averaged)')
    p.add_argument('--experiment-controller', default='smc_plus', choices=CONTROLLERS,
                   help='--simulate: controller holding the speeds')
    p.add_argument('--subtract-viscous', action='store_true',
                   help='bags/--simulate: subtract B_m omega of the truth plant from the '
                        'measured torque (default: the seed T_f = dP D_m, eq. 9, which '
                        'keeps the viscous term in the identified model)')
    p.add_argument('--windows', choices=('auto', 'schedule', 'detect'), default='auto',
                   help='--bags: constant-speed windows from the stair schedule of the run '
                        '(summary.json beside the bag), detected in the speed, or auto '
                        '(the schedule when there is one)')
    p.add_argument('--extract', metavar='NAME=VALUE', action='append', default=[],
                   help='bags/--simulate: an ExtractionSettings threshold (repeatable), e.g. '
                        'max_speed_cv=0.5, settle_fraction=0.3; see docs/friction_experiment.md')
    p.add_argument('--truth-plant', metavar='FILE',
                   help='plant parameter file (plant_node section) of the simulated plant '
                        'the model is compared with (default: the reference plant)')
    p.add_argument('--compare', action='store_true',
                   help='close the loop: smc_plus and smc_paper with the identified / true '
                        '/ no friction model, 0.001 deg/s ramp and 1 deg 15 Hz sine')
    p.add_argument('--method', choices=METHODS, default='ga+lsq',
                   help="ga: the seed's GA, parameters averaged over the runs; lsq: least "
                        'squares from a data-scale guess; ga+lsq: least squares started from '
                        "the GA's averaged parameters and each run's best")
    p.add_argument('--runs', type=int, default=10,
                   help='GA runs (the best kept; --ga-pick mean averages them as the seed does)')
    p.add_argument('--seed', type=int, default=0, help='seed of the GA runs')
    p.add_argument('--population', type=int, default=GASettings.population,
                   help='GA population (seed: 60)')
    p.add_argument('--generations', type=int, default=GASettings.generations,
                   help='GA generations (seed: 100)')
    p.add_argument('--elite', type=int, default=GASettings.elite,
                   help='individuals kept unchanged per generation (0: no elitism)')
    p.add_argument('--rate-coding', choices=('linear', 'log'), default=GASettings.rate_coding,
                   help='GA gene of the rates k2, k3, k5: the rate itself or log10 |rate|')
    p.add_argument('--amplitude-coding', choices=('linear', 'log'),
                   default=GASettings.amplitude_coding,
                   help='GA gene of k1, k4, k6: the value itself or its log10')
    p.add_argument('--fitness', choices=('log', 'inverse'), default=GASettings.fitness,
                   help='roulette fitness of an error J: ln(J_max / J) (scaled) or 1 / J')
    p.add_argument('--rate-span', type=float, default=GASettings.rate_span,
                   help='bound of |k2|, |k3|, k5 as a multiple of 1 / (slowest non-zero speed); '
                        'a rate above ~3 / that speed is saturated at every point, so a smaller '
                        'span caps how stiff the identified model is near 0 speed')
    p.add_argument('--ga-pick', choices=('mean', 'best'), default='best',
                   help='result of --method ga: the averaged parameters or the best run')
    p.add_argument('--include-zero', action='store_true',
                   help='also fit zero-speed rows (the model is 0 there)')
    p.add_argument('--out-yaml', metavar='FILE',
                   help='write k1..k6 as a ROS 2 parameter file (nothing written without it)')
    p.add_argument('--node', default=DEFAULT_NODE,
                   help='node name of the parameter file section')
    p.add_argument('--key', default=DEFAULT_KEY,
                   help='(dotted) parameter group holding k1..k6, e.g. feedforward.friction')
    p.add_argument('--plot', metavar='FILE', help='write a PNG of data vs model')
    p.add_argument('--at', metavar='SPEEDS', type=_speeds, default=(),
                   help='comma-separated speeds [deg/s] at which to print the identified and '
                        'the seed Table 1 friction torque (JSON: key "at")')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.set_defaults(func=run)


def _speeds(text):
    try:
        values = tuple(float(v) for v in text.split(',') if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not comma-separated numbers') from None
    if not values or not all(np.isfinite(values)):
        raise argparse.ArgumentTypeError(f'{text!r}: allowed finite numbers [deg/s]')
    return values


def torque_at(result, speeds):
    """Return ``[{speed_deg_s, identified_nm, table1_nm}]`` at ``speeds`` [deg/s]."""
    q = np.asarray(speeds, dtype=float)
    mine = friction_torque_deg(q, *result.params.as_array())
    paper = friction_torque_deg(q, *result.paper_table1.params.as_array())
    return [{'speed_deg_s': float(a), 'identified_nm': float(b), 'table1_nm': float(c)}
            for a, b, c in zip(q, mine, paper)]


def _truth(args):
    return load_plant_params(getattr(args, 'truth_plant', None) or None, 'plant_node',
                             extra_keys=('node',))


def load_points(args):
    """
    Return ``(speed [deg/s], torque [N*m], source text)`` from the chosen input.

    For ``--bags`` and ``--simulate`` the :class:`ExtractionResult` (every window, kept or
    rejected) is left in ``args.extraction``.
    """
    args.extraction = None
    if getattr(args, 'csv', None) is not None:
        speed, torque = load_friction_csv(args.csv)
        return speed, torque, str(args.csv)
    visc = _truth(args).hydraulics.viscous_damping if args.subtract_viscous else 0.0
    from .sweep import _overrides
    settings = from_mapping(ExtractionSettings, _overrides(args.extract), prefix='extract.')
    if getattr(args, 'bags', None) is not None:
        from .friction_points import points_from_bags
        ext, bags = points_from_bags(args.bags, settings=settings, viscous_damping=visc,
                                     windows=args.windows)
        kinds = sorted({k for _, k in bags})
        source = f'{len(bags)} bag(s) under {args.bags}, windows: {"+".join(kinds)}'
    elif getattr(args, 'simulate', False):
        if not (np.isfinite(args.dwell) and args.dwell > 0.0):
            raise ParameterError(f"parameter 'dwell' = {args.dwell!r} is out of range: "
                                 'allowed 0 < value [s]')
        ext = run_offline_experiment(args.speeds, dwell=args.dwell,
                                     controller=args.experiment_controller,
                                     plant_params=_truth(args), settings=settings,
                                     viscous_damping=visc)
        source = (f'offline experiment, {args.experiment_controller}, '
                  f'{len(ext.points)} speeds, dwell {args.dwell:g} s')
    else:
        raise ParameterError('no input: give --csv FILE, --bags DIR or --simulate')
    args.extraction = ext
    speed, torque = ext.arrays()
    if speed.size == 0:
        reasons = '; '.join(sorted({p.reason for p in ext.rejected}))[:300]
        raise ParameterError(f'{source}: no steady constant-speed window '
                             f'({len(ext.points)} found, all rejected: {reasons})')
    return speed, torque, source


def _fmt_params(params):
    return ', '.join(f'{n}={getattr(params, n):.6g}' for n in PARAM_NAMES)


def _key_parts(node, key):
    """Return the groups of the dotted ``key``; refuse names ROS would not take."""
    parts = key.split('.')
    if not node or any(not k or not k.replace('_', '').isalnum() for k in parts + [node]):
        raise ParameterError(f"parameters 'node' = {node!r}, 'key' = {key!r}: allowed "
                             'names of letters, digits and _ (key dotted for groups)')
    return parts


def render_yaml(result, node=DEFAULT_NODE, key=DEFAULT_KEY, source=''):
    """
    Return the ROS 2 parameter file text holding the identified ``k1..k6``.

    The layout is ``<node>: ros__parameters: <key...>: {k1..k6}``, ``key`` dotted for nested
    groups; a header comment records the fit and the seed's Table 1 model on the same points.
    """
    parts = _key_parts(node, key)
    paper = result.paper_table1
    lines = [
        '# Friction model of seed eq. 8 (speed argument in deg/s, torque N*m), identified by',
        f'# `ehservo identify` from {source or "(arrays)"}: method {result.method}, '
        f'runs {result.runs}, seed {result.seed}, {result.n_points} points.',
        f'# fit: RMSE {result.rmse_nm:.4f} N*m, max |error| {result.max_abs_error_nm:.4f} N*m; '
        f'seed Table 1 on the same points: RMSE {paper.rmse_nm:.4f}, max '
        f'{paper.max_abs_error_nm:.4f} N*m.',
        f'{node}:',
        '  ros__parameters:',
    ]
    indent = '    '
    for part in parts:
        lines.append(f'{indent}{part}:')
        indent += '  '
    for n in PARAM_NAMES:
        lines.append(f'{indent}{n}: {float(getattr(result.params, n))!r}')
    return '\n'.join(lines) + '\n'


def write_plot(result, speed, torque, path, source=''):
    """
    Write a PNG of the points, the identified model and the seed's Table 1 model.

    Points at negative speed are folded onto the positive axis (``(-q, -T) -> (q, T)``:
    the model is odd, so the fold loses nothing and both directions share one curve).
    """
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt

    sgn = np.where(np.asarray(speed, dtype=float) < 0.0, -1.0, 1.0)
    speed = sgn * np.asarray(speed, dtype=float)
    torque = sgn * np.asarray(torque, dtype=float)

    q_hi = float(np.max(np.abs(speed))) * 1.05
    grid = np.linspace(0.0, q_hi, 2001)[1:]
    fig, (ax, ax_err) = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True,
                                     gridspec_kw={'height_ratios': [3, 1.4]})
    ax.plot(speed, torque, 'ko', label='data')
    curves = [(f'identified ({result.method}): RMSE {result.rmse_nm:.4f} N*m', result, 'C0',
               '-')]
    curves.append((f'seed Table 1: RMSE {result.paper_table1.rmse_nm:.4f} N*m',
                   result.paper_table1, 'C3', '--'))
    if result.ga_best is not None and result.method != 'ga':
        curves.append((f'GA best run: RMSE {result.ga_best.rmse_nm:.4f} N*m', result.ga_best,
                       'C2', ':'))
    q_fit = np.asarray(speed, dtype=float)
    for label, fit, colour, style in curves:
        k = fit.params.as_array()
        ax.plot(grid, friction_torque_deg(grid, *k), color=colour, ls=style, label=label)
        moving = q_fit != 0.0
        ax_err.plot(q_fit[moving], friction_torque_deg(q_fit[moving], *k)
                    - np.asarray(torque)[moving], 'o', ls=style, color=colour)
    # the model drops to 0 at 0 speed; frame the data, where the fit is judged
    t_moving = np.asarray(torque)[q_fit != 0.0]
    pad = max(0.5 * float(np.ptp(t_moving)), 0.05 * float(np.max(np.abs(t_moving))), 1e-3)
    ax.set_ylim(float(np.min(t_moving)) - pad, float(np.max(t_moving)) + pad)
    ax.set_ylabel('friction torque [N*m]')
    ax.set_title(f'Friction model, seed eq. 8: {Path(source).name or "data"}')
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    ax_err.axhline(0.0, color='k', lw=0.8)
    ax_err.set_xlabel('speed [deg/s]')
    ax_err.set_ylabel('model - data [N*m]')
    ax_err.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _summary(result, source):
    p = result.paper_table1
    out = [f'points: {result.n_points} from {source} (speed in deg/s)',
           f'method: {result.method}' + (f', {result.runs} GA runs, seed {result.seed}'
                                         if result.runs else '')]
    rows = []
    if result.ga_mean is not None:
        rows.append(('GA, runs averaged (seed)', result.ga_mean))
        rows.append(('GA, best run', result.ga_best))
    if result.lsq is not None:
        rows.append(('least squares' + (' from GA' if result.runs else ''), result.lsq))
    rows.append(('seed Table 1', p))
    out.append(f'{"model":28s} {"RMSE [N*m]":>11s} {"max |err| [N*m]":>16s}')
    for name, fit in rows:
        out.append(f'{name:28s} {fit.rmse_nm:11.4f} {fit.max_abs_error_nm:16.4f}')
    out.append(f'identified: {_fmt_params(result.params)}')
    out.append(f'RMSE {result.rmse_nm:.4f} N*m, max |error| {result.max_abs_error_nm:.4f} N*m '
               f'(seed Table 1: {p.rmse_nm:.4f}, {p.max_abs_error_nm:.4f})')
    return '\n'.join(out)


def _points_text(ext):
    out = [f'{"speed [deg/s]":>14s} {"std":>9s} {"torque [N*m]":>13s} {"std":>9s} {"n":>6s}  '
           'verdict']
    for p in ext.points:
        out.append(f'{p.speed_deg_s:14.6g} {p.speed_std * 57.29577951308232:9.2g} '
                   f'{p.torque:13.6f} {p.torque_std:9.2g} {p.n:6d}  '
                   + ('steady' if p.steady else f'rejected: {p.reason}'))
    return '\n'.join(out)


def _truth_text(c, subtracted):
    what = 'T_f (B_m omega subtracted)' if subtracted else 'T_f + B_m omega (seed eq. 9)'
    return '\n'.join([
        f'model vs the simulated plant over {c.q_min:g}..{c.q_max:g} deg/s ({c.n_grid} '
        f'speeds); measured torque = {what}:',
        f'  vs true T_f:            RMSE {c.rmse_tf:.3g} N*m, max |error| {c.max_tf:.3g} N*m',
        f'  vs true T_f + B_m omega: RMSE {c.rmse_tf_b:.3g} N*m, max |error| '
        f'{c.max_tf_b:.3g} N*m',
        f'  at {c.q_slow:g} deg/s: model {c.model_slow:.4f} N*m, true T_f '
        f'{c.truth_slow_tf:.4f} N*m (error {c.model_slow - c.truth_slow_tf:+.4f})'])


def compare_table(rows):
    """Return the closed-loop comparison rows as a Markdown table."""
    out = ['| controller | friction model | ramp RMSE [deg] | ramp max error [deg] | creep | '
           'speed / reference min..max | 15 Hz amplitude error % | 15 Hz phase error deg |',
           '| --- | --- | --- | --- | --- | --- | --- | --- |']
    for r in rows:
        out.append(f'| {r["controller"]} | {r["friction_model"]} | {r["ramp_rmse_deg"]:.3g} | '
                   f'{r["ramp_max_error_deg"]:.3g} | {"yes" if r["creep"] else "no"} | '
                   f'{r["min_speed_ratio"]:.3f}..{r["max_speed_ratio"]:.3f} | '
                   f'{r["sine_amplitude_error_pct"]:+.2f} | {r["sine_phase_error_deg"]:+.2f} |')
    return '\n'.join(out)


def run(args):
    """Run the subcommand; return the exit code (2 on bad input, nothing written)."""
    try:
        for name, path in (('out_yaml', args.out_yaml), ('plot', args.plot)):
            if path is not None and not Path(path).resolve().parent.is_dir():
                raise ParameterError(f'parameter {name!r} = {path!r}: its directory does not '
                                     'exist: allowed a file in an existing directory')
        _key_parts(args.node, args.key)
        settings = validate(GASettings(population=args.population,
                                       generations=args.generations, elite=args.elite,
                                       rate_coding=args.rate_coding,
                                       amplitude_coding=args.amplitude_coding,
                                       fitness=args.fitness, rate_span=args.rate_span))
        speed, torque, source = load_points(args)
        result = identify(speed, torque, method=args.method, runs=args.runs, seed=args.seed,
                          settings=settings, include_zero=args.include_zero,
                          ga_pick=args.ga_pick)
        yaml_text = render_yaml(result, args.node, args.key, source) if args.out_yaml else None
        truth = None
        if args.extraction is not None:
            q = np.abs(speed)
            truth = compare_to_truth(result.params, _truth(args).friction,
                                     _truth(args).hydraulics.viscous_damping,
                                     q_min=float(q.min()), q_max=float(q.max()))
        rows = feedforward_comparison(result.params, plant_params=_truth(args)) \
            if args.compare else None
    except ParameterError as exc:
        print(f'ehservo identify: error: {exc}', file=sys.stderr)
        return 2
    try:
        if args.plot:
            write_plot(result, speed, torque, args.plot, source)
        if yaml_text is not None:
            Path(args.out_yaml).write_text(yaml_text)
    except OSError as exc:
        print(f'ehservo identify: error: cannot write output: {exc}', file=sys.stderr)
        return 2
    if args.json:
        data = result.to_dict()
        data['source'] = source
        if args.at:
            data['at'] = torque_at(result, args.at)
        if args.extraction is not None:
            data['points'] = [p.as_dict() for p in args.extraction.points]
            data['viscous_subtracted'] = bool(args.subtract_viscous)
            data['truth'] = truth.as_dict()
        if rows is not None:
            data['compare'] = rows
        print(json.dumps(data, indent=2))
    else:
        if args.extraction is not None:
            print(_points_text(args.extraction))
        print(_summary(result, source))
        if truth is not None:
            print(_truth_text(truth, args.subtract_viscous))
        if rows is not None:
            print(compare_table(rows))
        for row in torque_at(result, args.at):
            print(f'T_f at {row["speed_deg_s"]:g} deg/s: identified {row["identified_nm"]:.4f} '
                  f'N*m, seed Table 1 {row["table1_nm"]:.4f} N*m')
        for label, path in (('parameters', args.out_yaml), ('plot', args.plot)):
            if path:
                print(f'{label}: {path}')
    return 0
