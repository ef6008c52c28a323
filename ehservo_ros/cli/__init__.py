"""
The ``ehservo`` command-line tool: one entry point, one module per subcommand.

Each subcommand module in :data:`SUBCOMMANDS` provides ``add_parser(subparsers)``, which
registers its parser and sets ``func`` to a callable taking the parsed arguments and
returning an exit code.
"""

import argparse
import importlib
import signal

from ..rosenv import ensure_loopback

__all__ = ['SUBCOMMANDS', 'build_parser', 'main']

SUBCOMMANDS = [
    'identify',
    'plant_info',
    'run',
    'setpoint',
    'sweep',
    'replay',
    'analyze',
    'suite',
    'calibrate_seed',
    'tune_pid',
]


def build_parser():
    """Return the argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog='ehservo',
        description='Electro-hydraulic rotary servo stack: simulate, control, record, analyse.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND')
    sub.required = True
    for name in SUBCOMMANDS:
        importlib.import_module(f'{__name__}.{name}').add_parser(sub)
    return parser


def main(argv=None):
    """Run ``ehservo`` with ``argv`` (default: the process arguments); return the exit code."""
    ensure_loopback()
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        # a shell without job control starts background jobs with SIGINT ignored: the
        # runner would then ignore Ctrl-C and the stop it sends its nodes (stop_all)
        signal.signal(signal.SIGINT, signal.default_int_handler)
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)
