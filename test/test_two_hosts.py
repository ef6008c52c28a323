"""
The stack split over two hosts, DDS over a veth between two network namespaces.

Plant and recorder run in one namespace, controller and command node in the other
(``ehservo_ros/netns.py``).

Everything is read from the recorder's bag on the plant's side and from the node logs (the
test process is on neither host). Skipped only where the machine refuses network namespaces.
"""

import math
import os
import signal
import time

from ehservo_ros.cli.run import wait_for_first_step
from ehservo_ros.netns import netns_unavailable, run_split, TwoHosts, wait_for_traffic
import numpy as np
import pytest

REASON = netns_unavailable()
pytestmark = [pytest.mark.skipif(REASON is not None, reason=f'two hosts: {REASON}'),
              pytest.mark.timeout(300)]

AMPLITUDE = 0.03          # rad: the error stays inside the 5 deg window wherever it stops
SINE = {'amplitude': AMPLITUDE, 'frequency': 3.0}
CMD_TIMEOUT_STEPS = 20    # safety.cmd_timeout_steps (config/plant.yaml)
# after a partition the backlog of every topic comes at once: the writers' histories and the
# recorder's reader must hold it (keep-last replaces what a slow reader has not taken yet:
# with the default 1000, 66-88 commands the plant took were missing from the bag), 10 s
PERIODS = {n: {'node.diagnostics_period': 0.1, 'node.qos_depth': 10000}
           for n in ('plant_node', 'controller_node', 'command_node')}
PERIODS['recorder_node'] = {'qos_depth': 10000}
# real time as config/experiments/setpoint_realtime.yaml runs it: SCHED_FIFO where permitted
PRIORITY = {'plant_node': 50, 'controller_node': 50, 'command_node': 40}


def experiment(name, mode, duration, **extra):
    """Return the ``experiment:`` mapping of a recorded smc_plus sine run."""
    data = {'name': name, 'mode': mode, 'duration': duration, 'step': 0.001,
            'controller': 'smc_plus', 'profile': 'sine', 'record': True, 'timeout': 120,
            'signal': SINE, 'overrides': {k: dict(v) for k, v in PERIODS.items()}}
    if mode == 'realtime':
        for node, priority in PRIORITY.items():
            data['overrides'][node]['node.sched_priority'] = priority
    data.update(extra)
    return data


def bag_of(summary):
    """Return the run's bag, read."""
    from ehservo_ros.analysis.bagdata import read_bag
    return read_bag(summary['bag'])


def diags(bag, node):
    """Return the ``(stamp, message, values)`` rows of ``ehservo/<node>`` in the bag."""
    return [(t, msg, v) for t, name, msg, v in bag.diagnostics if name == f'ehservo/{node}']


def log(out, node):
    """Return the log text of ``node`` in the run folder ``out``."""
    return (out / 'logs' / f'{node}.log').read_text(errors='replace')


def tracks(angle):
    """Whether the angles swing through most of the sine's amplitude both ways."""
    return angle.max() > 0.8 * AMPLITUDE and angle.min() < -0.8 * AMPLITUDE


# -- lockstep: the same numbers over the link --------------------------------------------------
def test_lockstep_across_hosts_records_bit_identical_joint_states(tmp_path):
    sine = {'amplitude': math.radians(1.0), 'frequency': 13.0}
    data = experiment('lockstep', 'lockstep', 0.3, signal=sine)
    code, here = run_split(data, tmp_path / 'here')
    assert code == 0, here['failure']
    with TwoHosts() as net:
        code, split = run_split(data, tmp_path / 'split', net)
        crossed = net.counters()
    assert code == 0, split['failure']
    assert split['hosts']['a']['netns'] == net.netns[0]
    # the states went over the veth (host a sent them), not through shared memory
    assert crossed[net.netns[0]]['tx_packets'] > 300, crossed
    steps = 300
    a, b = bag_of(here).series['joint_states'], bag_of(split).series['joint_states']
    assert len(a) == len(b) == steps + 1
    assert np.array_equal(a.t_ns, b.t_ns)
    for key in ('position', 'velocity', 'effort'):
        assert np.array_equal(a.fields[key], b.fields[key]), key
    ua, ub = bag_of(here).series['valve_command'], bag_of(split).series['valve_command']
    assert np.array_equal(ua.fields['data'], ub.fields['data'])


# -- real time: link faults ----------------------------------------------------------------------
class Fault:
    """
    What the fault thread did, in wall-clock time (``time.time()``, the bag's log time).

    ``start`` is taken before the fault is made and ``down`` once it certainly holds,
    ``end`` before it is undone and ``up`` once it certainly is: the fault began in
    [start, down] and ended in [end, up]. Bringing the veth down or up runs ``ip`` several
    times and waits for the carrier, which took 0.5-0.9 s under load: the link was then still
    up for half a second after ``start`` (commands logged after it, no command gap covering
    the fault).
    """

    def __init__(self):
        self.start = self.down = self.end = self.up = None


def realtime_run(tmp_path, name, inject, duration=8.0):
    """Run 8 s of real time split over two hosts; ``inject(net, fault)`` once the loop runs."""
    fault = Fault()
    out = tmp_path / name

    def during(net):
        # the plant's first step first: traffic alone is not the loop (in a fresh clone's
        # run the traffic wait, 300 packets a second for a second, returned and the fault
        # came 4.3 s before the first joint state, 2026-12-23)
        if not wait_for_first_step(out, timeout=60.0):
            raise TimeoutError('the plant did not step within 60 s')
        wait_for_traffic(net)
        time.sleep(1.5)
        inject(net, fault)

    with TwoHosts() as net:
        code, summary = run_split(experiment(name, 'realtime', duration), out, net,
                                  during=during)
    return code, summary, fault


def tracked_before(bag, stats, fault):
    """
    Return the peak speed before the fault; fail a run whose loop was not tracking then.

    A loop that went unstable on late commands before the fault is issue 14's subject
    (stalls of the machine: 40-60 ms without a command at SCHED_FIFO on a virtual machine
    whose host took 2-15 % of its CPU, 2026-12-20). Such a run cannot show what the fault
    does. It was reported as an expected failure while issue 14 was open; with issue 14
    resolved (2026-12-24) it fails, with the numbers, as a regression of that issue.
    """
    js = bag.series['joint_states']
    early = [(round(r[0] - fault.start, 3), r[1])
             for r in diags(bag, 'plant_node') + diags(bag, 'controller_node')
             if r[0] < fault.start and r[2].get('fault', 'none') != 'none']
    misses = f"missed_deadlines={stats['missed_deadlines']} of {stats['steps']}"
    if early:
        pytest.fail(f'issue 14 regression: tripped before the fault (late commands): '
                    f'{early[:1]}; {misses}')
    before = (js.log_t < fault.start) & (js.log_t > fault.start - 0.4)
    assert before.any(), 'no joint state logged in the 0.4 s before the fault'
    moving = np.abs(js.fields['velocity'][before]).max()
    if moving <= 0.3:                       # 3 Hz, 0.03 rad: 0.57 rad/s peak
        pytest.fail(f'issue 14 regression: not tracking before the fault (peak speed '
                    f'{moving:.2f} rad/s of 0.57 in the last 0.4 s); {misses}')
    return moving


def check_survived(code, summary, fault, *, min_gap):
    """
    Check what the partition and the stopped controller share (docs/interface.md).

    Returns the bag.
    """
    assert code == 0, summary['failure']
    assert fault.start is not None and fault.up is not None, 'the fault never ran'
    stats = summary['plant_stats']
    bag = bag_of(summary)
    js, cmd = bag.series['joint_states'], bag.series['valve_command']
    # the recorder on the plant's side lost nothing it received: every joint state, and at
    # least every command the plant took by its stop_time (the plant's final statistics;
    # the commands that come after it are recorded too)
    assert len(js) == stats['steps'], (len(js), stats['steps'])
    taken = sum(v for k, v in stats.items() if k.startswith('input_'))
    assert len(cmd) >= taken, (taken, len(cmd))
    # the fault happened while the plant stepped, with time before and after
    assert js.log_t[0] < fault.start - 1.0 and js.log_t[-1] > fault.up + 2.0, \
        (js.log_t[0], js.log_t[-1], fault.start, fault.up)
    moving = tracked_before(bag, stats, fault)
    # the bag says when the link was gone: no command logged during the fault (a gap that
    # covers it; a reader that lost a packet in the burst after it can show a later gap of
    # its own, while the plant took those commands: the plant's diagnostics below say it)
    covering = [k for k in range(len(cmd) - 1)
                if cmd.log_t[k] <= fault.down + 0.05 and cmd.log_t[k + 1] >= fault.end - 0.05]
    assert covering, (fault.start, fault.down, fault.end, fault.up)
    i = covering[0]
    assert cmd.log_t[i + 1] - cmd.log_t[i] >= min_gap, (cmd.log_t[i], cmd.log_t[i + 1])
    last_cmd = cmd.log_t[i]
    # the valve went to null within cmd_timeout_steps of the last command: the plant's
    # watchdog says so, and the shaft stops (a null valve locks the motor)
    plant = diags(bag, 'plant_node')
    expired = [r for r in plant if r[2].get('watchdog_expired') == 'True'
               and fault.start <= r[0] <= fault.end + 0.05]
    assert expired, [r[1] for r in plant]
    assert all('command watchdog' in r[1] for r in expired)
    # Outside the fault it may fire too: on a quiet machine it did not (7 of 7 runs of this
    # file on 2026-12-17), but on a virtual machine whose host takes CPU from it (steal 2-9 %
    # on 2026-12-20) the loop went 20 periods without a command 6 times in the 4 s before a
    # partition, at SCHED_FIFO. Those are late commands (issue 14), and each expiration is
    # checked against the plant's own count just below.
    assert int(plant[-1][2]['watchdog_expirations']) >= 1
    for _, _, values in plant:
        since = int(values['steps_since_command'])
        assert (values['watchdog_expired'] == 'True') == (since >= CMD_TIMEOUT_STEPS) or \
            since == 0, values
    if fault.end - last_cmd > 0.8:
        # a null valve locks the motor: at rest 0.6 s after the last command (the oil's
        # compliance lets it swing out first, as in test_faults_lockstep.py)
        still = (js.t >= last_cmd + 0.6) & (js.t <= fault.end)
        assert still.any()
        assert np.abs(js.fields['velocity'][still]).max() < 0.05 * moving
    # no trip, no garbage, nobody crashed
    trips = [(round(r[0] - fault.end, 3), r[1]) for r in plant + diags(bag, 'controller_node')
             if r[2].get('fault', 'none') != 'none']
    assert not trips, ('tripped after the fault, in the recovery (the backlog answered with the '
                       'last command: issue 14): seconds after the fault, status: '
                       f"{trips[:2]}; missed_deadlines={stats['missed_deadlines']}")
    assert all(math.isfinite(v) for v in js.fields['position'])
    assert stats['fault'] == 'none' and int(stats['input_non_finite']) == 0
    ctl = diags(bag, 'controller_node')
    assert ctl and all(r[2]['fault'] == 'none' for r in ctl)
    assert all(c == 0 for c in summary['exit_codes'].values()), summary['exit_codes']
    for node in ('plant_node', 'controller_node', 'command_node', 'recorder_node'):
        assert 'Traceback' not in log(summary_out(summary), node), node
    # both track again once it is over
    tail = js.t > js.t[-1] - 1.0
    assert tracks(js.fields['position'][tail])
    assert plant[-1][2]['watchdog_expired'] == 'False'
    return bag


def check_backlog_nulled(bag, fault):
    """
    Check that the states that waited during the fault are answered with null commands.

    They arrive at the controller in a burst once the link is back (reliable, keep-last
    1000), older than the plant's give-up time (``core.timing.state_answer``: the watchdog
    after the last horizon), and the answers reach the plant's side in a burst too: the 0.3
    s from the first command logged after the fault (after a partition the link's return is
    rediscovered first: 0 commands were logged in the 0.3 s after the link came back in one
    run).
    """
    cmd = bag.series['valve_command']
    ctl = diags(bag, 'controller_node')[-1][2]
    later = cmd.log_t[cmd.log_t >= fault.end]
    start = later[0] if len(later) else fault.end
    after = cmd.fields['data'][(cmd.log_t >= start) & (cmd.log_t < start + 0.3)]
    numbers = (f"late_states={ctl['late_states']}, stale_inputs={ctl['stale_inputs']}, "
               f'{int((after != 0.0).sum())} of {len(after)} commands in the 0.3 s from '
               f'{start - fault.end:.3f} s after the fault not null')
    assert int(ctl['stale_inputs']) > 0, numbers
    assert (after == 0.0).sum() >= 10, numbers


def summary_out(summary):
    """Return the run folder of a summary."""
    from pathlib import Path
    return Path(summary['bag']).parent


def _partition(net, fault):
    fault.start = time.time()
    net.set_link(False)
    fault.down = time.time()
    time.sleep(1.0)
    fault.end = time.time()
    net.set_link(True)
    fault.up = time.time()


def _controller_pid():
    import psutil
    for child in psutil.Process().children(recursive=True):
        try:
            if 'ehservo_ros.nodes.controller_node' in ' '.join(child.cmdline()):
                return child.pid
        except psutil.Error:
            continue
    raise LookupError('controller_node is not running')


def _stop_controller(net, fault):
    pid = _controller_pid()
    fault.start = time.time()
    os.kill(pid, signal.SIGSTOP)
    fault.down = time.time()
    time.sleep(0.3)
    fault.end = time.time()
    os.kill(pid, signal.SIGCONT)
    fault.up = time.time()


# name: (what is done once the loop runs, the shortest command gap it must leave)
FAULTS = {'partition': (_partition, 0.95), 'sigstop': (_stop_controller, 0.28)}


# These were xfail (strict=False) while issue 15 was open: on this 2-core machine, idle,
# they failed in 4 of 4 runs of the pair on the morning of 2026-12-17 (a following_error
# trip in the recovery after the partition, a SIGSTOP's backlog answered with commands
# that are not null), and 75-85 % of the single tests passed later that day. With the
# real-time controller's slower feedback and its reference taken at the state's stamp
# (docs/realtime.md) the file passed 7 of 7 times (every test of it), so they are plain
# tests again. On 2026-12-20, on a virtual machine whose host took 2-15 % of its CPU, the
# partition run's loop tripped or stopped tracking before the fault in about half the
# runs: such a run was an expected failure that said so (tracked_before) while issue 14 was
# open. Since it is resolved (2026-12-24) such a run fails (tracked_before).


@pytest.fixture(scope='module', params=sorted(FAULTS))
def faulted(request, tmp_path_factory):
    """
    Run once per fault: a 1 s partition (link down), a 0.3 s SIGSTOP of the controller.

    Each in an 8 s real-time run; yields ``(code, summary, fault, min_gap)``.
    """
    inject, min_gap = FAULTS[request.param]
    return realtime_run(tmp_path_factory.mktemp('two_hosts'), request.param,
                        inject) + (min_gap,)


def test_fault_nulls_the_valve_and_both_sides_resume(faulted):
    code, summary, fault, min_gap = faulted
    check_survived(code, summary, fault, min_gap=min_gap)


def test_fault_backlog_is_answered_with_null(faulted):
    code, summary, fault, _ = faulted
    assert code == 0, summary['failure']
    bag = bag_of(summary)
    tracked_before(bag, summary['plant_stats'], fault)
    check_backlog_nulled(bag, fault)


def test_rate_limited_link_is_latency_not_instability(tmp_path):
    # about 250 bytes a packet, 3-5 Mbit/s each way at 1 kHz (measured on the veth):
    # 16 Mbit/s passes the average and queues the bursts (a state, its reference, the
    # acknowledgements and the recorder's traffic at each step); 8 Mbit/s tripped on
    # over-pressure in one of two runs (late commands: issue 14)
    results, shaping = {}, {}
    for name, rate in (('free', None), ('tbf', '16mbit')):
        with TwoHosts() as net:
            if rate:
                net.limit_rate(rate)
            code, summary = run_split(experiment(name, 'realtime', 4.0), tmp_path / name, net)
            shaping[name] = net.shaping()
        assert code == 0, summary['failure']
        results[name] = summary
    free, tbf = (results[n]['plant_stats'] for n in ('free', 'tbf'))
    report = {k: (free[k], tbf[k]) for k in ('latency_p50_us', 'latency_p99_us',
                                             'missed_deadlines', 'watchdog_expirations')}
    report['shaping'] = shaping['tbf']
    # the bucket carried the loop's traffic and made some of it wait: the queueing delay
    # that shows up in the tail of the plant's latency (one quiet run: p99 826 -> 1730 us;
    # benchmarks/two_hosts.py --rate 16mbit measures it against the free veth in each
    # round). Two runs' latencies are not compared here: on a busy machine a stall of the
    # free run alone gave it the larger p99 (155 ms against 20 ms)
    assert sum(q['packets'] for q in shaping['tbf'].values()) > tbf['steps'], report
    assert sum(q['overlimits'] for q in shaping['tbf'].values()) > 0, report
    # and the loop stays stable: no trip, tracking at the end, nothing lost
    assert tbf['fault'] == 'none', ('tripped on the shaped link (late commands, issue 14): '
                                    f"{tbf['fault']}; {report}")
    bag = bag_of(results['tbf'])
    js = bag.series['joint_states']
    assert len(js) == tbf['steps']
    assert tracks(js.fields['position'][js.t > js.t[-1] - 1.0]), report


# -- the harness and the hosts: section ----------------------------------------------------------
def _namespaces():
    import subprocess
    out = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True).stdout
    return {line.split()[0] for line in out.splitlines() if line.strip()}


def test_harness_removes_its_namespaces_after_an_error_and_stale_ones():
    import subprocess
    from ehservo_ros.netns import remove_stale
    with pytest.raises(RuntimeError):
        with TwoHosts() as net:
            names = set(net.netns)
            assert names <= _namespaces()
            assert net.link_state() == ('UP', 'UP')
            raise RuntimeError('boom')
    assert not names & _namespaces()
    # a namespace left by a dead run of this prefix goes at the next start
    dead = subprocess.Popen(['true'])
    dead.wait()
    stale = f'ehs{dead.pid}a1'
    subprocess.run(['ip', 'netns', 'add', stale], check=True)
    try:
        assert stale in remove_stale()
    finally:
        subprocess.run(['ip', 'netns', 'del', stale], capture_output=True)
    assert stale not in _namespaces()


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_harness_removes_its_namespaces_on_a_signal(sig):
    import subprocess
    import sys
    code = ('import time\nfrom ehservo_ros.netns import TwoHosts\n'
            'with TwoHosts() as net:\n    print(" ".join(net.netns), flush=True)\n'
            '    time.sleep(60)\n')
    proc = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, text=True,
                            env={**os.environ, 'PYTHONPATH': os.pathsep.join(sys.path)})
    try:
        names = set(proc.stdout.readline().split())
        assert len(names) == 2 and names <= _namespaces()
        proc.send_signal(sig)
        proc.wait(20)
    finally:
        proc.kill()
    assert not names & _namespaces()


def test_hosts_section_sets_static_peers_and_refuses_bad_placements():
    from ehservo_ros.cli.hosts import HostPlacement
    from ehservo_ros.core.paramspec import ParameterError
    hosts = HostPlacement({'rig': {'nodes': ['plant_node', 'recorder_node'],
                                   'address': '10.0.0.1', 'netns': 'ns_rig'},
                           'lab': {'nodes': ['controller_node', 'command_node'],
                                   'address': '10.0.0.2', 'env': {'X': 1}}})
    assert hosts.for_node('plant_node') == ('ns_rig', {
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': '10.0.0.2'})
    assert hosts.for_node('command_node') == (None, {
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': '10.0.0.1',
        'X': '1'})
    with pytest.raises(ParameterError, match='ns_rig.*no such network namespace'):
        hosts.check(['plant_node'])
    bad = [({'a': {'nodes': ['planet_node'], 'address': 'x'}}, 'not a node'),
           ({'a': {'nodes': ['plant_node'], 'address': 'x'},
             'b': {'nodes': ['plant_node'], 'address': 'y'}}, 'already on host'),
           ({'a': {'nodes': ['plant_node']}}, 'address'),
           ({'a': {'nodes': ['plant_node'], 'address': 'x', 'netns': 'a b'}}, 'netns'),
           ({'a': {'nodes': ['plant_node'], 'address': 'x'},
             'b': {'nodes': ['command_node'], 'address': 'x'}}, 'its own address'),
           ({'a': {'nodes': ['plant_node'], 'address': 'x', 'where': 1}}, 'keys')]
    for data, text in bad:
        with pytest.raises(ParameterError, match=text):
            HostPlacement(data)
    with pytest.raises(ParameterError, match='controller_node is on no host'):
        HostPlacement({'a': {'nodes': ['plant_node'], 'address': 'x'}}).check(
            ['plant_node', 'controller_node'])
