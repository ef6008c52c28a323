"""command_node: a setpoint sent by topic is reached within the shaping limits; runtime switch."""

from pathlib import Path
import subprocess
import sys

from ehservo_ros.core.signals import SetpointShaper  # noqa: F401 - fails, not skips, if renamed
from ehservo_ros.nodes.common import data_qos, ns_from_stamp, stamp_from_ns
from ehservo_ros.nodes.procs import NodeProcess
from ehservo_ros.nodes.refmsg import decode_reference
from ehservo_ros.rosenv import child_env
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rosgraph_msgs.msg import Clock
from rosutil import spin_until
from trajectory_msgs.msg import JointTrajectory

ROOT = Path(__file__).resolve().parents[1]


pytestmark = pytest.mark.timeout(120)

LIMITS = {'max_speed': 1.0, 'max_accel': 20.0, 'max_jerk': 1000.0}


def _set(executor, node, name, value):
    client = node.create_client(SetParameters, '/command_node/set_parameters')
    assert client.wait_for_service(timeout_sec=10)
    if isinstance(value, str):
        pv = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    else:
        pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
    future = client.call_async(SetParameters.Request(parameters=[Parameter(name=name,
                                                                           value=pv)]))
    assert spin_until(executor, future.done, 10)
    return future.result().results[0]


def test_setpoint_topic_reached_within_limits_and_profile_switch(ros, tmp_path):
    node, executor = ros
    refs = []
    node.create_subscription(JointTrajectory, '/reference',
                             lambda m: refs.append(decode_reference(m)),
                             data_qos(transient_local=True))
    clock = node.create_publisher(Clock, '/clock', data_qos())
    cmd = NodeProcess('command_node', [ROOT / 'config' / 'command.yaml'],
                      ['-p', 'profile:=setpoint', '-p', 'node.lookahead:=0',
                       '-p', f'setpoint.max_speed:={LIMITS["max_speed"]}'],
                      log_dir=tmp_path)
    try:
        assert spin_until(executor, lambda: clock.get_subscription_count() >= 1, 30), \
            cmd.output()
        # the user's helper, as a separate process
        proc = subprocess.run([sys.executable, '-m', 'ehservo_ros.cli', 'setpoint', '0.5'],
                              env=child_env({'PYTHONPATH': str(ROOT)}), capture_output=True,
                              text=True, timeout=60)
        assert proc.returncode == 0, proc.stderr
        steps = 1500
        for k in range(steps):
            clock.publish(Clock(clock=stamp_from_ns(k * 1_000_000)))
            assert spin_until(executor, lambda: len(refs) > k, 10), cmd.output()
        # an absurd setpoint is rejected, the node keeps running
        bad = subprocess.run([sys.executable, '-m', 'ehservo_ros.cli', 'setpoint', '1e9'],
                             env=child_env({'PYTHONPATH': str(ROOT)}), capture_output=True,
                             text=True, timeout=60)
        assert bad.returncode == 0
        # a runtime switch to a sine: refused when invalid, applied when valid
        res = _set(executor, node, 'sine.frequency', -3.0)
        assert not res.successful and 'sine.frequency' in res.reason
        res = _set(executor, node, 'profile', 'warp')
        assert not res.successful and 'profile' in res.reason
        assert _set(executor, node, 'profile', 'sine').successful
        for k in range(steps, steps + 100):
            clock.publish(Clock(clock=stamp_from_ns(k * 1_000_000)))
            assert spin_until(executor, lambda: len(refs) > k, 10)
        assert cmd.poll() is None
    finally:
        code = cmd.stop()
    assert code == 0, cmd.output()
    assert [s for s, _, _ in refs] == [k * 1_000_000 for k in range(len(refs))]
    shaped = [r for _, r, _ in refs[:steps]]
    assert shaped[-1].r == pytest.approx(0.5, abs=1e-9)
    assert max(abs(r.rd) for r in shaped) <= LIMITS['max_speed'] * (1 + 1e-9)
    assert max(abs(r.rdd) for r in shaped) <= LIMITS['max_accel'] * (1 + 1e-9)
    # the jerk is carried by the Hermite preview: exact up to rounding
    assert max(abs(r.rddd) for r in shaped) <= LIMITS['max_jerk'] * (1 + 1e-6)
    assert max(abs(r.rd) for r in shaped) > 0.9 * LIMITS['max_speed']
    assert max(r.r for r in shaped) <= 0.5 + 1e-9
    # after the switch: the sine starts at its own t = 0 (r = offset 0) and moves
    sine = [r for _, r, _ in refs[steps:]]
    assert sine[0].r == pytest.approx(0.0, abs=1e-12)
    assert max(abs(r.r) for r in sine) > 0.5 * 0.017453292519943295
    assert 'rejected' in cmd.output()


def test_stamps_follow_clock_with_lookahead(ros, tmp_path):
    node, executor = ros
    refs = []
    node.create_subscription(JointTrajectory, '/reference',
                             lambda m: refs.append(ns_from_stamp(m.header.stamp)),
                             data_qos(transient_local=True))
    clock = node.create_publisher(Clock, '/clock', data_qos())
    cmd = NodeProcess('command_node', [ROOT / 'config' / 'command.yaml'],
                      ['-p', 'node.lookahead:=20'], log_dir=tmp_path)
    try:
        assert spin_until(executor, lambda: clock.get_subscription_count() >= 1, 30)
        clock.publish(Clock(clock=stamp_from_ns(0)))
        assert spin_until(executor, lambda: len(refs) >= 21, 10)
        clock.publish(Clock(clock=stamp_from_ns(5_000_000)))
        assert spin_until(executor, lambda: len(refs) >= 26, 10)
        # a jump beyond the lookahead (a plant clock_every above it) is said, once; the
        # references of the steps the plant has passed (26..29, 51..59) can never be used
        # and are not published (core.lockstep.references_due)
        for k in (30, 60):
            clock.publish(Clock(clock=stamp_from_ns(k * 1_000_000)))
        assert spin_until(executor, lambda: len(refs) >= 68, 10)
        spin_until(executor, lambda: False, 0.3)
    finally:
        cmd.stop()
    assert refs == [k * 1_000_000 for k in [*range(26), *range(30, 51), *range(60, 81)]]
    log = cmd.output()
    assert log.count('more than node.lookahead = 20') == 1, log


def test_setpoint_helper_waits_for_the_command_node_not_any_reader():
    # the recorder subscribes to /setpoint too: a target only it acknowledged was counted as
    # sent while the command node never had it (a benchmark run lost three that way)
    import threading
    import time
    from ehservo_ros.cli.setpoint import publish_setpoint
    from rosutil import Peer
    from std_msgs.msg import Float64
    topic = '/setpoint_helper_test'
    peers = [Peer('recorder_node')]
    try:
        got = {'recorder_node': peers[0].record(Float64, topic)}
        result = []

        def send():
            result.append(publish_setpoint(0.25, topic=topic, wait=2.0))

        def run_while_spinning(target):
            thread = threading.Thread(target=target)
            thread.start()
            while thread.is_alive():
                for p in peers:
                    p.executor.spin_once(timeout_sec=0.01)
            for _ in range(20):
                for p in peers:
                    p.executor.spin_once(timeout_sec=0.01)

        start = time.monotonic()
        run_while_spinning(send)
        # no command node: nothing is sent, and the caller hears so after its wait
        assert result == [0] and not got['recorder_node']
        assert time.monotonic() - start >= 2.0
        peers.append(Peer('command_node'))
        got['command_node'] = peers[1].record(Float64, topic)
        result.clear()
        run_while_spinning(send)
        assert result and result[0] >= 1
        assert [m.data for m in got['command_node']] == [0.25]
    finally:
        for p in peers:
            p.close()
