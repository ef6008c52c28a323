"""Replay (``ehservo replay BAG`` / replay_node) as a separate process."""

import signal
import subprocess
import sys
import threading
import time

from builtin_interfaces.msg import Time
from ehservo_ros.bag import BagReader, BagWriter
from ehservo_ros.rosenv import child_env
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from test_recorder import QOS, RecorderPeer as Peer, ROOT, start_recorder, stop

T0 = 1_700_000_000 * 10 ** 9  # bag start [ns]
STEP = 10_000_000  # 10 ms between samples


def make_bag(path, n=100):
    """Write a bag: n Float64, n JointState 10 ms apart, and a recorded /clock marker."""
    with BagWriter(path) as bag:
        bag.add_topic('/valve_command', 'std_msgs/msg/Float64')
        bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        for i in range(n):
            t = T0 + i * STEP
            bag.write('/valve_command', serialize_message(Float64(data=float(i))), t)
            js = JointState(name=['axis'], position=[0.1 * i])
            js.header.stamp = Time(sec=t // 10 ** 9, nanosec=t % 10 ** 9)
            bag.write('/joint_states', serialize_message(js), t + 1000)
            bag.write('/clock', serialize_message(Clock(clock=Time(sec=999))), t + 2000)
    return path


class Listener(Peer):
    """Raw subscriptions that note the arrival time of each message, spun in a thread."""

    def __init__(self, topics):
        super().__init__('listener')
        self.got = {t: [] for t in topics}
        for topic, msg_type in topics.items():
            self.node.create_subscription(
                msg_type, topic, lambda data, topic=topic: self.got[topic].append(
                    (time.monotonic(), data)), QOS, raw=True)
        self._run = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while self._run:
            self.executor.spin_once(timeout_sec=0.01)

    def close(self):
        """Stop spinning and shut down."""
        self._run = False
        self._thread.join(timeout=5)
        super().close()


def replay(bag, *options, timeout=60):
    """Run ``ehservo replay`` to its end; return (code, stderr)."""
    proc = subprocess.Popen(
        [sys.executable, '-m', 'ehservo_ros.cli', 'replay', str(bag),
         '--wait-for-subscribers', '15', *options],
        env=child_env({'PYTHONPATH': str(ROOT)}), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    try:
        _, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode, err


@pytest.fixture
def listener():
    made = []

    def make(topics):
        made.append(Listener(topics))
        return made[-1]

    yield make
    for item in made:
        item.close()


@pytest.mark.parametrize('rate', [1.0, 4.0])
def test_replay_in_order_with_scaled_timing(tmp_path, listener, rate):
    bag = make_bag(tmp_path / 'bag')
    sub = listener({'/valve_command': Float64, '/joint_states': JointState})
    code, err = replay(bag, '--rate', str(rate), '--topics', '/valve_command', '/joint_states')
    assert code == 0, err
    time.sleep(0.2)
    values = [deserialize_message(d, Float64).data for _, d in sub.got['/valve_command']]
    assert values == [float(i) for i in range(100)]
    states = [deserialize_message(d, JointState) for _, d in sub.got['/joint_states']]
    assert [s.position[0] for s in states] == [0.1 * i for i in range(100)]
    # the bytes are the recorded ones
    recorded = [m.data for m in BagReader(bag) if m.topic == '/valve_command']
    assert [d for _, d in sub.got['/valve_command']] == recorded
    # timing: arrival time against recorded time has slope 1/rate. Theil-Sen (median of
    # the pairwise slopes) so that a few messages delayed by a busy machine do not count.
    arrivals = [a for a, _ in sub.got['/valve_command']]
    slopes = sorted((arrivals[j] - arrivals[i]) / ((j - i) * STEP / 1e9)
                    for i in range(0, 100, 3) for j in range(i + 25, 100, 3))
    slope = slopes[len(slopes) // 2]
    assert 0.9 / rate <= slope <= 1.1 / rate
    # and the whole bag (0.99 s recorded) takes about 0.99 s / rate
    span = arrivals[-1] - arrivals[0]
    assert 0.99 / rate - 0.05 <= span <= 0.99 / rate + 0.5


def test_filter_offset_and_clock(tmp_path, listener):
    bag = make_bag(tmp_path / 'bag')
    sub = listener({'/valve_command': Float64, '/joint_states': JointState, '/clock': Clock})
    code, err = replay(bag, '--rate', '4', '--topics', '/valve_command', '/clock',
                       '--start-offset', '0.5', '--clock', '--clock-period', '0.005')
    assert code == 0, err
    time.sleep(0.2)
    values = [deserialize_message(d, Float64).data for _, d in sub.got['/valve_command']]
    assert values == [float(i) for i in range(50, 100)]
    assert sub.got['/joint_states'] == []
    clocks = [deserialize_message(d, Clock).clock for _, d in sub.got['/clock']]
    ns = [c.sec * 10 ** 9 + c.nanosec for c in clocks]
    assert ns and all(b >= a for a, b in zip(ns, ns[1:]))
    assert ns[0] >= T0 + 50 * STEP and ns[-1] == T0 + 99 * STEP
    assert 999 not in [c.sec for c in clocks]  # the recorded /clock is not replayed
    # every 5 ms of bag time: about two /clock per 10 ms sample
    assert len(ns) >= 2 * 49


def test_loop_until_stopped(tmp_path, listener):
    bag = make_bag(tmp_path / 'bag', n=10)
    sub = listener({'/valve_command': Float64})
    proc = subprocess.Popen(
        [sys.executable, '-m', 'ehservo_ros.cli', 'replay', str(bag), '--loop',
         '--topics', '/valve_command', '--wait-for-subscribers', '15'],
        env=child_env({'PYTHONPATH': str(ROOT)}), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    try:
        end = time.monotonic() + 30
        while len(sub.got['/valve_command']) < 30 and time.monotonic() < end:
            time.sleep(0.05)
        code, _, err = stop(proc, signal.SIGTERM)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert code == 0, err
    values = [deserialize_message(d, Float64).data for _, d in sub.got['/valve_command']]
    assert len(values) >= 30
    assert values[:30] == [float(i % 10) for i in range(30)]


def test_replay_recorded_by_the_recorder(tmp_path):
    """Bag -> replay -> recorder -> bag: the same bytes, in order."""
    bag = make_bag(tmp_path / 'bag')
    rec = start_recorder(tmp_path / 'out', 'topics:=[/valve_command,/joint_states]',
                         name='again')
    try:
        code, err = replay(bag, '--rate', '4', '--topics', '/valve_command', '/joint_states')
        assert code == 0, err
        peer = Peer('asker')
        try:
            stats = peer.wait_counts({'/valve_command': 100, '/joint_states': 100})
        finally:
            peer.close()
        assert stats['topics'] == {'/valve_command': 100, '/joint_states': 100}
        assert stop(rec)[0] == 0
    finally:
        if rec.poll() is None:
            rec.kill()
            rec.communicate()
    for topic in ('/valve_command', '/joint_states'):
        a = [m.data for m in BagReader(bag) if m.topic == topic]
        b = [m.data for m in BagReader(tmp_path / 'out' / 'again') if m.topic == topic]
        assert a == b


def test_replayed_suite_bag_analyses_like_the_original(tmp_path):
    """
    Issue 13 part 4: ``ehservo run`` a shipped sine, replay its bag into a fresh recorder.

    The re-recorded bag holds no configuration: its profile (a faded-in sine) is detected
    from the reference topic alone, and its table row equals the original's.
    """
    from ehservo_ros.analysis.analyze import analyze_bag
    run = subprocess.run(
        [sys.executable, '-m', 'ehservo_ros.cli', 'run',
         str(ROOT / 'config' / 'experiments' / 'sine_15hz_smc_plus.yaml'),
         '--out', str(tmp_path / 'run')],
        env=child_env({'PYTHONPATH': str(ROOT)}), capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    bag = tmp_path / 'run' / 'bag'
    # the data topics (/diagnostics also gets the replay's and the new recorder's own)
    counts = dict.fromkeys(('/joint_states', '/reference', '/valve_command', '/clock'), 0)
    for m in BagReader(bag):
        if m.topic in counts:
            counts[m.topic] += 1
    rec = start_recorder(tmp_path / 'out', name='again')
    try:
        code, err = replay(bag, '--rate', '2', timeout=120)
        assert code == 0, err
        peer = Peer('asker')
        try:
            stats = peer.wait_counts(counts, timeout=60)
        finally:
            peer.close()
        assert {t: stats['topics'].get(t) for t in counts} == counts
        assert stop(rec)[0] == 0
    finally:
        if rec.poll() is None:
            rec.kill()
            rec.communicate()
    a = analyze_bag(bag)
    b = analyze_bag(tmp_path / 'out' / 'again')
    assert a.sources['profile'].startswith('configuration')
    assert b.sources['profile'].startswith('topics (faded-in sine')
    assert a.profile == b.profile == 'sine'
    for key in ('amplitude', 'frequency', 'fade_in'):
        assert b.params[key] == pytest.approx(a.params[key], rel=1e-6), key
    for key in ('amplitude_error_pct', 'phase_error_deg', 'frequency_hz', 'double_ten',
                'passes', 'fit_periods'):
        assert b.metrics[key] == pytest.approx(a.metrics[key], rel=1e-6, abs=1e-9), key


def strip_configuration(bag, out):
    """Copy every message of ``bag`` into a new bag at ``out``: no attachments, no metadata."""
    with BagReader(bag) as reader, BagWriter(out) as writer:
        for topic, msg_type in reader.topics().items():
            writer.add_topic(topic, msg_type)
        for m in reader:
            writer.write(m.topic, m.data, m.log_time_ns)
    return out


def test_setpoint_run_analyses_like_its_configuration_from_the_topics(tmp_path):
    """
    Issue 13 part 4: a setpoint run, analysed without its stored configuration.

    ``ehservo setpoint`` during a lockstep run; the bag is copied without any stored
    configuration (as a replay or a rig gives it): the profile, the targets, the move times
    and the shaper's limits are recovered from ``/reference`` alone, and its setpoint-table
    row equals the row of the bag with its configuration.
    """
    import yaml
    from ehservo_ros.analysis import analyze_bag, format_setpoints
    from ehservo_ros.cli.run import load_experiment, run_experiment
    from ehservo_ros.cli.setpoint import publish_setpoint
    target = 0.3
    # an experiment file, as `ehservo run FILE` takes it (the recorder stores the file)
    config = tmp_path / 'setpoint_smc_plus.yaml'
    config.write_text(yaml.safe_dump({'experiment': {
        'name': 'setpoint_smc_plus', 'mode': 'lockstep', 'duration': 2.0, 'step': 0.001,
        'controller': 'smc_plus', 'profile': 'setpoint', 'record': True, 'timeout': 180,
        # non-default limits, so that nothing can come from the shipped ones; the plant waits
        # at its start gate for the setpoint publisher's discovery (up to 3.4 s measured)
        'overrides': {'command_node': {'setpoint.max_speed': 0.8, 'setpoint.max_jerk': 800.0},
                      'plant_node': {'node.lockstep.start_delay': 4.0}}}}))
    exp = load_experiment(config)
    sent = []
    # two readers: the command node and the recorder
    helper = threading.Thread(target=lambda: sent.append(
        publish_setpoint(target, wait=30.0, min_readers=2)), daemon=True)
    helper.start()
    # OUT/bag is named after OUT: the same name as the copy's, so whole rows compare
    out = tmp_path / 'run' / 'setpoint_smc_plus'
    code, summary = run_experiment(exp, out, log=lambda *a: None)
    helper.join(40)
    assert code == 0, summary
    assert sent == [2]
    bag = out / 'bag'
    bare = strip_configuration(bag, tmp_path / 'setpoint_smc_plus')
    # the writer's own rosbag2 record only (custom_data null): no configuration is left
    assert set(BagReader(bare).metadata_records()) == {'rosbag2'}
    assert not BagReader(bare).attachments()
    a = analyze_bag(bag)
    b = analyze_bag(bare)
    assert a.sources['profile'].startswith('configuration')
    assert b.sources['profile'].startswith('topics (shaped moves')
    assert a.profile == b.profile == 'setpoint'
    assert a.params['targets'] == b.params['targets'] == (target,)
    assert a.params['times'] == b.params['times']
    for key, value in (('max_speed', 0.8), ('max_accel', 20.0), ('max_jerk', 800.0),
                       ('dt', 0.001)):
        assert a.params[key] == b.params[key] == value, key
    assert a.params['residual'] == b.params['residual'] == 0.0
    # the /setpoint topic was recorded: it agrees (a cross-check, never the source)
    assert any('recovered target(s) are among' in n for n in b.notes), b.notes
    row_a = format_setpoints([a]).splitlines()[-1]
    row_b = format_setpoints([b]).splitlines()[-1]
    assert row_a == row_b
    assert a.metrics['moves'] == b.metrics['moves']
    assert a.metrics['max_settling_time_s'] is not None
    assert abs(a.metrics['final_error_rad']) < 1e-3


def test_missing_bag_is_a_clear_error(tmp_path):
    code, err = replay(tmp_path / 'nope')
    assert code == 1 and 'no such bag' in err and 'Traceback' not in err
    (tmp_path / 'empty').mkdir()
    code, err = replay(tmp_path / 'empty')
    assert code == 1 and 'no .mcap file' in err and 'Traceback' not in err
