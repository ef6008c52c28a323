"""
Bandwidth cost of a position-only reference (a flight-simulator host sends only angles).

``python benchmarks/position_only.py [--json] [--controllers pid,smc_plus] [--window 8]``

For each controller and frequency, the offline closed loop (``core.closed_loop.simulate``,
the oracle the lockstep stack equals) tracks a 1 deg sine twice: with the exact r, r', r'',
r''' (what the command node's full reference carries) and with r only, the derivatives
estimated causally by :class:`ehservo_ros.nodes.refmsg.PositionOnlyEstimator` from the
sampled angles, exactly as controller_node does with a position-only stream. Reports
amplitude and phase error (reference-plant.md sec. 6) and the double-ten bandwidth over
the tested frequencies, for both.
"""

import argparse
import json
import math
from pathlib import Path
import sys

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ehservo_ros.core.closed_loop import simulate  # noqa: E402
from ehservo_ros.core.metrics import tracking_error_at  # noqa: E402
from ehservo_ros.core.plant_params import load_plant_params  # noqa: E402
from ehservo_ros.core.signals import make_signal  # noqa: E402
from ehservo_ros.nodes.refmsg import PositionOnlyEstimator  # noqa: E402

AMPLITUDE = math.radians(1.0)
FREQUENCIES = (5.0, 10.0, 13.0, 14.0, 15.0, 16.0, 18.0, 20.0, 22.0, 25.0)


class EstimatedSignal:
    """A signal seen through a position-only stream: r sampled, derivatives estimated."""

    def __init__(self, signal, dt, window):
        self.signal = signal
        self.estimator = PositionOnlyEstimator(dt, window)

    def evaluate(self, t):
        """Feed the next sample (called once per step, in order) and return the estimate."""
        return self.estimator.update(self.signal.evaluate(t).r)


def track(plant, controller, frequency, duration, window=None):
    """Return (amplitude_error_pct, phase_error_deg) of one run."""
    signal = make_signal('sine', {'amplitude': AMPLITUDE, 'frequency': frequency})
    if window is None:
        used = signal
    else:
        used = EstimatedSignal(signal, plant.integrator.step, window)
    res = simulate(plant, controller, used, duration)
    exact = signal.evaluate(res.t).r
    err = tracking_error_at(res.t, exact, res.theta[0], frequency, settle_time=0.4)
    return float(err.amplitude_error_pct), float(err.phase_error_deg)


def bandwidth(rows):
    """Highest tested frequency up to which every row passes double ten."""
    best = 0.0
    for f, amp, phase in rows:
        if abs(amp) < 10.0 and abs(phase) < 10.0:
            best = f
        else:
            break
    return best


def main(argv=None):
    """Run the comparison; print a table or JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--json', action='store_true')
    parser.add_argument('--controllers', default='pid,smc_paper,smc_plus')
    parser.add_argument('--window', type=int, default=8, help='estimator samples')
    parser.add_argument('--duration', type=float, default=1.0, help='run length [s]')
    args = parser.parse_args(argv)
    plant = load_plant_params(ROOT / 'config' / 'plant.yaml')
    out = {}
    for controller in args.controllers.split(','):
        full, pos = [], []
        for f in FREQUENCIES:
            full.append((f, *track(plant, controller, f, args.duration)))
            pos.append((f, *track(plant, controller, f, args.duration, args.window)))
        out[controller] = {
            'full': full, 'position_only': pos,
            'bandwidth_full_hz': bandwidth(full),
            'bandwidth_position_only_hz': bandwidth(pos)}
    if args.json:
        print(json.dumps(out))
        return 0
    print(f'1 deg sine, estimator window {args.window} samples; amplitude % / phase deg')
    for controller, res in out.items():
        print(f'\n{controller}:  f [Hz]   full reference      position only')
        for (f, a1, p1), (_, a2, p2) in zip(res['full'], res['position_only']):
            print(f'      {f:8g}   {a1:7.2f} / {p1:7.2f}   {a2:7.2f} / {p2:7.2f}')
        print(f'  double-ten bandwidth: full {res["bandwidth_full_hz"]:g} Hz, position only '
              f'{res["bandwidth_position_only_hz"]:g} Hz (tested frequencies)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
