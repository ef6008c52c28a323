"""
``ehservo run CONFIG``: bring up the stack as separate processes and run one experiment.

See :data:`CONFIG_HELP` (printed by ``ehservo run --help``) for the experiment format.
"""

import argparse
from dataclasses import fields
import importlib.util
import json
import os
from pathlib import Path
import signal
import sys
import time

from ehservo_ros.cli.hosts import HOSTS_HELP, parse_hosts
from ehservo_ros.core.experiment import ExperimentSpec, MODES
from ehservo_ros.core.paramspec import from_mapping, ParameterError, read_yaml
from ehservo_ros.nodes.procs import NodeProcess, stop_all
import yaml

__all__ = ['CONFIG_HELP', 'Experiment', 'load_experiment', 'run_experiment', 'link_latest',
           'plant_stepping', 'wait_for_first_step', 'add_parser']

ROOT = Path(__file__).resolve().parents[2]

CONFIG_HELP = """\
experiment file (config/experiments/*.yaml), one experiment per file:

  experiment:
    name: sine_13hz_smc_plus     # used in the output folder and the summary
    mode: lockstep               # lockstep (default) | realtime
    duration: 1.0                # plant time to run [s]
    step: 0.001                  # control period = plant step [s] (1 kHz)
    controller: smc_plus         # pid | pid_ff | pid_tuned | smc_paper | smc_plus
    profile: sine                # a core signal, or setpoint (targets on /setpoint)
    signal:                      # the profile's parameters (SI: rad, rad/s, Hz, s)
      amplitude: 0.017453292519943295
      frequency: 13.0
    record: true                 # start recorder_node (bag in OUT/bag)
    timeout: 0                   # wall-clock limit [s]; 0: 60 + 20 * duration
    params:                      # parameter files; relative paths: this file, then repo
      plant: config/plant.yaml
      controller: config/controller.yaml
      command: config/command.yaml
    overrides:                   # further ROS parameters per node (dotted names)
      plant_node: {}             # e.g. {node.sched_priority: 50}: SCHED_FIFO in real time
      controller_node: {}
      command_node: {}
      recorder_node: {}
    security:                    # optional: SROS2 enclaves (docs/security.md)
      keystore: /path/to/keystore  # made with `ros2 security create_keystore`
      strategy: Enforce          # Enforce | Permissive
      enclave_root: /ehservo_ros # each node runs with --enclave <root>/<node>
""" + HOSTS_HELP + """

Output in OUT (default runs/<timestamp>-<name>): params/<node>.yaml (the overrides the
runner generated), logs/<node>.log, stats/<node>.json (each loop node's final statistics and
messages published per topic), bag/ (when recorded) and summary.json. The first step waits
until the recorder is matched with every publisher it records. The exit code is 0 only when
the plant finished, every node stopped cleanly and, when recorded, the bag holds every message
of /joint_states, /valve_command, /reference (and /clock in lockstep) that its publisher says
it sent (summary.json: completeness; a short topic fails the run, naming both counts).
"""

NODE_PLANT = 'plant_node'
NODE_CONTROLLER = 'controller_node'
NODE_COMMAND = 'command_node'
NODE_RECORDER = 'recorder_node'
# the keys of ExperimentSpec; the others are mappings checked here
SCALARS = tuple(f.name for f in fields(ExperimentSpec))


class Experiment:
    """A validated experiment configuration (see :data:`CONFIG_HELP`)."""

    KEYS = SCALARS + ('signal', 'params', 'overrides', 'security', 'hosts')

    def __init__(self, data, path=None):
        self.path = Path(path) if path is not None else None
        if not isinstance(data, dict):
            raise ParameterError('experiment file needs an "experiment:" mapping')
        unknown = sorted(set(data) - set(self.KEYS))
        if unknown:
            raise ParameterError(f'unknown experiment key {unknown[0]!r}; known: '
                                 + ', '.join(self.KEYS))
        scalars = {k: v for k, v in data.items() if k in SCALARS and v is not None}
        spec = from_mapping(ExperimentSpec, scalars, prefix='experiment.')
        self.spec = spec
        self.name = spec.name or (self.path.stem if self.path else 'experiment')
        self.mode = spec.mode
        self.duration = spec.duration
        self.step = spec.step
        self.controller = spec.controller or None
        self.profile = spec.profile or None
        self.signal = dict(data.get('signal') or {})
        self.record = spec.record
        self.timeout = spec.timeout
        self.params = dict(data.get('params') or {})
        for key in self.params:
            if key not in ('plant', 'controller', 'command', 'recorder'):
                raise ParameterError(f'unknown parameter file role {key!r}; known: plant, '
                                     'controller, command, recorder')
        self.overrides = {k: dict(v or {}) for k, v in (data.get('overrides') or {}).items()}
        self.security = self._security(data.get('security'))
        self.hosts = parse_hosts(data.get('hosts'))

    @staticmethod
    def _security(data):
        """Validate the optional ``security:`` mapping (SROS2 keystore and enclaves)."""
        if not data:
            return None
        if not isinstance(data, dict) or set(data) - {'keystore', 'strategy', 'enclave_root'}:
            raise ParameterError("parameter 'experiment.security' must be a mapping with "
                                 'keystore, strategy (Enforce | Permissive), enclave_root')
        strategy = data.get('strategy', 'Enforce')
        if strategy not in ('Enforce', 'Permissive'):
            raise ParameterError(f"parameter 'experiment.security.strategy' = {strategy!r} "
                                 "is not allowed: one of 'Enforce', 'Permissive'")
        root = str(data.get('enclave_root', '/ehservo_ros'))
        if not root.startswith('/') or root.endswith('/'):
            raise ParameterError(f"parameter 'experiment.security.enclave_root' = {root!r} "
                                 'is not allowed: an absolute enclave path such as '
                                 "'/ehservo_ros'")
        keystore = data.get('keystore')
        if not keystore or not (Path(str(keystore)) / 'enclaves').is_dir():
            raise ParameterError(f"parameter 'experiment.security.keystore' = {keystore!r} "
                                 'is not allowed: a keystore folder with enclaves/ (ros2 '
                                 'security create_keystore)')
        return {'keystore': str(Path(str(keystore)).resolve()), 'strategy': strategy,
                'enclave_root': root}

    def security_for(self, node):
        """
        Return ``(ros_args, env)`` that run ``node`` in its SROS2 enclave (empty without).

        Raises ``ParameterError`` when the node's enclave is missing from the keystore.
        """
        if self.security is None:
            return [], {}
        sec = self.security
        enclave = f'{sec["enclave_root"]}/{node}'
        folder = Path(sec['keystore']) / 'enclaves' / enclave.lstrip('/')
        if not folder.is_dir():
            raise ParameterError(f'enclave {enclave!r} of {node} is missing from keystore '
                                 f'{sec["keystore"]!r}: ros2 security create_enclave '
                                 f'{sec["keystore"]} {enclave}')
        return ['--enclave', enclave], {'ROS_SECURITY_KEYSTORE': sec['keystore'],
                                        'ROS_SECURITY_ENABLE': 'true',
                                        'ROS_SECURITY_STRATEGY': sec['strategy']}

    def resolve(self, role):
        """Return the absolute path of a parameter file role, or None."""
        name = self.params.get(role)
        if not name:
            default = {'plant': 'config/plant.yaml', 'controller': 'config/controller.yaml',
                       'command': 'config/command.yaml'}.get(role)
            path = ROOT / default if default else None
            return path if path is not None and path.exists() else None
        for base in ([self.path.parent] if self.path else []) + [ROOT, Path.cwd()]:
            path = (base / name).resolve()
            if path.exists():
                return path
        raise ParameterError(f'parameter file {name!r} ({role}) not found')


def load_experiment(path):
    """Read and validate an experiment file; raise ``ParameterError`` with the reason."""
    path = Path(path)
    data = read_yaml(path, 'experiment file')
    if not isinstance(data, dict) or 'experiment' not in data:
        raise ParameterError(f'experiment file {str(path)!r} has no "experiment:" section')
    return Experiment(data['experiment'], path)


def _write_params(path, node, values):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump({node: {'ros__parameters': values}}, sort_keys=True))
    return path


def stats_path(out, node):
    """Return the file a loop node writes its final statistics to (``node.stats_file``)."""
    return Path(out) / 'stats' / f'{node}.json'


def plant_stepping(out):
    """
    Return whether the plant of a run in ``out`` has logged its first real-time step.

    Until then it waits for its peers and the recorder: traffic on the wire or a running
    process does not say the loop runs (discovery alone sends hundreds of packets a second).
    """
    from ehservo_ros.nodes.plant_node import FIRST_STEP_LOG
    log = Path(out) / 'logs' / 'plant_node.log'
    try:
        return FIRST_STEP_LOG in log.read_text(errors='replace')
    except OSError:
        return False


def wait_for_first_step(out, *, timeout, stop=None, poll=0.05):
    """
    Wait until :func:`plant_stepping` holds for ``out``; return whether it does.

    Gives up after ``timeout`` [s], or when the ``threading.Event`` ``stop`` is set.
    """
    deadline = time.monotonic() + timeout
    while not plant_stepping(out):
        if time.monotonic() > deadline or (stop is not None and stop.is_set()):
            return False
        time.sleep(poll)
    return True


def read_stats(out, node):
    """Return the final statistics ``node`` wrote in ``out``, or None when it wrote none."""
    try:
        return json.loads(stats_path(out, node).read_text())
    except (OSError, ValueError):
        return None


def recorded_publishers(exp, mode):
    """
    Return ``{topic: publishers}`` the recorder must be matched with before the first step.

    One publisher per data topic of the stack (``/clock`` in lockstep only); ``/diagnostics``
    (every node) and ``/setpoint`` (published from outside, if at all) are not waited for.
    """
    out = {'/joint_states': 1, '/valve_command': 1, '/reference': 1}
    if mode == 'lockstep':
        out['/clock'] = 1
    return out


# the topics whose publishers (plant, controller, command node) are transient local
TRANSIENT_LOCAL_TOPICS = ('/joint_states', '/valve_command', '/reference')
# who says how many messages of each checked topic it published (node.stats_file)
PUBLISHED_BY = {'/joint_states': NODE_PLANT, '/clock': NODE_PLANT,
                '/valve_command': NODE_CONTROLLER, '/reference': NODE_COMMAND,
                '/reference_replan': NODE_CONTROLLER}


def check_completeness(out, bag, mode):
    """
    Compare, per topic, what each publisher says it sent with what the bag holds.

    Returns ``(rows, problems)``: ``rows`` is ``{topic: {'published', 'recorded'}}`` for every
    topic of :data:`PUBLISHED_BY` checked (``/clock`` in lockstep only, the governor's
    ``/reference_replan`` in real time only); ``problems`` names
    each missing or short topic with both counts, or a publisher that wrote no count.
    """
    from ehservo_ros.bag import BagReader
    try:
        with BagReader(bag) as reader:
            counts = reader.message_counts()
    except (OSError, ValueError) as exc:
        return {}, [f'bag unreadable: {exc}']
    rows, problems = {}, []
    for topic, node in PUBLISHED_BY.items():
        if topic == '/clock' and mode != 'lockstep' or \
                topic == '/reference_replan' and mode != 'realtime':
            continue
        stats = read_stats(out, node)
        published = (stats or {}).get('published', {}).get(topic)
        recorded = counts.get(topic, 0)
        rows[topic] = {'published': published, 'recorded': recorded}
        if published is None:
            problems.append(f'{topic}: {node} reported no count of its messages')
        elif recorded < published:
            problems.append(f'{topic}: {recorded} of {published} published messages '
                            'in the bag')
    return rows, problems


def clock_subscriptions(record):
    """
    Return how many subscriptions on ``/clock`` a lockstep run of :func:`node_plan` has.

    Every sim-time node has one of rclpy's time source (controller, command node, recorder)
    and the command node and the recorder one more of their own (the step that sets the
    references due; the recording). The plant's start gate waits for all of them: it
    waited for as many as there are state readers (2), and on a loaded machine the gate
    opened with the command node's own subscription not matched yet, the command node saw
    no /clock, published no reference after its first lookahead and the controller answered
    every later step with a null command ('stale reference'; test_two_hosts lockstep: 51
    references in a 300-step run, joint states not bit-identical).
    """
    time_sources = 3 if record else 2
    return time_sources + (2 if record else 1)


def recorder_available():
    """Whether the recorder node of the bag layer is installed."""
    return importlib.util.find_spec('ehservo_ros.nodes.recorder_node') is not None


def node_plan(exp, out, mode=None):
    """
    Return ``[(node, params_files)]`` in start order, writing the generated overrides.

    The recorder (when recorded and available) starts first, the plant last; in lockstep
    the plant waits until every subscriber of its state topic is matched.
    """
    mode = mode or exp.mode
    lockstep = mode == 'lockstep'
    params_dir = out / 'params'
    record = exp.record and recorder_available()
    plant_file = exp.resolve('plant')
    plan = []
    readers = 2 if record else 1
    if record:
        files = [str(f) for f in (exp.path, plant_file, exp.resolve('controller'),
                                  exp.resolve('command')) if f]
        values = {'use_sim_time': lockstep, 'output_dir': str(out), 'bag_name': 'bag',
                  'config_files': files, 'command_line': ' '.join(sys.argv),
                  'wait_publishers': [f'{t}={n}' for t, n in
                                      recorded_publishers(exp, mode).items()],
                  # the loop nodes' data publishers are transient local (keep-last 1000)
                  'transient_local_topics': list(TRANSIENT_LOCAL_TOPICS)}
        values.update(exp.overrides.get(NODE_RECORDER, {}))
        files = [f for f in [exp.resolve('recorder')] if f]
        plan.append((NODE_RECORDER, files + [_write_params(
            params_dir / f'{NODE_RECORDER}.yaml', NODE_RECORDER, values)]))
    values = {'use_sim_time': lockstep, 'node.mode': mode,
              'node.plant_file': str(plant_file) if plant_file else '',
              'node.stats_file': str(stats_path(out, NODE_CONTROLLER))}
    if exp.controller:
        values['kind'] = exp.controller
    values.update(exp.overrides.get(NODE_CONTROLLER, {}))
    files = [f for f in [exp.resolve('controller')] if f]
    plan.append((NODE_CONTROLLER, files + [_write_params(
        params_dir / f'{NODE_CONTROLLER}.yaml', NODE_CONTROLLER, values)]))
    values = {'use_sim_time': lockstep, 'node.mode': mode, 'node.step': exp.step,
              'node.wait_subscribers': readers,
              'node.stats_file': str(stats_path(out, NODE_COMMAND))}
    if exp.profile:
        values['profile'] = exp.profile
        values.update({f'{exp.profile}.{k}': v for k, v in exp.signal.items()})
    values.update(exp.overrides.get(NODE_COMMAND, {}))
    files = [f for f in [exp.resolve('command')] if f]
    plan.append((NODE_COMMAND, files + [_write_params(
        params_dir / f'{NODE_COMMAND}.yaml', NODE_COMMAND, values)]))
    values = {'node.mode': mode, 'node.stop_time': exp.duration, 'node.exit_when_done': True,
              'integrator.step': exp.step,
              'node.stats_file': str(stats_path(out, NODE_PLANT)),
              'node.lockstep.wait_subscribers': readers,
              'node.lockstep.wait_command_subscribers': readers,
              'node.lockstep.wait_clock_subscribers': clock_subscriptions(record),
              'node.lockstep.start_timeout': 60.0,
              'node.wait_recorder': record}
    if not lockstep:
        values['node.realtime_wait_subscribers'] = readers
    values.update(exp.overrides.get(NODE_PLANT, {}))
    files = [plant_file] if plant_file else []
    plan.append((NODE_PLANT, files + [_write_params(
        params_dir / f'{NODE_PLANT}.yaml', NODE_PLANT, values)]))
    return plan


def run_experiment(exp, out, *, mode=None, log=print):
    """
    Run one experiment; return ``(exit_code, summary)``.

    Starts every node, waits for the plant to finish (or a node to fail, or the timeout),
    then stops every process with SIGINT, SIGTERM and SIGKILL in turn.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    mode = mode or exp.mode
    plan = node_plan(exp, out, mode)
    # every enclave is checked before any node starts
    security = {node: exp.security_for(node) for node, _ in plan}
    if exp.hosts is not None:
        exp.hosts.check([node for node, _ in plan])
    timeout = exp.timeout or 60.0 + 20.0 * exp.duration
    procs = []
    failure = None
    t_start = time.monotonic()
    t_plant_done = None
    interrupted = False
    previous = signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        for node, files in plan:
            ros_args, env = security[node]
            netns = None
            if exp.hosts is not None:
                # the node's host: its namespace (or here) and its DDS discovery
                netns, host_env = exp.hosts.for_node(node)
                env = {**env, **host_env}
            procs.append(NodeProcess(node, files, ros_args, log_dir=out / 'logs', env=env,
                                     netns=netns))
        log(f'ehservo run: {exp.name} ({mode}, {exp.duration:g} s) -> {out}')
        plant = procs[-1]
        while True:
            code = plant.wait(0.1)
            if code is not None:
                t_plant_done = time.monotonic()
                if code != 0:
                    failure = f'plant_node exited with code {code}'
                break
            dead = [p for p in procs[:-1] if p.poll() is not None]
            if dead:
                failure = f'{dead[0].node} exited early with code {dead[0].poll()}'
                break
            if time.monotonic() - t_start > timeout:
                failure = f'timeout after {timeout:g} s'
                break
        if failure is None:
            # let the other nodes take the last messages, then stop them
            time.sleep(0.5)
    except KeyboardInterrupt:
        interrupted = True
        failure = 'interrupted'
    finally:
        # the recorder last: it takes what the others publish until they have stopped
        codes = stop_all([p for p in procs if p.node != NODE_RECORDER])
        time.sleep(0.3 if len(procs) > len(codes) else 0.0)
        codes.update(stop_all([p for p in procs if p.node == NODE_RECORDER]))
        signal.signal(signal.SIGTERM, previous)
    wall = (t_plant_done or time.monotonic()) - t_start
    bad = {n: c for n, c in codes.items() if c not in (0, None)}
    if failure is None and bad:
        failure = 'node(s) did not stop cleanly: ' + ', '.join(
            f'{n}={c}' for n, c in bad.items())
    steps = int(round(exp.duration / exp.step))
    stats = read_stats(out, NODE_PLANT)
    recorded = bool(exp.record and recorder_available())
    completeness = None
    if recorded and failure is None:
        completeness, problems = check_completeness(out, out / 'bag', mode)
        if problems:
            failure = 'incomplete bag: ' + '; '.join(problems)
    summary = {
        'experiment': exp.name,
        'config': str(exp.path) if exp.path else None,
        'mode': mode,
        'controller': exp.controller,
        'profile': exp.profile,
        'signal': exp.signal,
        'duration_s': exp.duration,
        'step_s': exp.step,
        'steps': steps,
        'wall_time_s': wall,
        'steps_per_s_incl_startup': steps / wall if wall > 0 else None,
        'steps_per_s': stats.get('steps_per_s') if stats else None,
        'plant_stats': stats,
        'exit_codes': codes,
        'pids': {p.node: p.pid for p in procs},
        'recorded': recorded,
        'bag': str(out / 'bag') if recorded else None,
        'completeness': completeness,
        'messages_expected': {'/joint_states': steps + 1, '/valve_command': steps + 1}
        if mode == 'lockstep' else None,
        'hosts': exp.hosts.summary() if exp.hosts is not None else None,
        'ok': failure is None,
        'failure': failure,
        'command_line': sys.argv,
    }
    (out / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    if failure:
        log(f'ehservo run: FAILED: {failure} (logs in {out / "logs"})')
        for p in procs:
            if p.poll() not in (0, None):
                tail = p.output().strip().splitlines()[-5:]
                for line in tail:
                    log(f'  {p.node}: {line}')
    else:
        log(f'ehservo run: done in {wall:.2f} s wall, summary {out / "summary.json"}')
    if interrupted:
        return 130, summary
    return (0 if failure is None else 1), summary


def _default_out(exp):
    stamp = time.strftime('%Y%m%d-%H%M%S')
    runs = Path.cwd() / 'runs'
    out = runs / f'{stamp}-{exp.name}'
    return out


def link_latest(out):
    """Point ``out.parent / 'latest'`` at ``out`` (a relative symlink); never fail a run."""
    latest = out.parent / 'latest'
    try:
        if latest.is_symlink() or latest.exists():
            latest.unlink()
        os.symlink(out.name, latest)
    except OSError:
        pass


def _main(args):
    try:
        exp = load_experiment(args.config)
        out = Path(args.out) if args.out else _default_out(exp)
        code, _ = run_experiment(exp, out, mode=args.mode)
    except ParameterError as exc:
        print(f'ehservo run: {exc}', file=sys.stderr)
        return 2
    if not args.out:
        link_latest(out)
    return code


def add_parser(subparsers):
    """Register ``ehservo run``."""
    parser = subparsers.add_parser(
        'run', help='run one experiment through the ROS stack (nodes as processes)',
        description='Start plant, controller, command (and recorder) nodes as separate '
                    'processes, run the experiment CONFIG describes, stop every process.',
        epilog=CONFIG_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('config', help='experiment file (config/experiments/*.yaml)')
    parser.add_argument('--out', help='output folder (default runs/<timestamp>-<name>)')
    parser.add_argument('--mode', choices=MODES, help='override the mode of the experiment')
    parser.set_defaults(func=_main)
    return parser
