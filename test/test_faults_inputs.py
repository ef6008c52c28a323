"""Bad input on every topic of the stack: rejected by the rules, counted, the node lives on."""

import math
from pathlib import Path
import time

from ehservo_ros.core.reference import Reference
from ehservo_ros.nodes.common import data_qos, stamp_from_ns
from ehservo_ros.nodes.procs import NodeProcess
from ehservo_ros.nodes.refmsg import encode_batch, encode_reference
import pytest
from rosgraph_msgs.msg import Clock as ClockMsg
from rosutil import Children, held, Peer
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
pytestmark = pytest.mark.timeout(120)
MS = 1_000_000
NAN, INF = float('nan'), float('inf')


@pytest.fixture
def peer():
    """Yield the test process: it publishes bad messages, records what the nodes say."""
    p = Peer('test_bad_input', diagnostics=True)
    p.commands = p.record(Float64, '/valve_command')
    p.states = p.record(JointState, '/joint_states')
    yield from held(p)


@pytest.fixture
def children(tmp_path):
    """Start node processes: ``children.start(node, yaml, *params)``; each is stopped after."""
    def start(node, yaml, *params):
        return NodeProcess(node, [CONFIG / yaml], list(params), log_dir=tmp_path)
    yield from held(Children(NodeProcess.stop, start))


def joint_state(stamp_ns, names=('axis',), position=(0.0,), velocity=(0.0,), effort=(0.0,)):
    msg = JointState(name=list(names), position=list(position), velocity=list(velocity),
                     effort=list(effort))
    msg.header.stamp = stamp_from_ns(stamp_ns)
    return msg


def reference(stamp_ns, r=0.0, joint='axis'):
    return encode_reference(stamp_ns, Reference(r, 0.0, 0.0, 0.0), joint=joint)


def counts_equal(diag, expected):
    return all(diag.get(f'input_{k}') == str(v) for k, v in expected.items())


def controller_inputs(peer):
    """Return publishers of joint states and references, once the controller is up."""
    states = peer.node.create_publisher(JointState, '/joint_states', data_qos())
    refs = peer.node.create_publisher(JointTrajectory, '/reference',
                                      data_qos(transient_local=True))
    peer.wait_for(lambda: states.get_subscription_count() and refs.get_subscription_count()
                  and peer.node.count_publishers('/valve_command'), 60, 'the controller')
    return states, refs


def test_controller_rejects_bad_joint_states_and_references(peer, children, tmp_path):
    ctrl = children.start('controller_node', 'controller.yaml',
                          '-p', 'kind:=pid', '-p', 'node.diagnostics_period:=0.2')
    states, refs = controller_inputs(peer)
    peer.spin(0.5)

    def send(pub, msg):
        pub.publish(msg)
        peer.spin(0.05)

    send(refs, reference(1 * MS))
    send(states, joint_state(1 * MS))
    peer.wait_for(lambda: len(peer.commands) == 1, 10, 'the first command')
    send(refs, reference(2 * MS))
    # bad joint states (the reference of 2 ms waits for a good one)
    send(states, joint_state(2 * MS, names=('wheel',)))
    send(states, joint_state(2 * MS, position=(0.0, 0.0)))
    send(states, joint_state(2 * MS, position=(NAN,)))
    send(states, joint_state(2 * MS, velocity=(INF,)))
    send(states, joint_state(2 * MS, velocity=(1e9,)))
    send(states, joint_state(1 * MS))                                # older than the last
    peer.spin(0.3)
    assert len(peer.commands) == 1
    send(states, joint_state(2 * MS, position=(0.001,)))
    peer.wait_for(lambda: len(peer.commands) == 2, 10, 'the second command')
    # bad references, each with a fresh stamp so that its content is judged
    send(refs, reference(3 * MS, r=NAN))
    send(refs, reference(4 * MS, joint='other'))
    long = reference(5 * MS)
    long.points[0] = JointTrajectoryPoint(positions=[0.0, 1.0], velocities=[0.0],
                                          accelerations=[0.0])
    send(refs, long)
    send(refs, reference(6 * MS, r=1e12))
    send(refs, reference(2 * MS))                                    # older than the last
    send(refs, reference(7 * MS, r=0.01))
    send(states, joint_state(7 * MS))
    peer.wait_for(lambda: len(peer.commands) == 3, 10, 'the third command')
    expected = {'ok': 6, 'wrong_joint': 2, 'bad_length': 2, 'non_finite': 3, 'absurd': 2,
                'out_of_order': 2}
    peer.wait_for(lambda: counts_equal(peer.last_diag('controller_node'), expected), 10,
                  f'the counts {expected} (have {peer.last_diag("controller_node")})')
    assert all(math.isfinite(c.data) for c in peer.commands)
    assert peer.commands[-1].data != 0.0          # 0.01 rad of error: the PID acts
    assert ctrl.poll() is None
    # logged, but throttled: fewer lines than rejections
    lines = [ln for ln in ctrl.output().splitlines() if 'rejected (' in ln]
    assert 1 <= len(lines) < 11, lines
    assert 'Traceback' not in ctrl.output()


def test_command_node_rejects_bad_setpoints_and_a_clock_running_back(
        peer, children, tmp_path):
    cmd = children.start('command_node', 'command.yaml',
                         '-p', 'profile:=setpoint', '-p', 'node.diagnostics_period:=0.2')
    setpoint = peer.node.create_publisher(Float64, '/setpoint', data_qos())
    clock = peer.node.create_publisher(ClockMsg, '/clock', data_qos())
    peer.wait_for(lambda: setpoint.get_subscription_count() and clock.get_subscription_count()
                  and peer.diagnostics.get('ehservo/command_node'), 60, 'the command node')
    for value in (NAN, INF, -INF, 1e6, -2e3, 0.5):
        setpoint.publish(Float64(data=value))
        peer.spin(0.05)
    clock.publish(ClockMsg(clock=stamp_from_ns(5 * MS)))
    peer.spin(0.05)
    clock.publish(ClockMsg(clock=stamp_from_ns(2 * MS)))
    expected = {'ok': 1, 'non_finite': 3, 'absurd': 2, 'out_of_order': 1}
    peer.wait_for(lambda: counts_equal(peer.last_diag('command_node'), expected), 10,
                  f'the counts {expected} (have {peer.last_diag("command_node")})')
    assert 'setpoint 0.5 rad' in cmd.output()
    assert cmd.poll() is None and 'Traceback' not in cmd.output()


def test_lockstep_plant_survives_bad_commands_with_a_finite_state(peer, children, tmp_path):
    plant = children.start('plant_node', 'plant.yaml',
                           '-p', 'node.diagnostics_period:=0.2', '-p', 'node.stop_time:=0.2')
    cmd = peer.node.create_publisher(Float64, '/valve_command', data_qos())
    bad = [NAN, INF, -INF, 1e9, 12.0, -50.0]
    answered = [0]

    def answer(msg):
        # the test is the controller: one command per state, the bad ones first
        i = answered[0]
        answered[0] += 1
        cmd.publish(Float64(data=bad[i] if i < len(bad) else 1.0))

    peer.node.create_subscription(JointState, '/joint_states', answer, data_qos())
    peer.wait_for(lambda: len(peer.states) >= 201, 60, 'the 0.2 s run')
    expected = {'non_finite': 3, 'absurd': 1, 'clamped': 2, 'ok': 201 - 6}
    peer.wait_for(lambda: counts_equal(peer.last_diag('plant_node'), expected), 10,
                  f'the counts {expected} (have {peer.last_diag("plant_node")})')
    assert all(math.isfinite(v) for m in peer.states
               for v in (m.position[0], m.velocity[0], m.effort[0]))
    assert peer.last_diag('plant_node')['fault'] == 'none'
    assert peer.states[-1].velocity[0] > 0.5        # 1 V after the bad ones: it moves
    assert plant.poll() is None


def test_realtime_controller_commands_null_on_stale_inputs_and_recovers(
        peer, children, tmp_path):
    ctrl = children.start('controller_node', 'controller.yaml',
                          '-p', 'kind:=pid', '-p', 'node.mode:=realtime', '-p',
                          'node.trigger:=timer', '-p', 'node.stale_timeout:=0.05', '-p',
                          'node.diagnostics_period:=0.1')
    states, refs = controller_inputs(peer)
    clock = peer.node.get_clock()

    def feed(seconds, state=True, ref=True):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            now = clock.now().nanoseconds
            if state:
                states.publish(joint_state(now))
            if ref:
                refs.publish(reference(now, r=0.01))
            peer.spin(0.002)

    def stale():
        return peer.last_diag('controller_node').get('stale')

    feed(1.0)
    assert stale() == 'none' and peer.commands and peer.commands[-1].data > 1.0
    # the reference stops (its publisher dies): null commands, reported
    feed(0.6, ref=False)
    assert stale() == 'reference', peer.last_diag('controller_node')
    assert all(c.data == 0.0 for c in peer.commands[-20:])
    n = len(peer.commands)
    feed(0.6)
    assert stale() == 'none' and peer.commands[-1].data > 1.0
    assert len(peer.commands) > n
    # now the joint states stop
    feed(0.6, state=False)
    assert stale() == 'joint_state' and all(c.data == 0.0 for c in peer.commands[-20:])
    assert int(peer.last_diag('controller_node')['stale_inputs']) > 0
    assert ctrl.poll() is None


def test_realtime_controller_takes_batches_and_refuses_a_bad_one_whole(peer, children, tmp_path):
    # a batch of 31 points every 10 periods (the command node's default); a bad sample
    # anywhere in it refuses the whole batch: the reference then goes stale (null commands),
    # and good batches bring it back
    children.start('controller_node', 'controller.yaml',
                   '-p', 'kind:=pid', '-p', 'node.mode:=realtime', '-p',
                   'node.trigger:=timer', '-p', 'node.stale_timeout:=0.05', '-p',
                   'node.diagnostics_period:=0.1')
    states, refs = controller_inputs(peer)
    clock = peer.node.get_clock()

    def batch(now, bad=None):
        r, rd, rdd = [0.01] * 31, [0.0] * 31, [0.0] * 31
        if bad == 'nan':
            rd[17] = NAN
        elif bad == 'absurd':
            r[23] = 1e12
        # spaced 1 s apart, a batch would hold the reference for half a minute
        return encode_batch(now, r, rd, rdd, step_ns=1000 * MS if bad == 'spacing' else MS)

    def feed(seconds, bad=None, until=None):
        # at least `seconds`; then on until `until()` holds, for at most 5 s more: on a
        # loaded machine this process's view of the diagnostics lags its own backlog
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline or (
                until is not None and not until() and time.monotonic() < deadline + 5.0):
            now = clock.now().nanoseconds
            states.publish(joint_state(now))
            # a batch spans 30 ms: sent with every state, as the loop here can take far
            # longer than its 2 ms spin on a loaded machine (every 5 loops went stale in a
            # full run, every 10 alone)
            refs.publish(batch(now, bad))
            peer.spin(0.002)

    def diag():
        return peer.last_diag('controller_node')

    def tracking():
        return diag().get('stale') == 'none' and peer.commands[-1].data > 1.0

    feed(1.0, until=tracking)
    assert tracking(), diag()
    assert int(diag()['reference_batch']) > 0
    for bad, reason in (('nan', 'bad_batch'), ('absurd', 'absurd'), ('spacing', 'bad_batch')):
        feed(0.6, bad, until=lambda: diag().get('stale') == 'reference' and
             int(diag().get(f'input_{reason}', 0)) > 0)
        assert diag().get('stale') == 'reference', (bad, diag())
        assert int(diag().get(f'input_{reason}', 0)) > 0, (bad, diag())
        assert all(c.data == 0.0 for c in peer.commands[-20:])
        feed(0.6, until=tracking)
        assert tracking(), (bad, diag())
    assert int(diag()['reference_invalid']) > 0


@pytest.mark.parametrize('bandwidth, c1', [(None, '10000'), ('0.0', None)])
def test_realtime_controller_slows_the_smc_feedback(peer, children, tmp_path, bandwidth, c1):
    # real time slows the composite+ SMC to node.realtime_bandwidth (100 rad/s, half its
    # configured surface): said in the log and on /diagnostics; 0 keeps the gains
    extra = () if bandwidth is None else ('-p', f'node.realtime_bandwidth:={bandwidth}')
    ctrl = children.start('controller_node', 'controller.yaml', '-p', 'node.mode:=realtime',
                          '-p', 'node.trigger:=timer', '-p', 'node.diagnostics_period:=0.1',
                          *extra)
    states, refs = controller_inputs(peer)
    clock = peer.node.get_clock()
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        now = clock.now().nanoseconds
        states.publish(joint_state(now))
        refs.publish(reference(now, r=0.001))
        peer.spin(0.002)
    diag = peer.last_diag('controller_node')
    assert diag.get('controller') == 'smc_plus' and peer.commands, diag
    assert float(diag['bandwidth_factor']) == (0.5 if bandwidth is None else 1.0), diag
    ctrl.stop()
    log = ctrl.output()
    if c1 is None:
        assert 'realtime_bandwidth' not in log, log
    else:
        assert f'c1 {c1}, c2 200, k1 150' in log, log


@pytest.mark.parametrize('offset_s', [0.0, 5.0])
def test_realtime_controller_samples_the_reference_by_stamp_unless_the_clocks_disagree(
        peer, children, tmp_path, offset_s):
    # references stamped on the states' clock are sampled at the states' instants; stamped
    # 5 s off (another computer's clock) they are sampled by arrival, counted and warned
    ctrl = children.start('controller_node', 'controller.yaml', '-p', 'kind:=pid', '-p',
                          'node.mode:=realtime', '-p', 'node.trigger:=timer', '-p',
                          'node.diagnostics_period:=0.1')
    states, refs = controller_inputs(peer)
    clock = peer.node.get_clock()
    deadline = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        now = clock.now().nanoseconds
        states.publish(joint_state(now))
        # a batch spans 30 ms: sent with every state, so that a slow loop here cannot let
        # it go stale (as in the batch test above)
        refs.publish(encode_batch(now + int(offset_s * 1e9), [0.01] * 31, [0.0] * 31,
                                  [0.0] * 31, step_ns=MS))
        peer.spin(0.002)
    diag = peer.last_diag('controller_node')
    assert diag.get('stale') == 'none' and peer.commands[-1].data > 1.0, diag
    mismatches = int(diag['reference_clock_mismatches'])
    ctrl.stop()
    if offset_s == 0.0:
        assert mismatches == 0, diag
    else:
        assert mismatches > 100, diag
        assert 'two clocks?' in ctrl.output()
