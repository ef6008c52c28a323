"""
Late commands, offline: which rule for a missing command keeps the loop stable.

``python benchmarks/late_commands.py [--json] [--seed N] [--controller KIND] [--every N]
[--knot N] [--tolerance V] [--preview N] [--design NAME]``

Runs the offline closed loop (:func:`ehservo_ros.core.closed_loop.simulate`) with the
timing model of :mod:`ehservo_ros.core.timing` for five timing cases (a persistent latency
beyond the period, as at normal priority with a busy core; stalls of 6 ms at 20/s on a
1.2 ms latency; 10 ms stalls at 50/s; 20 ms stalls at 20/s; the model fitted to a live
setpoint run at normal priority, 7 ms stalls 108 times a second) and every candidate design:

* ``last``: the plant holds the last command (the rule before issue 14);
* ``null``: the valve to null on a missing command;
* ``horizon_fbX``: the controller's predicted feed-forward
  (:class:`~ehservo_ros.core.timing.CommandHorizon`, 50 periods, every 5th, a point
  every ``--knot`` periods as the nodes send it, default theirs; predicted on the next
  ``--preview`` periods of the true reference, as the controller node predicts on its
  reference batch: by default the fewest that config/command.yaml's batches leave it, 21)
  plus the last command's feedback decaying by X per period;
* ``soft_last``: the last command held, with the SMC's gains reduced (c1 10000, c2 200,
  k1 100) -- a real-time-mode gain reduction;
* ``horizon_fb0.5_bw100``: the horizon with the SMC's feedback slowed to 100 rad/s
  (composite+: c1 x 0.25, c2 and k1 x 0.5; ``node.realtime_bandwidth``);
* ``horizon_fb0.5_bw100_governor``: the real-time default, that and the reference governor
  (:mod:`ehservo_ros.core.governor`: the setpoint move re-planned from the axis after a
  stall, 10 periods after the controller asks; a sine is never re-planned, so its figures
  are those of the design without it).

Per case and design: the README's setpoint sequence (0.5, -0.3, 0 rad, 6 s apart) -- the
first trip the nodes would latch, the largest load pressure and tracking error, the end
errors -- and a 1 deg 5 Hz sine's amplitude and phase errors minus those of the lockstep
run (no timing faults) of the same controller and gains.
"""

import argparse
import json
import math
from pathlib import Path
import sys

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ehservo_ros.core.closed_loop import simulate  # noqa: E402
from ehservo_ros.core.controllers import limit_bandwidth, REALTIME_BANDWIDTH  # noqa: E402
from ehservo_ros.core.governor import (GovernedSetpoints, GovernorParams,  # noqa: E402
                                       ReferenceGovernor)
from ehservo_ros.core.metrics import tracking_error_at  # noqa: E402
from ehservo_ros.core.paramspec import load_ros_parameters  # noqa: E402
from ehservo_ros.core.plant_params import PlantParams  # noqa: E402
from ehservo_ros.core.reference import batch_preview  # noqa: E402
from ehservo_ros.core.signals import ShapedSetpoints, Sine  # noqa: E402
from ehservo_ros.core.sweep import config_for  # noqa: E402
from ehservo_ros.core.timing import (CommandHorizon, first_trip, HorizonParams,  # noqa: E402
                                     TimingModel, TimingParams)
import numpy as np  # noqa: E402

DT = 1e-3
# the controller node predicts its horizon on the batch's future: what the command node's
# batches (config/command.yaml) leave it at least
_BATCHING = load_ros_parameters(ROOT / 'config' / 'command.yaml', 'command_node')['node']
PREVIEW = batch_preview(_BATCHING['batch'], _BATCHING['batch_span'])
CASES = {
    'latency_2.5ms': {'latency': 2.5e-3, 'jitter': 0.3},
    'stalls_6ms_20/s': {'latency': 1.2e-3, 'jitter': 0.3, 'stall_rate': 20.0,
                        'stall_mean': 6e-3},
    'stalls_10ms_50/s': {'latency': 4e-4, 'jitter': 0.5, 'stall_rate': 50.0,
                         'stall_mean': 10e-3},
    'stalls_20ms_20/s': {'latency': 4e-4, 'jitter': 0.5, 'stall_rate': 20.0,
                         'stall_mean': 20e-3},
    # fit_latencies of a live run's bag: the setpoint sequence at normal priority, no busy
    # process, 2026-12-17 (benchmarks/realtime.py --setpoints --priority 0; it tripped)
    'live_fit_7ms_108/s': {'latency': 6.1e-4, 'jitter': 0.21, 'stall_rate': 107.6,
                           'stall_mean': 6.9e-3, 'stall_max': 0.31},
}
# --long: stalls as at normal priority beside a busy process (p99 latency ~140 ms live)
LONG_CASES = {
    'stalls_60ms_3/s': {'latency': 1.2e-3, 'jitter': 0.5, 'stall_rate': 3.0,
                        'stall_mean': 60e-3, 'stall_max': 0.2},
    'stalls_120ms_2/s': {'latency': 1.2e-3, 'jitter': 0.5, 'stall_rate': 2.0,
                         'stall_mean': 120e-3, 'stall_max': 0.3},
}
TARGETS, TIMES, SEQ_DURATION = (0.5, -0.3, 0.0), (0.5, 6.5, 12.5), 18.0


def setpoint_run(plant, ctl, timing=None, *, governed=False, **kw):
    """Return the setpoint-sequence figures of one run (trip, pressures, end errors)."""
    if governed:
        sig = GovernedSetpoints(TARGETS, TIMES)
        kw['governor'] = ReferenceGovernor(GovernorParams())
    else:
        sig = ShapedSetpoints(TARGETS, TIMES, SEQ_DURATION)
    res = simulate(plant, ctl, sig, SEQ_DURATION, timing=timing, **kw)
    fault = first_trip(res)
    ends = [float(res.theta[0, int(round(t / DT)) - 1] - target)
            for t, target in zip(TIMES[1:] + (SEQ_DURATION,), TARGETS)]
    return {'trip': None if fault is None else f'{fault.kind} at {fault.time:.3f} s',
            'max_pressure_mpa': float(np.max(np.abs(res.x[0, 2]))) / 1e6,
            'max_error_deg': math.degrees(float(np.max(np.abs(res.error[0])))),
            'end_error_mrad': [1e3 * e for e in ends],
            'miss_pct': None if res.events is None else res.events.miss_pct,
            'replans': sig.replans if governed else None}


def sine_run(plant, ctl, timing=None, *, frequency=5.0, duration=3.0, governed=False, **kw):
    """Return (amplitude error [%], phase error [deg], trip) of a 1 deg sine (never governed)."""
    res = simulate(plant, ctl, Sine(amplitude=math.radians(1.0), frequency=frequency),
                   duration, timing=timing, **kw)
    tr = tracking_error_at(res.t, res.r[0], res.theta[0], frequency, settle_time=0.5)
    fault = first_trip(res)
    return (float(tr.amplitude_error_pct), float(tr.phase_error_deg),
            None if fault is None else fault.kind)


def designs(plant, kind, every=5, knot=HorizonParams().knot,
            tolerance=HorizonParams().tolerance, steps=HorizonParams().steps,
            preview=PREVIEW):
    """Return ``{name: (controller config, simulate keywords factory)}``."""
    cfg = config_for(kind)
    soft = config_for(kind, None, **{f'{kind}.c1': 10000.0, f'{kind}.c2': 200.0,
                                     f'{kind}.k1': 100.0}) if kind.startswith('smc') else cfg

    def horizon(fb):
        return lambda: {'hold': 'horizon', 'feedback': fb,
                        'horizon': CommandHorizon(cfg, plant, dt=DT, every=every, knot=knot,
                                                  tolerance=tolerance, steps=steps,
                                                  preview=preview)}
    out = {'last': (cfg, lambda: {'hold': 'last'}),
           'null': (cfg, lambda: {'hold': 'null'})}
    for fb in (0.0, 0.5, 0.8, 1.0):
        out[f'horizon_fb{fb:g}'] = (cfg, horizon(fb))
    out['soft_last'] = (soft, lambda: {'hold': 'last'})
    # the horizon and the feedback slowed to 100 rad/s (controller_node's
    # node.realtime_bandwidth); with the reference governor, the real-time default
    slow = limit_bandwidth(cfg, REALTIME_BANDWIDTH)

    def slow_horizon(governed):
        return lambda: {'hold': 'horizon', 'feedback': 0.5, 'governed': governed,
                        'horizon': CommandHorizon(slow, plant, dt=DT, every=every, knot=knot,
                                                  tolerance=tolerance, steps=steps,
                                                  preview=preview)}
    out[f'horizon_fb0.5_bw{REALTIME_BANDWIDTH:g}'] = (slow, slow_horizon(False))
    out[f'horizon_fb0.5_bw{REALTIME_BANDWIDTH:g}_governor'] = (slow, slow_horizon(True))
    return out


def main(argv=None):
    """Run the comparison; print JSON or a table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--json', action='store_true', help='print JSON only')
    parser.add_argument('--seed', type=int, default=1, help='seed of the timing model')
    parser.add_argument('--controller', default='smc_plus', help='controller kind')
    parser.add_argument('--every', type=int, default=5,
                        help='periods between two horizons (node.horizon.every)')
    parser.add_argument('--knot', type=int, default=HorizonParams().knot,
                        help='periods between two points of a horizon (node.horizon.knot)')
    parser.add_argument('--tolerance', type=float, default=HorizonParams().tolerance,
                        help='largest error of the line between two points [V] '
                        '(node.horizon.tolerance)')
    parser.add_argument('--steps', type=int, default=HorizonParams().steps,
                        help='periods of a horizon (node.horizon.steps)')
    parser.add_argument('--preview', type=int, default=PREVIEW,
                        help='periods of the true reference a horizon is predicted on '
                        '(default: batch_span - batch + 1 of config/command.yaml; 0: one '
                        'sample extrapolated)')
    parser.add_argument('--long', action='store_true',
                        help='the long-stall cases (a busy core at normal priority) instead')
    parser.add_argument('--design', action='append', default=None,
                        help='run only this design (repeatable; the lockstep runs always)')
    args = parser.parse_args(argv)
    plant = PlantParams()
    out = {'controller': args.controller, 'seed': args.seed, 'every': args.every,
           'knot': args.knot, 'tolerance': args.tolerance, 'steps': args.steps,
           'preview': args.preview, 'cases': {}}
    table = designs(plant, args.controller, args.every, args.knot, args.tolerance,
                    args.steps, args.preview)
    # each design against the lockstep run of its own gains
    lock = {}
    for name, (cfg, _) in table.items():
        if args.design and name not in args.design and name != 'last':
            continue
        key = next((k for k, c in lock.items() if c[0] == cfg), name)
        lock.setdefault(key, (cfg, sine_run(plant, cfg)))
    out['lockstep_sine'] = {k: {'amplitude_error_pct': v[1][0], 'phase_error_deg': v[1][1]}
                            for k, v in lock.items()}
    out['lockstep_setpoints'] = setpoint_run(plant, table['last'][0])
    for case, kw in (LONG_CASES if args.long else CASES).items():
        tp = TimingParams(seed=args.seed, **kw)
        rows = {}
        for name, (cfg, make_kw) in table.items():
            if args.design and name not in args.design:
                continue
            ref = next(v for c, v in lock.values() if c == cfg)
            row = setpoint_run(plant, cfg, TimingModel(tp, DT), **make_kw())
            a, p, trip = sine_run(plant, cfg, TimingModel(tp, DT), **make_kw())
            row.update(sine_amplitude_vs_lockstep_pt=a - ref[0],
                       sine_phase_vs_lockstep_deg=p - ref[1], sine_trip=trip)
            rows[name] = row
        out['cases'][case] = rows
    if args.json:
        print(json.dumps(out))
        return 0
    for case, rows in out['cases'].items():
        print(f'[{case}] misses {next(iter(rows.values()))["miss_pct"]:.1f} %')
        for name, r in rows.items():
            ends = ' '.join(f'{e:+.3f}' for e in r['end_error_mrad'])
            print(f'  {name:28s} trip={str(r["trip"]):28s} p_max={r["max_pressure_mpa"]:6.2f} '
                  f'MPa e_max={r["max_error_deg"]:6.2f} deg ends[mrad]={ends}  sine '
                  f'{r["sine_amplitude_vs_lockstep_pt"]:+.2f} pt '
                  f'{r["sine_phase_vs_lockstep_deg"]:+.2f} deg {r["sine_trip"] or ""}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
