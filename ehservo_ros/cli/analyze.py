"""
``ehservo analyze BAG... [--json] [--out DIR]``: metrics and report from recorded bags.

Without ``--out`` each bag's report goes beside it (``<bag>_analysis/``); with ``--out`` one
report covers every bag. Two or more bags are also printed side by side.
"""

import json
import sys

__all__ = ['add_parser', 'run']

_ROLES = ('joint_states', 'valve_command', 'reference', 'diagnostics', 'friction')


def add_parser(subparsers):
    """Register the ``analyze`` subcommand."""
    p = subparsers.add_parser(
        'analyze', help='metrics and a report (tables, plots) from recorded bags',
        description='Analyse rosbag2 MCAP bags (folders or .mcap files) from the stack or '
                    'from a real rig with the same topics: detect the experiment, compute '
                    'amplitude/phase error and double ten (sines), MSE/MAE/RMSE/MAPE and '
                    'creep (ramps), step metrics, a Bode estimate (chirps), and write a '
                    'markdown report with PNG plots.')
    p.add_argument('bags', nargs='+', metavar='BAG', help='rosbag2 folder or .mcap file')
    p.add_argument('--json', action='store_true',
                   help='print the metrics as JSON (a list, one object per bag)')
    p.add_argument('--out', metavar='DIR',
                   help='report folder for all bags (default: <bag>_analysis beside each bag)')
    p.add_argument('--no-report', action='store_true', help='print only, write no files')
    p.add_argument('--compare', action='store_true',
                   help='print the side-by-side table even for more than six bags')
    p.add_argument('--no-plots', action='store_true', help='write the report without PNGs')
    p.add_argument('--topic', action='append', default=[], metavar='ROLE=TOPIC',
                   help='topic of a role (' + ', '.join(_ROLES) + '), e.g. '
                        'reference=/rig/reference; repeatable')
    p.add_argument('--settle-time', type=float, metavar='S',
                   help='sines: time dropped before the fit [s] (default: 5 periods)')
    p.add_argument('--joint', metavar='NAME',
                   help='joint to analyse in multi-joint joint states (default: the first)')
    p.set_defaults(func=run)
    return p


def _topics(items):
    out = {}
    for item in items:
        role, sep, topic = item.partition('=')
        if not sep or role not in _ROLES or not topic.startswith('/'):
            raise ValueError(f'--topic {item!r}: expected ROLE=/topic with ROLE one of '
                             + ', '.join(_ROLES))
        out[role] = topic
    return out


def run(args):
    """Analyse ``args.bags``; return 0, or 1 if any bag could not be analysed."""
    from ..analysis import (AnalysisError, analyze_bag, default_out_dir, format_comparison,
                            format_summary, write_report)
    try:
        topics = _topics(args.topic)
        if args.settle_time is not None and not args.settle_time >= 0.0:
            raise ValueError(f'--settle-time {args.settle_time!r}: allowed 0 <= value')
    except ValueError as exc:
        print(f'ehservo analyze: {exc}', file=sys.stderr)
        return 2
    analyses, failed = [], 0
    for bag in args.bags:
        try:
            analyses.append(analyze_bag(bag, topics=topics, joint=args.joint,
                                        settle_time=args.settle_time))
        except (AnalysisError, OSError) as exc:
            failed += 1
            print(f'ehservo analyze: {exc}', file=sys.stderr)
    reports = []
    if analyses and not args.no_report:
        try:
            if args.out:
                reports.append(write_report(analyses, args.out, plots=not args.no_plots))
            else:
                for a in analyses:
                    reports.append(write_report([a], default_out_dir(a.bag),
                                                plots=not args.no_plots))
        except OSError as exc:
            print(f'ehservo analyze: cannot write the report: {exc}', file=sys.stderr)
            failed += 1
    if args.json:
        print(json.dumps([a.to_dict() for a in analyses], indent=1))
    elif analyses:
        for a in analyses:
            print(f'{a.name}: {a.profile} ({a.sources.get("profile")}), controller '
                  f'{a.controller} ({a.sources.get("controller")})')
            for note in a.notes:
                print(f'  note: {note}')
        summary = format_summary(analyses, compare=args.compare or len(analyses) <= 6)
        if summary:
            print()
            print(summary)
        elif len(analyses) == 1:
            print()
            print(format_comparison(analyses))
        for path in reports:
            print(f'report: {path}')
    return 1 if failed else 0
