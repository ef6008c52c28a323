"""``ehservo run``: the bring-up runs an experiment, stops every node and leaves no process."""

import json
from pathlib import Path
import signal
import subprocess
import sys
import time

from ehservo_ros.rosenv import child_env
import psutil
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.timeout(180)


def ehservo(*args, timeout=150):
    """Run ``ehservo ARGS`` as a child process; return the CompletedProcess."""
    return subprocess.run([sys.executable, '-m', 'ehservo_ros.cli', *map(str, args)],
                          env=child_env({'PYTHONPATH': str(ROOT)}), capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


def assert_no_process_left(pids):
    """Every node pid is gone (not running, not a zombie)."""
    for name, pid in pids.items():
        if psutil.pid_exists(pid):
            try:
                proc = psutil.Process(pid)
                status = proc.status()
                cmdline = ' '.join(proc.cmdline())
            except psutil.NoSuchProcess:
                continue
            assert 'ehservo_ros.nodes' not in cmdline or status == psutil.STATUS_ZOMBIE, \
                f'{name} (pid {pid}) is still running: {cmdline}'


def test_run_smoke_experiment_leaves_summary_and_no_process(tmp_path):
    out = tmp_path / 'run'
    proc = ehservo('run', ROOT / 'config' / 'experiments' / 'smoke.yaml', '--out', out)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['ok'] and summary['failure'] is None
    assert set(summary['exit_codes']) >= {'plant_node', 'controller_node', 'command_node'}
    assert all(code == 0 for code in summary['exit_codes'].values())
    assert summary['plant_stats']['step'] == summary['steps'] == 200
    assert (out / 'params' / 'plant_node.yaml').is_file()
    assert (out / 'logs' / 'plant_node.log').is_file()
    assert_no_process_left(summary['pids'])
    if summary['recorded']:
        # nothing lost: the recorder's counts equal the published counts
        meta = yaml.safe_load((out / 'bag' / 'metadata.yaml').read_text())
        counts = {t['topic_metadata']['name']: t['message_count'] for t in
                  meta['rosbag2_bagfile_information']['topics_with_message_count']}
        for topic, expected in summary['messages_expected'].items():
            assert counts[topic] == expected == 201, (topic, counts)
        _check_lockstep_times(out / 'bag')


def _check_lockstep_times(bag):
    """/clock at every 10th step and the last; log times exact (docs/bags.md)."""
    from ehservo_ros.bag import BagReader
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    ms = 1_000_000
    clocks, states, commands = [], [], []
    for m in BagReader(bag):
        if m.topic == '/clock':
            c = deserialize_message(m.data, Clock).clock
            clocks.append(c.sec * 10 ** 9 + c.nanosec)
        elif m.topic == '/joint_states':
            h = deserialize_message(m.data, JointState).header.stamp
            states.append((h.sec * 10 ** 9 + h.nanosec, m.log_time_ns))
        elif m.topic == '/valve_command':
            commands.append(m.log_time_ns)
    assert clocks == [k * ms for k in range(0, 201, 10)]
    # each state is logged at its own stamp, the command answering state k at t_k
    assert [log for _, log in states] == [stamp for stamp, _ in states] == \
        [k * ms for k in range(201)]
    assert commands == [k * ms for k in range(201)]


def test_failing_node_gives_nonzero_exit_and_no_process(tmp_path):
    cfg = tmp_path / 'bad.yaml'
    cfg.write_text('experiment:\n  name: bad\n  duration: 0.1\n  controller: pid\n'
                   '  profile: sine\n  signal: {amplitude: 0.01, frequency: 5.0}\n'
                   '  record: false\n'
                   '  overrides:\n    plant_node: {hydraulics.inertia: -1.0}\n')
    out = tmp_path / 'run'
    proc = ehservo('run', cfg, '--out', out)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    summary = json.loads((out / 'summary.json').read_text())
    assert not summary['ok']
    assert 'exited' in summary['failure']
    assert 'hydraulics.inertia' in (out / 'logs' / 'plant_node.log').read_text()
    assert_no_process_left(summary['pids'])


def test_bad_experiment_file_is_a_clear_error(tmp_path):
    cfg = tmp_path / 'bad.yaml'
    cfg.write_text('experiment:\n  duration: -1\n')
    proc = ehservo('run', cfg, '--out', tmp_path / 'run')
    assert proc.returncode == 2
    assert "'experiment.duration' = -1" in proc.stderr
    assert 'Traceback' not in proc.stderr
    cfg.write_text('experiment:\n  durration: 1\n')
    proc = ehservo('run', cfg, '--out', tmp_path / 'run')
    assert proc.returncode == 2 and "unknown experiment key 'durration'" in proc.stderr


def test_interrupted_run_stops_every_node(tmp_path):
    cfg = tmp_path / 'long.yaml'
    # real time, long: the runner is interrupted long before the end
    cfg.write_text('experiment:\n  name: long\n  mode: realtime\n  duration: 600\n'
                   '  controller: pid\n  profile: sine\n'
                   '  signal: {amplitude: 0.01, frequency: 5.0}\n  record: false\n')
    out = tmp_path / 'run'
    runner = subprocess.Popen([sys.executable, '-m', 'ehservo_ros.cli', 'run', str(cfg),
                               '--out', str(out)], env=child_env({'PYTHONPATH': str(ROOT)}),
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=ROOT)
    deadline = time.monotonic() + 60
    children = []
    while time.monotonic() < deadline and len(children) < 3:
        time.sleep(0.5)
        children = psutil.Process(runner.pid).children()
    assert len(children) >= 3, runner.stdout.read().decode() if runner.poll() else children
    time.sleep(2.0)
    runner.send_signal(signal.SIGINT)
    code = runner.wait(60)
    assert code == 130, code
    summary = json.loads((out / 'summary.json').read_text())
    assert_no_process_left(summary['pids'])
    assert_no_process_left({str(c.pid): c.pid for c in children})


@pytest.mark.parametrize('record', [True, False], ids=['recorded', 'unrecorded'])
def test_lockstep_start_gate_waits_for_every_clock_subscription(record, tmp_path):
    # the plant's gate counted as many /clock subscriptions as state readers (2): it could
    # open before the command node's own one was matched (a run of null commands after the
    # first lookahead). It must count every one the planned nodes create.
    from ehservo_ros.cli.run import clock_subscriptions, Experiment, node_plan
    from ehservo_ros.nodes.procs import NodeProcess, stop_all
    from rosutil import Peer
    exp = Experiment({'name': 'gate', 'duration': 1.0, 'controller': 'pid',
                      'profile': 'sine', 'record': record})
    plan = node_plan(exp, tmp_path)
    plant_values = yaml.safe_load(Path(plan[-1][1][-1]).read_text())
    gate = plant_values['plant_node']['ros__parameters']['node.lockstep.wait_clock_subscribers']
    assert gate == clock_subscriptions(record)
    # every node but the plant (the publisher of /clock), then count what the graph has
    procs = [NodeProcess(node, files, log_dir=tmp_path / 'logs') for node, files in plan[:-1]]
    peer = Peer('test_gate')
    try:
        def subscriptions():
            return len(peer.node.get_subscriptions_info_by_topic('/clock'))
        peer.wait_for(lambda: subscriptions() >= gate, 60)
        peer.spin(1.0)                     # none more come: the count is exact
        assert subscriptions() == gate, peer.node.get_subscriptions_info_by_topic('/clock')
    finally:
        peer.close()
        codes = stop_all(procs)
    assert all(code == 0 for code in codes.values()), codes
