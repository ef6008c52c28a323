"""
``ehservo plant-info``: the plant's linearisation and its sine-tracking envelope.

Prints seed eq. 27's coefficients of the configured plant (reference sec. 2) and the highest
sine frequency a controller could track at the given amplitude without saturating the valve
(reference sec. 3, :mod:`ehservo_ros.core.envelope`).
"""

import json
import math
import sys

from ..core.envelope import frequency_limit
from ..core.linear import linearize
from ..core.paramspec import ParameterError
from ..core.plant_params import load_plant_params

__all__ = ['add_parser', 'plant_info', 'run']


def plant_info(params, amplitude_deg=1.0):
    """Return the figures of ``plant-info`` as a dict (keys as in the JSON output)."""
    if not (math.isfinite(amplitude_deg) and 0.0 < amplitude_deg <= 360.0):
        raise ParameterError(f'parameter amplitude_deg = {amplitude_deg!r} is out of range: '
                             'allowed finite, 0 < value <= 360')
    lin = linearize(params.hydraulics)
    return {
        'wh2': lin.wh2,
        'two_xi_wh': lin.two_xi_wh,
        'b': lin.b,
        'wh_hz': lin.wh_hz,
        'xi_h': lin.xi_h,
        'kq': lin.kq,
        'amplitude_deg': amplitude_deg,
        'f_limit_hz': frequency_limit(params, math.radians(amplitude_deg)),
    }


def run(args):
    """Print the plant information; return the exit code."""
    try:
        params = load_plant_params(args.config)
        info = plant_info(params, args.amplitude_deg)
    except ParameterError as exc:
        print(f'ehservo plant-info: {exc}', file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f'plant: {args.config or "built-in reference plant (config/plant.yaml defaults)"}')
    print('linearisation at rest (seed eq. 27: '
          "theta''' = -wh2 theta' - two_xi_wh theta'' + b u)")
    print(f'  w_h^2      = {info["wh2"]:10.1f} 1/s^2')
    print(f'  2 xi_h w_h = {info["two_xi_wh"]:10.3f} 1/s')
    print(f'  b          = {info["b"]:10.1f} rad/(s^3 V)')
    print(f'  w_h        = {info["wh_hz"]:10.3f} Hz')
    print(f'  xi_h       = {info["xi_h"]:10.4f}')
    print(f'envelope (reference sec. 3): a {info["amplitude_deg"]:g} deg sine is trackable '
          f'without valve saturation up to f_limit = {info["f_limit_hz"]:.2f} Hz')
    return 0


def add_parser(subparsers):
    """Register ``plant-info``."""
    parser = subparsers.add_parser(
        'plant-info', help='linearisation and sine-tracking envelope of the plant',
        description=__doc__.strip().splitlines()[0])
    parser.add_argument('--config', default=None,
                        help='plant parameter file (ROS form, plant_node section)')
    parser.add_argument('--amplitude-deg', type=float, default=1.0,
                        help='sine amplitude for the envelope [deg] (default 1)')
    parser.add_argument('--json', action='store_true', help='print JSON')
    parser.set_defaults(func=run)
