"""recorder_node as a separate process: counts, content, signals, kill -9, never overwrite."""

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from builtin_interfaces.msg import Time
from ehservo_ros.bag import BagReader, deserialize, recover
from ehservo_ros.rosenv import child_env
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import get_typestore, Stores
from rosutil import Children, held, Peer
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

ROOT = Path(__file__).resolve().parents[1]
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def start_recorder(out, *params, name='run'):
    """Start recorder_node as a child process; return the Popen."""
    args = [sys.executable, '-m', 'ehservo_ros.nodes.recorder_node', '--ros-args',
            '-p', f'output_dir:={out}', '-p', f'bag_name:={name}']
    for p in params:
        args += ['-p', p]
    env = child_env({'PYTHONPATH': str(ROOT), 'PYTHONUNBUFFERED': '1'})
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def stop(proc, sig=signal.SIGINT, timeout=20):
    """Send ``sig`` and wait; kill hard if it hangs; return (code, stdout, stderr)."""
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return proc.returncode, out, err


def reap(proc):
    """Kill ``proc`` if it still runs, and collect it."""
    if proc.poll() is None:
        proc.kill()
        proc.communicate()


class RecorderPeer(Peer):
    """A test-side rclpy node in its own context: publishers and the stats client."""

    def publisher(self, msg_type, topic, subscribers=1, timeout=15.0):
        """Return a reliable publisher once ``subscribers`` matched it."""
        pub = self.node.create_publisher(msg_type, topic, QOS)
        end = time.monotonic() + timeout
        while pub.get_subscription_count() < subscribers:
            if time.monotonic() > end:
                raise AssertionError(f'no subscriber on {topic} after {timeout} s')
            self.executor.spin_once(timeout_sec=0.05)
        return pub

    def stats(self, node='recorder_node', timeout=10.0):
        """Call ``/<node>/stats`` and return the decoded JSON."""
        client = self.node.create_client(Trigger, f'/{node}/stats')
        try:
            assert client.wait_for_service(timeout_sec=timeout), 'no stats service'
            future = client.call_async(Trigger.Request())
            self.executor.spin_until_future_complete(future, timeout_sec=timeout)
            assert future.done(), 'stats call timed out'
            return json.loads(future.result().message)
        finally:
            self.node.destroy_client(client)

    def wait_counts(self, expected, timeout=30.0, node='recorder_node'):
        """Poll the stats until every topic count of ``expected`` is reached; return them."""
        end = time.monotonic() + timeout
        while True:
            stats = self.stats(node)
            if all(stats['topics'].get(t, 0) >= n for t, n in expected.items()):
                return stats
            if time.monotonic() > end:
                return stats
            time.sleep(0.1)


@pytest.fixture
def peer():
    yield from held(RecorderPeer('peer'))


@pytest.fixture
def children():
    yield from held(Children(reap))


def joint_state(i):
    """Return the i-th test JointState (1 joint, stamped)."""
    msg = JointState(name=['axis'], position=[1e-3 * i], velocity=[0.5 * i],
                     effort=[100.0 - i])
    msg.header.stamp = Time(sec=i // 1000, nanosec=(i % 1000) * 1_000_000)
    return msg


def publish_stack(peer, n, rate=1000.0, commands=True):
    """
    Publish n JointState and n Float64 messages; return them per topic.

    The pace is ``rate`` pairs per second, the 1 kHz stack's.

    """
    js_pub = peer.publisher(JointState, '/joint_states')
    cmd_pub = peer.publisher(Float64, '/valve_command') if commands else None
    sent = {'/joint_states': [], '/valve_command': []}
    start = time.monotonic()
    for i in range(n):
        js, cmd = joint_state(i), Float64(data=0.01 * i - 5.0)
        delay = start + i / rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        js_pub.publish(js)
        sent['/joint_states'].append(js)
        if cmd_pub is not None:
            cmd_pub.publish(cmd)
            sent['/valve_command'].append(cmd)
    return sent


def _check_bag(bag, sent):
    """Both readers see exactly the messages sent, in order, per topic."""
    types = {'/joint_states': 'sensor_msgs/msg/JointState',
             '/valve_command': 'std_msgs/msg/Float64'}
    with RosbagsReader(bag) as reader:
        got = {t: [] for t in sent}
        for conn, _, raw in reader.messages():
            if conn.topic in got:
                got[conn.topic].append(TYPESTORE.deserialize_cdr(raw, conn.msgtype))
        counts = {c.topic: c.msgcount for c in reader.connections}
    for topic, msgs in sent.items():
        assert counts[topic] == len(msgs)
        assert len(got[topic]) == len(msgs)
    for a, b in zip(sent['/joint_states'], got['/joint_states']):
        assert list(b.position) == list(a.position) and list(b.effort) == list(a.effort)
        assert (b.header.stamp.sec, b.header.stamp.nanosec) == \
            (a.header.stamp.sec, a.header.stamp.nanosec)
        assert list(b.name) == ['axis']
    assert [b.data for b in got['/valve_command']] == \
        [a.data for a in sent['/valve_command']]

    mcap_file = next(Path(bag).glob('*.mcap'))
    with open(mcap_file, 'rb') as f:
        decoded = {t: [] for t in sent}
        for schema, channel, _, msg in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            if channel.topic in decoded:
                decoded[channel.topic].append(msg)
                assert schema.name == types[channel.topic]
    assert [m.data for m in decoded['/valve_command']] == \
        [a.data for a in sent['/valve_command']]
    assert [list(m.velocity) for m in decoded['/joint_states']] == \
        [list(a.velocity) for a in sent['/joint_states']]

    ours = [m for m in BagReader(bag) if m.topic == '/joint_states']
    assert [deserialize(m.data, m.msg_type) for m in ours] == sent['/joint_states']


@pytest.mark.parametrize('sig,mode', [(signal.SIGINT, 'poll'), (signal.SIGTERM, 'poll'),
                                      (signal.SIGINT, 'callback')],
                         ids=['SIGINT', 'SIGTERM', 'SIGINT-callback'])
def test_recorded_count_equals_published(tmp_path, peer, children, sig, mode):
    cfg = tmp_path / 'experiment.yaml'
    cfg.write_text('plant_node:\n  ros__parameters:\n    rate: 1000.0\n')
    proc = start_recorder(tmp_path, f'config_files:=[{cfg}]', f'take_mode:={mode}')
    children.append(proc)
    n = 1500
    sent = publish_stack(peer, n)
    stats = peer.wait_counts({'/joint_states': n, '/valve_command': n})
    assert stats['topics']['/joint_states'] == n
    assert stats['topics']['/valve_command'] == n
    code, out, err = stop(proc, sig)
    assert code == 0, err
    assert 'Traceback' not in err
    bag = tmp_path / 'run'
    assert (bag / 'metadata.yaml').is_file()
    _check_bag(bag, sent)

    reader = BagReader(bag)
    assert not reader.truncated
    run = reader.metadata_records()['ehservo.run']
    assert 'ehservo_ros.nodes.recorder_node' in run['command_line']
    assert json.loads(run['recorder_parameters'])['qos_depth'] == 1000
    (attachment,) = reader.attachments()
    assert attachment[0] == str(cfg) and attachment[2] == cfg.read_bytes()
    # every configured topic is listed, with its count (0 for the silent ones)
    counts = reader.message_counts()
    assert set(counts) >= {'/joint_states', '/valve_command', '/reference', '/setpoint',
                           '/clock', '/diagnostics'}
    assert counts['/setpoint'] == 0
    qos = reader.channels()['/joint_states']['qos']
    assert qos and qos[0].reliability == 'reliable'


def test_kill_9_leaves_a_readable_bag(tmp_path, peer, children):
    proc = start_recorder(tmp_path, 'chunk_size:=4096', name='killed')
    children.append(proc)
    n = 2000
    sent = publish_stack(peer, n)
    stats = peer.wait_counts({'/joint_states': n, '/valve_command': n})
    assert stats['topics']['/valve_command'] == n
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=10)
    bag = tmp_path / 'killed'
    assert not (bag / 'metadata.yaml').exists()
    mcap_file = bag / 'killed_0.mcap'

    # mcap's own reader gets every complete chunk before it hits the cut
    decoder = DecoderFactory()
    values = []
    with open(mcap_file, 'rb') as f:
        schemas, channels = {}, {}
        try:
            for record in StreamReader(f).records:
                kind = type(record).__name__
                if kind == 'Schema':
                    schemas[record.id] = record
                elif kind == 'Channel':
                    channels[record.id] = record
                elif kind == 'Message':
                    channel = channels[record.channel_id]
                    if channel.topic == '/valve_command':
                        dec = decoder.decoder_for('cdr', schemas[channel.schema_id])
                        values.append(dec(record.data).data)
        except Exception:  # noqa: B902 - the cut ends the stream
            pass
    expected = [m.data for m in sent['/valve_command']]
    # a prefix of what was published: at most the last 4 KiB chunk is lost
    assert len(values) > n - 4096 // 40 - 1
    assert values == expected[:len(values)]

    report = recover(bag)
    assert report.recovered_files == ['killed_0.mcap']
    with RosbagsReader(bag) as reader:
        got = [TYPESTORE.deserialize_cdr(raw, c.msgtype).data
               for c, _, raw in reader.messages() if c.topic == '/valve_command']
    assert got == values


def test_new_recorder_never_overwrites(tmp_path, peer, children):
    first = start_recorder(tmp_path, name='same')
    children.append(first)
    publish_stack(peer, 10)
    peer.wait_counts({'/valve_command': 10})
    assert stop(first)[0] == 0
    before = (tmp_path / 'same' / 'same_0.mcap').read_bytes()
    second = start_recorder(tmp_path, name='same')
    children.append(second)
    assert peer.stats()['bag'] == str(tmp_path / 'same_1')
    assert stop(second)[0] == 0
    assert (tmp_path / 'same' / 'same_0.mcap').read_bytes() == before
    assert (tmp_path / 'same_1' / 'same_1_0.mcap').is_file()


def test_sim_time_and_header_stamps(tmp_path, peer, children):
    """With time_source=header the log time is the JointState stamp (lockstep analysis)."""
    proc = start_recorder(tmp_path, 'time_source:=header', 'topics:=[/joint_states]',
                          name='stamped')
    children.append(proc)
    sent = publish_stack(peer, 200, commands=False)
    peer.wait_counts({'/joint_states': 200})
    assert stop(proc)[0] == 0
    times = [m.log_time_ns for m in BagReader(tmp_path / 'stamped')]
    assert times == [m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec
                     for m in sent['/joint_states']]


def test_bad_parameter_is_a_clear_error(tmp_path, children):
    proc = start_recorder(tmp_path, 'compression:=gzip')
    children.append(proc)
    proc.wait(timeout=30)
    code, (_, err) = proc.returncode, proc.communicate()
    assert code == 1
    assert "'compression'" in err and 'gzip' in err and 'zstd' in err
    assert 'Traceback' not in err
    assert not (tmp_path / 'run').exists()


def test_unwritable_output_is_a_clear_error(tmp_path, children):
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    proc = start_recorder(blocker)
    children.append(proc)
    proc.wait(timeout=30)
    code, (_, err) = proc.returncode, proc.communicate()
    assert code == 1
    assert 'cannot create the bag folder' in err and 'Traceback' not in err


def test_environment_is_loopback():
    env = child_env()
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env.get('ROS_DOMAIN_ID') == os.environ.get('ROS_DOMAIN_ID')


def test_types_from_the_graph(tmp_path, peer, children):
    """'' types come from the graph; a stack topic published with another type switches."""
    from std_msgs.msg import Float64MultiArray, String
    proc = start_recorder(tmp_path, 'topics:=[/custom,/reference]', "types:=['','']",
                          'discovery_period:=0.05', name='graph')
    children.append(proc)
    custom = peer.publisher(String, '/custom')
    # /reference defaults to JointTrajectory; this publisher offers another type
    ref = peer.publisher(Float64MultiArray, '/reference')
    for i in range(20):
        custom.publish(String(data=f'm{i}'))
        ref.publish(Float64MultiArray(data=[float(i)]))
        time.sleep(0.002)
    stats = peer.wait_counts({'/custom': 20, '/reference': 20})
    assert stats['topics'] == {'/custom': 20, '/reference': 20}
    assert stop(proc)[0] == 0
    reader = BagReader(tmp_path / 'graph')
    assert reader.topics() == {'/custom': 'std_msgs/msg/String',
                               '/reference': 'std_msgs/msg/Float64MultiArray'}
    assert [deserialize(m.data, m.msg_type).data for m in reader
            if m.topic == '/custom'] == [f'm{i}' for i in range(20)]


def _sim_recorder(tmp_path, peer, children, topics):
    """Start a sim-time recorder of ``topics`` (bag ``sim``); return it and a /clock writer."""
    from rosgraph_msgs.msg import Clock
    proc = start_recorder(tmp_path, 'use_sim_time:=true', f'topics:=[{",".join(topics)}]',
                          name='sim')
    children.append(proc)
    return proc, peer.publisher(Clock, '/clock', subscribers=2)  # recording + the time source


def test_log_time_is_sim_time(tmp_path, peer, children):
    """With use_sim_time the log time is the /clock time (lockstep)."""
    from rosgraph_msgs.msg import Clock
    proc, clock = _sim_recorder(tmp_path, peer, children, ['/clock', '/valve_command'])
    cmd = peer.publisher(Float64, '/valve_command')
    # rclpy's time source subscribes best effort: a first sample may go before it matches
    clock.publish(Clock(clock=Time(sec=100)))
    time.sleep(0.3)
    for k in range(1, 6):
        clock.publish(Clock(clock=Time(sec=100 + k)))
        peer.wait_counts({'/clock': k + 1})
        time.sleep(0.1)  # the recorder's time source takes the same message
        cmd.publish(Float64(data=float(k)))
        peer.wait_counts({'/valve_command': k})
    assert stop(proc)[0] == 0
    times = [m.log_time_ns for m in BagReader(tmp_path / 'sim') if m.topic == '/valve_command']
    assert times == [(100 + k) * 10 ** 9 for k in range(1, 6)]


def test_sim_log_time_follows_the_state_stamps_between_clocks(tmp_path, peer, children):
    """Between two /clock messages a joint state's stamp moves the log time on, never back."""
    from rosgraph_msgs.msg import Clock
    proc, clock = _sim_recorder(tmp_path, peer, children,
                                ['/clock', '/joint_states', '/valve_command'])
    state = peer.publisher(JointState, '/joint_states')
    cmd = peer.publisher(Float64, '/valve_command')
    sent = {'/clock': 0, '/joint_states': 0, '/valve_command': 0}

    def send(pub, topic, msg):
        pub.publish(msg)
        sent[topic] += 1
        peer.wait_counts(dict(sent))

    send(clock, '/clock', Clock(clock=Time(sec=100)))
    send(cmd, '/valve_command', Float64(data=1.0))  # at 100 s
    for stamp in (Time(sec=100, nanosec=5), Time(sec=99)):  # forward, then back: ignored
        msg = JointState(name=['axis'], position=[0.0])
        msg.header.stamp = stamp
        send(state, '/joint_states', msg)
        send(cmd, '/valve_command', Float64(data=2.0))
    send(clock, '/clock', Clock(clock=Time(sec=50)))  # /clock sets it, even backwards
    send(cmd, '/valve_command', Float64(data=3.0))
    assert stop(proc)[0] == 0
    # (the reader yields log-time order)
    times = [m.log_time_ns for m in BagReader(tmp_path / 'sim') if m.topic == '/valve_command']
    assert times == [50 * 10 ** 9, 100 * 10 ** 9, 100 * 10 ** 9 + 5, 100 * 10 ** 9 + 5]


def _limit_file_size():
    """Child setup: a 64 KiB file-size limit, and EFBIG errors instead of SIGXFSZ."""
    import resource
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024, 64 * 1024))


def test_full_disk_stops_cleanly_and_keeps_the_data(tmp_path, peer, children):
    """A failing write (file-size limit, as a full disk) ends the recorder with a clear error."""
    args = [sys.executable, '-m', 'ehservo_ros.nodes.recorder_node', '--ros-args',
            '-p', f'output_dir:={tmp_path}', '-p', 'bag_name:=full', '-p', 'chunk_size:=8192',
            '-p', 'topics:=[/valve_command]']
    proc = subprocess.Popen(args, env=child_env({'PYTHONPATH': str(ROOT)}),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_limit_file_size)
    children.append(proc)
    pub = peer.publisher(Float64, '/valve_command')
    start = time.monotonic()
    i = 0
    while proc.poll() is None and time.monotonic() - start < 30:
        pub.publish(Float64(data=float(i)))
        i += 1
        time.sleep(0.0005)
    code, _, err = stop(proc)
    assert code == 2, err
    assert 'Traceback' not in err
    assert 'writing the bag failed' in err and 'full' in err
    assert 'python -m ehservo_ros.bag' in err
    reader = BagReader(tmp_path / 'full')
    assert reader.truncated
    values = [deserialize(m.data, m.msg_type).data for m in reader]
    # 64 KiB hold ~1100 messages (43 B record + 16 B index); at most one 8 KiB chunk is lost
    assert len(values) > 700 and values == [float(k) for k in range(len(values))]
    report = recover(tmp_path / 'full')
    assert report.messages == len(values)


def test_transient_local_topics_take_the_publishers_history(tmp_path, peer, children):
    """A message published before the recorder matched: in the bag only when asked for."""
    from ehservo_ros.nodes.common import data_qos
    pubs = {t: peer.node.create_publisher(Float64, t, data_qos(transient_local=True))
            for t in ('/valve_command', '/setpoint')}
    for i in range(5):
        for pub in pubs.values():
            pub.publish(Float64(data=float(i)))
    proc = start_recorder(tmp_path, 'topics:=[/valve_command,/setpoint]',
                          'transient_local_topics:=[/valve_command]', name='history')
    children.append(proc)
    for i in range(5, 8):  # once both subscriptions are matched
        end = time.monotonic() + 30
        while any(p.get_subscription_count() < 1 for p in pubs.values()):
            assert time.monotonic() < end, 'the recorder never subscribed'
            peer.executor.spin_once(timeout_sec=0.05)
        for pub in pubs.values():
            pub.publish(Float64(data=float(i)))
    stats = peer.wait_counts({'/valve_command': 8, '/setpoint': 3})
    assert stop(proc)[0] == 0, stats
    values = {}
    for m in BagReader(tmp_path / 'history'):
        values.setdefault(m.topic, []).append(deserialize(m.data, m.msg_type).data)
    assert values['/valve_command'] == [float(i) for i in range(8)]
    # a volatile subscription never sees what came before it
    assert values['/setpoint'] == [5.0, 6.0, 7.0]


def test_transient_local_topics_must_be_recorded(tmp_path, children):
    proc = start_recorder(tmp_path, 'topics:=[/valve_command]',
                          'transient_local_topics:=[/reference]', name='bad')
    children.append(proc)
    _, err = proc.communicate(timeout=30)  # a parameter error ends it at once
    code = proc.returncode
    assert code != 0 and 'transient_local_topics' in err and '/reference' in err, err
