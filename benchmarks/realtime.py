"""
Real-time mode at 1 kHz: deadline misses and command latency against a bare ping-pong.

``python benchmarks/realtime.py [--json] [--duration S] [--rounds N] [--priority P]
[--executor single|events|both] [--controller KIND] [--set NODE:PARAM=VALUE]
[--frequency HZ] [--amplitude-deg A] [--hog N] [--setpoints]``

Per round, for each executor kind:

1. Ping-pong baselines (two processes, the stack's QoS and executor): paced at the stack's
   1 kHz from a timer with the stack's SCHED_FIFO priority (like for like: each ping leaves a
   waiting process, as each joint state does), and back to back at normal priority (the
   middleware's best case, ``pingpong_b2b_*``). Both run before and after the stack; their
   samples are pooled.
2. The stack in real time (plant and controller at 1 kHz on wall-clock timers at SCHED_FIFO
   ``--priority`` where permitted, command node 10 below, recorder at normal priority when
   installed) for ``--duration``
   s. The plant measures, for every step, the time from publishing the joint state to
   receiving the command computed from it (the command latency: plant -> controller ->
   plant, a round trip through the control law; commands are paired with states by
   :class:`ehservo_ros.nodes.loopstats.AnswerTracker`), and counts a missed deadline when
   that command has not arrived by the next 1 kHz tick (the plant then steps with the
   previous command).

Each key is the median over ``--rounds`` (default 3) rounds; ``rounds`` lists the key figures
of every round. ``--executor both`` runs the SingleThreadedExecutor, then
rclpy.experimental.EventsExecutor, in every node and in the ping-pong.

Tracking (issue 14): every round also fits the recorded angle against the recorded
reference at ``--frequency`` (``amplitude_error_pct``, ``phase_error_deg``, settled after
0.5 s) and gives ``lockstep_amplitude_error_pct``/``lockstep_phase_error_deg``: the same
experiment in lockstep, i.e. the offline closed loop it equals within 1e-9 rad
(docs/interface.md), with the gains the live controller ran (real time slows the SMC's
feedback, ``node.realtime_bandwidth``; ``lockstep_configured_*`` are the gains as
configured), and ``offline_amplitude_error_pct``/``offline_phase_error_deg``: the
offline loop with the timing model fitted to this round's recorded latencies
(:func:`ehservo_ros.core.timing.fit_latencies` of
:func:`ehservo_ros.analysis.bagdata.command_latencies`; ``timing_fit`` lists it).
``trips`` counts rounds with a plant or controller fault. ``--hog N`` runs N busy processes
(``while True: pass``) during the stack runs. ``--setpoints`` runs the README's by-hand
sequence instead of the sine (profile setpoint; 0.5, -0.3, 0 rad, ``--duration`` / 3
apart, the first 1 s after the plant's first real-time step): ``setpoint_errors_mrad`` is
the angle minus the target just before the next one was written (empty for a target no
reader acknowledged within 30 s; ``setpoints_lost`` counts them).

JSON: the top level is the nodes' default executor (``events``); with ``--executor both``
the other one is beside it under ``single``. Keys per executor:
``deadline_miss_pct`` (target < 1), ``latency_p50_us``, ``latency_p99_us``,
``pingpong_p99_us`` (target latency_p99_us <= 1.5 * pingpong_p99_us; ``p99_ratio`` is that
quotient), ``pingpong_p50_us``, ``pingpong_b2b_p50_us``, ``pingpong_b2b_p99_us``,
``state_age_p50_us``/``p99_us`` (joint state on arrival at the controller: the first half of
the round trip), ``controller_compute_mean_us``, ``period_jitter_us``, ``steps``,
``plant_faults``, ``controller_faults``, ``trips``, ``replans`` (the reference governor's
re-plan requests after stalls, core/governor.py), the tracking keys above,
``cpu_pct`` (per loop node, % of one core, from its own process clock over its life: every
thread, whatever the machine's load) and ``loop_cpu_pct`` (their sum); top level also
``priority``, ``recorder``, ``controller``, ``executor``, ``hog``.
"""

import argparse
import json
import math
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import threading
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ehservo_ros.rosenv import ensure_loopback  # noqa: E402

ensure_loopback()
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 101))

from ehservo_ros.cli.run import (  # noqa: E402,I100
    Experiment, recorder_available, run_experiment, wait_for_first_step)
from ehservo_ros.nodes.pingpong import measure as pingpong  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402


STEP = 0.001
DEFAULT_EXECUTOR = 'events'
SETPOINTS = (0.5, -0.3, 0.0)
# seconds `ehservo setpoint` may take to find the command node and have its acknowledgement
SETPOINT_WAIT = 30.0


def _send_setpoints(out, duration, stop):
    """Wait for the plant's first step, then send the setpoints every ``duration / 3``."""
    from ehservo_ros.cli.setpoint import publish_setpoint
    # not before the plant steps: it waits for the recorder, and a target sent before it
    # moves the reference away from an axis that is not yet simulated (a step of the whole
    # move, tripping following_error at the first state: two runs did)
    wait_for_first_step(out, timeout=120, stop=stop, poll=0.1)
    time.sleep(1.0)
    sent = []
    start = time.monotonic()
    for i, target in enumerate(SETPOINTS):
        # on a fixed schedule: a slow discovery of one target does not push the next ones
        # (and the last) towards the end of the run
        if stop.wait(max(0.0, start + i * duration / 3.0 - time.monotonic())):
            break
        # as `ehservo setpoint` does, with time for a busy machine's discovery; a target no
        # reader acknowledged is counted lost (its error is left empty)
        written = []
        readers = publish_setpoint(target, wait=SETPOINT_WAIT,
                                   on_publish=lambda: written.append(time.time_ns()))
        # the time it was written, not acknowledged: the acknowledgement came seconds after
        # the command node had taken the target in some runs, and the angle then measured
        # was already the next target's
        sent.append((written[0] if written else time.time_ns(), readers))
    return sent


def stack(duration, executor, out, controller, priority=0, sets=(), *, frequency=13.0,
          amplitude_deg=1.0, setpoints=False):
    """Run the stack in real time; return the run summary (with ``setpoint_times_ns``)."""
    overrides = {n: {'node.executor': executor}
                 for n in ('plant_node', 'controller_node', 'command_node', 'recorder_node')}
    del overrides['recorder_node']['node.executor']
    for node in ('plant_node', 'controller_node'):
        overrides[node]['node.sched_priority'] = priority
    # the reference is on the data path too: below the loop, above everything else
    overrides['command_node']['node.sched_priority'] = max(0, priority - 10)
    for item in sets:
        name, _, value = item.partition('=')
        node, _, key = name.partition(':')
        overrides[node][key] = yaml.safe_load(value)
    spec = {'name': f'bench_realtime_{executor}', 'mode': 'realtime',
            'duration': duration + (3.0 if setpoints else 0.0), 'step': STEP,
            'controller': controller, 'record': True, 'timeout': 60 + 5 * duration,
            'overrides': overrides}
    if setpoints:
        spec['profile'] = 'setpoint'
    else:
        spec.update(profile='sine', signal={'amplitude': math.radians(amplitude_deg),
                                            'frequency': frequency})
    exp = Experiment(spec)
    stop, sent = threading.Event(), []
    sender = threading.Thread(target=lambda: sent.extend(
        _send_setpoints(out, duration, stop))) if setpoints else None
    if sender is not None:
        sender.start()
    try:
        code, summary = run_experiment(exp, out, log=lambda *a: None)
    finally:
        stop.set()
        if sender is not None:
            sender.join()
    if code != 0:
        raise SystemExit(f'stack run failed: {summary["failure"]} (logs in {out})')
    summary['setpoint_times_ns'] = sent
    return summary


def controller_stats(summary):
    """Return the controller's last diagnostics recorded in the run's bag ({} if none)."""
    if not summary.get('bag'):
        return {}
    from ehservo_ros.analysis.bagdata import read_bag
    last = {}
    for _, name, _, values in read_bag(summary['bag']).diagnostics:
        if name == 'ehservo/controller_node':
            last = values
    out = {}
    for key, value in last.items():
        try:
            out[key] = float(value)
        except (TypeError, ValueError):
            out[key] = value
    return out


def live_law(args):
    """
    Return (the controller configuration as given, the one the live controller runs).

    The controller parameters of ``--set controller_node:...`` apply to both; real time
    slows the SMC's feedback by ``node.realtime_bandwidth`` (docs/realtime.md).
    """
    from ehservo_ros.core.controllers import limit_bandwidth, REALTIME_BANDWIDTH
    from ehservo_ros.core.sweep import config_for
    given, bandwidth = {}, REALTIME_BANDWIDTH
    for item in args.set:
        name, _, value = item.partition('=')
        node, _, key = name.partition(':')
        if node != 'controller_node' or key == 'kind':
            continue
        if key == 'node.realtime_bandwidth':
            bandwidth = float(yaml.safe_load(value))
        elif not key.startswith('node.'):
            given[key] = yaml.safe_load(value)
    config = config_for(args.controller, None, **given)
    return config, limit_bandwidth(config, bandwidth)


def live_preview(args):
    """
    Return the periods of future reference the live controller had from its batches.

    ``node.batch`` and ``node.batch_span`` of config/command.yaml, or of ``--set
    command_node:...`` (:func:`~ehservo_ros.core.reference.batch_preview`).
    """
    from ehservo_ros.core.paramspec import load_ros_parameters
    from ehservo_ros.core.reference import batch_preview
    node = dict(load_ros_parameters(ROOT / 'config' / 'command.yaml', 'command_node')['node'])
    for item in args.set:
        name, _, value = item.partition('=')
        if name in ('command_node:node.batch', 'command_node:node.batch_span'):
            node[name.rpartition('.')[2]] = int(yaml.safe_load(value))
    return batch_preview(node['batch'], node['batch_span'])


def tracking(summary, args):
    """
    Return the tracking keys of one round (module text) from its bag.

    Sine: amplitude and phase error of the run, of the lockstep oracle and of the offline
    loop with the timing model fitted to the run. Setpoints: the errors before each next
    target.
    """
    from ehservo_ros.analysis.bagdata import command_latencies, read_bag
    from ehservo_ros.core.closed_loop import simulate
    from ehservo_ros.core.metrics import tracking_error_at
    from ehservo_ros.core.paramspec import ParameterError
    from ehservo_ros.core.plant_params import PlantParams
    from ehservo_ros.core.signals import Sine
    from ehservo_ros.core.sweep import trajectory_state
    from ehservo_ros.core.timing import (CommandHorizon, fit_latencies, HorizonParams,
                                         TimingModel)
    if not summary.get('bag'):
        return {}
    data = read_bag(summary['bag'])
    js = data.series['joint_states']
    theta = js.fields['position']
    if args.setpoints:
        out = []
        sent = list(summary.get('setpoint_times_ns') or [])
        times = [t for t, _ in sent]
        ends = times[1:] + [int(js.t_ns[-1])]
        for target, end, (_, readers) in zip(SETPOINTS, ends, sent):
            i = int(np.searchsorted(js.t_ns, end)) - 1
            out.append(1e3 * (float(theta[i]) - target) if i >= 0 and readers else None)
        return {'setpoint_errors_mrad': out,
                'setpoints_lost': len(SETPOINTS) - sum(1 for _, n in sent if n)}
    ref = data.series['reference']
    t = (js.t_ns - js.t_ns[0]) * 1e-9
    r = np.interp(js.t_ns - js.t_ns[0], ref.t_ns - js.t_ns[0], ref.fields['r'])
    tr = tracking_error_at(t, r, theta, args.frequency, settle_time=0.5)
    plant = PlantParams()
    sig = Sine(amplitude=math.radians(args.amplitude_deg), frequency=args.frequency)
    x0 = trajectory_state(plant, sig.evaluate(0.0))

    given, law = live_law(args)

    def offline(config=law, **kw):
        res = simulate(plant, config, sig, args.duration, x0=x0, **kw)
        fit = tracking_error_at(res.t, res.r[0], res.theta[0], args.frequency,
                                settle_time=0.5)
        return float(fit.amplitude_error_pct), float(fit.phase_error_deg)
    # the lockstep run of the controller as it ran live, and as configured beside it
    lock = offline()
    conf = lock if given == law else offline(given)
    out = {'amplitude_error_pct': float(tr.amplitude_error_pct),
           'phase_error_deg': float(tr.phase_error_deg),
           'lockstep_amplitude_error_pct': lock[0], 'lockstep_phase_error_deg': lock[1],
           'lockstep_configured_amplitude_error_pct': conf[0],
           'lockstep_configured_phase_error_deg': conf[1]}
    try:
        fitted = fit_latencies(command_latencies(data), STEP, seed=1)
        kw = {'timing': TimingModel(fitted, STEP), 'hold': args.hold}
    except ParameterError as exc:
        out['timing_fit'] = f'no fit: {exc}'
        return out
    if args.hold == 'horizon':
        hz = HorizonParams()  # the nodes' defaults: the horizon as the plant receives it
        # the controller predicts on the batch's future (docs/realtime.md)
        kw['horizon'] = CommandHorizon(law, plant, dt=STEP, steps=hz.steps,
                                       preview=live_preview(args), every=hz.every,
                                       knot=hz.knot, tolerance=hz.tolerance)
    pred = offline(**kw)
    out.update(offline_amplitude_error_pct=pred[0], offline_phase_error_deg=pred[1],
               timing_fit={k: getattr(fitted, k) for k in fitted.__dataclass_fields__})
    return out


def measure(executor, args, tmp):
    """Return the metrics of one executor kind."""
    # the baselines before and after the stack run (the load of a shared machine drifts):
    # paced at the stack's rate with its executor and priority (like for like), and
    # back to back at normal priority (the middleware's best case)
    paced = pingpong(args.pingpong, executor, period=STEP, priority=args.priority)
    b2b = pingpong(args.pingpong, executor)
    hogs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            for _ in range(args.hog)]
    try:
        summary = stack(args.duration, executor, Path(tmp) / executor, args.controller,
                        args.priority, args.set, frequency=args.frequency,
                        amplitude_deg=args.amplitude_deg, setpoints=args.setpoints)
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    paced = np.array(paced + pingpong(args.pingpong, executor, period=STEP,
                                      priority=args.priority))
    b2b = np.array(b2b + pingpong(args.pingpong, executor))
    st = summary['plant_stats'] or {}
    ctl = controller_stats(summary)
    steps = st.get('steps') or 0
    from ehservo_ros.cli.run import read_stats
    # CPU per node [% of a core] from its own clock (every thread), independent of the load
    cpu = {node: (read_stats(Path(tmp) / executor, node) or {}).get('cpu_pct')
           for node in ('plant_node', 'controller_node', 'command_node')}
    # the reference governor's re-plan requests (after stalls: core/governor.py)
    sent = (read_stats(Path(tmp) / executor, 'controller_node') or {}).get('published', {})
    return {
        'cpu_pct': cpu,
        'loop_cpu_pct': sum(v for v in cpu.values() if v is not None),
        **tracking(summary, args),
        'deadline_miss_pct': 100.0 * st.get('missed_deadlines', 0) / steps if steps else None,
        'latency_p50_us': st.get('latency_p50_us'),
        'latency_p99_us': st.get('latency_p99_us'),
        'pingpong_p50_us': float(np.percentile(paced, 50) * 1e6),
        'pingpong_p99_us': float(np.percentile(paced, 99) * 1e6),
        'pingpong_b2b_p50_us': float(np.percentile(b2b, 50) * 1e6),
        'pingpong_b2b_p99_us': float(np.percentile(b2b, 99) * 1e6),
        'period_jitter_us': st.get('period_jitter_us'),
        'period_mean_us': st.get('period_mean_us'),
        'plant_compute_mean_us': st.get('compute_mean_us'),
        'steps': steps,
        # a loop this late can destabilise the axis: a trip ends the meaningful part
        'plant_fault': st.get('fault'),
        'controller_fault': ctl.get('fault'),
        'controller_compute_mean_us': ctl.get('compute_mean_us'),
        'controller_compute_p99_us': ctl.get('compute_p99_us'),
        'controller_late_states': ctl.get('late_states'),
        'state_age_p50_us': ctl.get('latency_p50_us'),
        'state_age_p99_us': ctl.get('latency_p99_us'),
        'commands_received': st.get('input_ok'),
        'replans': sent.get('/reference_replan'),
    }


def combine(rounds):
    """Return the median of every numeric key over the rounds, with the rounds' key figures."""
    out = {}
    for key, value in rounds[0].items():
        values = [r[key] for r in rounds if isinstance(r.get(key), (int, float))
                  and not isinstance(r.get(key), bool)]
        if isinstance(value, (int, float)) and not isinstance(value, bool) and values:
            out[key] = float(np.median(values))
        else:
            out[key] = value
    for r in rounds:
        r['p99_ratio'] = r['latency_p99_us'] / r['pingpong_p99_us']
    out['p99_ratio'] = float(np.median([r['p99_ratio'] for r in rounds]))
    out['plant_faults'] = [r['plant_fault'] for r in rounds]
    out['controller_faults'] = [r['controller_fault'] for r in rounds]
    out['trips'] = sum(1 for r in rounds if r['plant_fault'] not in (None, 'none')
                       or r['controller_fault'] not in (None, 'none'))
    keys = ('deadline_miss_pct', 'loop_cpu_pct', 'latency_p99_us', 'pingpong_p99_us',
            'p99_ratio', 'plant_fault', 'controller_fault', 'amplitude_error_pct',
            'phase_error_deg', 'offline_amplitude_error_pct', 'offline_phase_error_deg',
            'setpoint_errors_mrad', 'setpoints_lost', 'replans')
    out['rounds'] = [{k: r[k] for k in keys if k in r} for r in rounds]
    return out


def main(argv=None):
    """Run the benchmark; print a table or JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--json', action='store_true', help='print JSON only')
    parser.add_argument('--duration', type=float, default=5.0, help='run time [s]')
    parser.add_argument('--rounds', type=int, default=3,
                        help='baseline + stack rounds per executor (medians reported)')
    parser.add_argument('--pingpong', type=int, default=2000, help='round trips per baseline')
    parser.add_argument('--controller', default='smc_plus', help='controller kind')
    parser.add_argument('--executor', choices=('single', 'events', 'both'), default='both')
    parser.add_argument('--priority', type=int, default=50,
                        help='SCHED_FIFO priority of plant, controller and ping-pong, command '
                        'node 10 below (0: normal scheduling)')
    parser.add_argument('--set', action='append', default=[], metavar='NODE:PARAM=VALUE',
                        help='a further parameter, e.g. plant_node:node.realtime_take=poll')
    parser.add_argument('--out', help='keep the runs (logs, bags) in this folder')
    parser.add_argument('--frequency', type=float, default=13.0, help='sine frequency [Hz]')
    parser.add_argument('--amplitude-deg', type=float, default=1.0, help='sine amplitude [deg]')
    parser.add_argument('--hog', type=int, default=0,
                        help='busy processes running beside the stack')
    parser.add_argument('--setpoints', action='store_true',
                        help='the by-hand setpoint sequence instead of the sine')
    parser.add_argument('--hold', choices=('last', 'horizon', 'null'), default='horizon',
                        help="the plant's rule for a late command (offline prediction too)")
    args = parser.parse_args(argv)
    args.set = list(args.set) + [f'plant_node:node.horizon.missing_command={args.hold}']
    kinds = ['single', 'events'] if args.executor == 'both' else [args.executor]
    with tempfile.TemporaryDirectory() as tmp:
        results = {k: combine([measure(k, args, Path(args.out or tmp) / f'round{r}')
                               for r in range(args.rounds)]) for k in kinds}
    # the top level is the nodes' default configuration; the other executor beside it
    top = DEFAULT_EXECUTOR if DEFAULT_EXECUTOR in results else kinds[0]
    result = dict(results[top])
    for kind in kinds:
        if kind != top:
            result[kind] = results[kind]
    result.update(recorder=recorder_available(), controller=args.controller,
                  priority=args.priority, rounds_per_executor=args.rounds, executor=top,
                  hog=args.hog, hold=args.hold,
                  experiment='setpoints' if args.setpoints else
                  f'sine {args.amplitude_deg:g} deg {args.frequency:g} Hz')
    if args.json:
        print(json.dumps(result))
    else:
        for kind in kinds:
            print(f'[{kind}] (median of {args.rounds} rounds)')
            for key, value in results[kind].items():
                print(f'  {key:28s} {value:.4g}' if isinstance(value, float) else
                      f'  {key:28s} {value}')
        print(f'recorder: {result["recorder"]}, priority: {args.priority}, hog: {args.hog}')
    # a run that tripped says so (every round's faults are listed)
    return 1 if any(results[k]['trips'] for k in kinds) else 0


if __name__ == '__main__':
    sys.exit(main())
