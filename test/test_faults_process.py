"""Processes and parameters: signals stop every node cleanly, bad parameters fail fast."""

from pathlib import Path
import signal
import time

from ehservo_ros.nodes.procs import NodeProcess
import pytest
from rcl_interfaces.srv import GetParameters, SetParameters
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rosutil import Peer
import yaml

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
pytestmark = pytest.mark.timeout(120)

NODES = {
    'plant_node': [CONFIG / 'plant.yaml'],
    'controller_node': [CONFIG / 'controller.yaml'],
    'command_node': [CONFIG / 'command.yaml'],
    'recorder_node': [CONFIG / 'recorder.yaml'],
}


@pytest.fixture
def children():
    """Collect node processes; every one is stopped after the test."""
    procs = []
    yield procs
    for proc in procs:
        proc.stop()


def wait_output(proc, text, timeout=60):
    deadline = time.monotonic() + timeout
    while text not in proc.output():
        assert proc.poll() is None, proc.output()
        assert time.monotonic() < deadline, proc.output()
        time.sleep(0.05)


@pytest.mark.parametrize('executor', ['single', 'events'])
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
@pytest.mark.parametrize('node', sorted(NODES))
def test_signal_stops_every_node_with_exit_0(node, sig, executor, children, tmp_path):
    if node == 'recorder_node':
        if executor == 'events':
            pytest.skip('recorder_node has no executor parameter')
        extra = ['-p', f'output_dir:={tmp_path / "bags"}']
    else:
        extra = ['-p', f'node.executor:={executor}']
    proc = NodeProcess(node, NODES[node], extra, log_dir=tmp_path)
    children.append(proc)
    # started: each node logs one line once it is up and spinning
    wait_output(proc, node.split('_')[0] if node != 'recorder_node' else 'recording')
    time.sleep(0.5)
    proc.proc.send_signal(sig)
    code = proc.wait(20)
    assert code == 0, proc.output()
    assert 'Traceback' not in proc.output()


def write_params(path, node, values):
    path.write_text(yaml.safe_dump({node: {'ros__parameters': values}}))
    return path


@pytest.mark.parametrize('node, values, name', [
    ('plant_node', {'safety.max_speed': -1.0}, 'safety.max_speed'),
    ('plant_node', {'safety.max_speed': 50.0, 'safety.divergence_speed': 30.0},
     'divergence_speed'),
    ('plant_node', {'node.lockstep.command_grace': -1.0}, 'node.lockstep.command_grace'),
    ('controller_node', {'pid.kp': -5.0}, 'pid.kp'),
    ('controller_node', {'node.lockstep_ref_timeout': 0.0}, 'node.lockstep_ref_timeout'),
    ('command_node', {'node.step': 0.0}, 'node.step'),
    ('recorder_node', {'chunk_size': 10}, 'chunk_size'),
])
def test_invalid_parameter_file_fails_fast_naming_it(node, values, name, tmp_path):
    bad = write_params(tmp_path / 'bad.yaml', node, values)
    proc = NodeProcess(node, [*NODES[node], bad], log_dir=tmp_path)
    try:
        code = proc.wait(60)
    finally:
        proc.stop()
    out = proc.output()
    assert code not in (0, None), out
    assert name in out and 'Traceback' not in out, out
    # the value and what is allowed are named too
    assert str(list(values.values())[-1]) in out or 'must be' in out, out


def test_invalid_runtime_safety_sets_are_refused_and_change_nothing(children, tmp_path):
    proc = NodeProcess('plant_node', NODES['plant_node'], log_dir=tmp_path)
    children.append(proc)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node('test_params', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)

    clients = {}

    def call(srv, name, request):
        if name not in clients:
            clients[name] = node.create_client(srv, f'/plant_node/{name}')
            assert clients[name].wait_for_service(timeout_sec=60)
        for _ in range(3):
            # a request sent while discovery is still matching the reply path can be lost:
            # ask again (get and set are idempotent)
            future = clients[name].call_async(request)
            executor.spin_until_future_complete(future, timeout_sec=5)
            if future.done():
                return future.result()
        raise AssertionError(f'no answer from /plant_node/{name}')

    def get(name):
        res = call(GetParameters, 'get_parameters', GetParameters.Request(names=[name]))
        return parameter_value_to_python(res.values[0])

    def set_(name, value):
        req = SetParameters.Request(parameters=[Parameter(name, value=value)
                                                .to_parameter_msg()])
        return call(SetParameters, 'set_parameters', req).results[0]

    try:
        before = get('safety.max_speed')
        for name, value in [('safety.max_speed', -3.0), ('safety.max_speed', 5e3),
                            ('safety.cmd_timeout_steps', 0),
                            ('node.lockstep.command_grace', 1.0)]:
            res = set_(name, value)
            assert not res.successful, (name, value)
            assert res.reason, name
        # 5e3 > divergence_speed 1e3: refused because the limits would contradict
        assert get('safety.max_speed') == before
        assert get('safety.cmd_timeout_steps') == 20
        assert get('node.lockstep.command_grace') == 5.0
        ok = set_('safety.max_speed', 15.0)
        assert ok.successful and get('safety.max_speed') == 15.0
        assert proc.poll() is None
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_sigterm_to_a_running_stack_stops_every_node_and_finishes_the_bag(tmp_path):
    from ehservo_ros.cli.run import Experiment, node_plan
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader
    exp = Experiment({'name': 'term', 'duration': 1000.0, 'controller': 'pid',
                      'profile': 'sine', 'record': True})
    # mid-run is when the recorder says it has joint states in the bag (its counts on
    # /diagnostics): the plant's start-up line, the bag file and a fixed sleep came before
    # the lockstep start gate opened on a loaded machine, and the stack was stopped with
    # nothing recorded (KeyError in channel_message_counts: a channel without messages)
    peer = Peer('test_sigterm', diagnostics=True)
    procs = [NodeProcess(node, files, log_dir=tmp_path / 'logs')
             for node, files in node_plan(exp, tmp_path)]

    def recorded():
        statuses = peer.diagnostics.get('recorder_node: bag')
        return int(statuses[-1][2].get('count /joint_states', 0)) if statuses else 0

    try:
        plant = procs[-1]
        deadline = time.monotonic() + 90
        while recorded() <= 100:
            assert time.monotonic() < deadline and plant.poll() is None, plant.output()
            peer.spin(0.1)
        seen = recorded()
        for p in procs:
            p.proc.send_signal(signal.SIGTERM)
        codes = {p.node: p.wait(30) for p in procs}
    finally:
        for p in procs:
            p.stop()
        peer.close()
    assert codes == dict.fromkeys(codes, 0), {p.node: p.output()[-2000:] for p in procs}
    bag = tmp_path / 'bag'
    assert (bag / 'metadata.yaml').exists()
    with Reader(bag) as reader:
        by_rosbags = sum(1 for c, _, _ in reader.messages() if c.topic == '/joint_states')
    with open(next(bag.glob('*.mcap')), 'rb') as f:
        summary = make_reader(f).get_summary()
        channel = next(c.id for c in summary.channels.values() if c.topic == '/joint_states')
        # MCAP lists no count for a channel without messages
        by_mcap = summary.statistics.channel_message_counts.get(channel, 0)
    # everything the recorder had counted before the signal is in the finished bag
    assert by_rosbags == by_mcap >= seen > 100, (by_rosbags, by_mcap, seen)


def test_a_stopped_node_waits_until_its_readers_have_every_message(tmp_path):
    # The recorder is stopped (SIGSTOP) while the command node publishes, then the command
    # node gets SIGINT: the references published meanwhile are not acknowledged yet (on a
    # quiet machine more than the shared-memory queue holds: some are sent again). Before the
    # command node waited for its readers at a stop (nodes.common.run_node), rclpy's handler
    # shut its context down at once and the bag was short of what the node said it published
    # (test_two_hosts: '/reference: 7111 of 9687 published messages in the bag').
    import json
    from mcap.reader import make_reader
    stats = tmp_path / 'command.json'
    recorder = NodeProcess('recorder_node', NODES['recorder_node'],
                           ['-p', f'output_dir:={tmp_path}', '-p', 'bag_name:=bag',
                            '-p', 'topics:=[/reference]',
                            '-p', 'types:=[trajectory_msgs/msg/JointTrajectory]'],
                           log_dir=tmp_path / 'logs')
    command = NodeProcess('command_node', NODES['command_node'],
                          ['-p', 'node.mode:=realtime', '-p', f'node.stats_file:={stats}'],
                          log_dir=tmp_path / 'logs')
    peer = Peer('test_acks', diagnostics=True)

    def recorded():
        statuses = peer.diagnostics.get('recorder_node: bag')
        return int(statuses[-1][2].get('count /reference', 0)) if statuses else 0

    try:
        peer.wait_for(lambda: recorded() > 100 or recorder.poll() is not None, 60)
        assert recorded() > 100, recorder.output()
        seen = recorded()
        recorder.proc.send_signal(signal.SIGSTOP)
        time.sleep(0.8)                        # up to 800 references the recorder has not
        command.proc.send_signal(signal.SIGINT)
        time.sleep(0.5)                        # the command node is waiting now
        recorder.proc.send_signal(signal.SIGCONT)
        assert command.wait(20) == 0, command.output()
        recorder.proc.send_signal(signal.SIGINT)
        assert recorder.wait(20) == 0, recorder.output()
    finally:
        recorder.proc.send_signal(signal.SIGCONT)
        for proc in (command, recorder):
            proc.stop()
        peer.close()
    published = json.loads(stats.read_text())['published']['/reference']
    with open(next((tmp_path / 'bag').glob('*.mcap')), 'rb') as f:
        summary = make_reader(f).get_summary()
    channel = next(c.id for c in summary.channels.values() if c.topic == '/reference')
    # every one, also those published while the recorder was stopped (how many depends on
    # the load: the command node's late ticks publish one reference each)
    assert summary.statistics.channel_message_counts.get(channel, 0) == published > seen
    assert 'not every reader acknowledged' not in command.output()
