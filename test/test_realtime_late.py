"""
Real time at normal priority with a CPU hog and injected command delays (issue 14.5).

Plant, controller and command node in real time at normal scheduling priority, a busy
process spinning on one core, the controller stalled 8 ms every 150 ms on purpose
(``node.inject_delay``): the README's setpoints (0.5, -0.3, 0 rad) are reached within
1 mrad each, no trip latches, and the plant did meet missed deadlines (the test tests the
late-command rule, not a quiet machine). With longer stalls (0.3 s every second, no hog) the
reference governor re-plans the moves the stalls interrupt, and the same run without it trips
or misses a target.
"""

from pathlib import Path
import subprocess
import sys

from ehservo_ros.nodes.common import data_qos
from ehservo_ros.nodes.procs import NodeProcess
from ehservo_ros.rosenv import child_env
import pytest
from rosutil import held, Peer
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / 'config'
pytestmark = pytest.mark.timeout(240)
TARGETS = (0.5, -0.3, 0.0)
HOLD = 5.0  # seconds per setpoint: a 0.8 rad move takes about 1 s


@pytest.fixture
def peer():
    """Yield a test peer in a private context that records states and diagnostics."""
    yield from held(Peer('test_realtime_late', diagnostics=True, period=0.005))


def _first_setpoint(value):
    """Send the first setpoint with the user's helper, a separate process (later: the peer)."""
    proc = subprocess.run([sys.executable, '-m', 'ehservo_ros.cli', 'setpoint', str(value)],
                          env=child_env({'PYTHONPATH': str(ROOT)}), capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr


def _run_setpoints(peer, tmp_path, controller_args, *, hog):
    """
    Run plant, controller and command node in real time and send the README's setpoints.

    Returns ``(reached, diagnostics, codes, logs)``: the angle at the end of each hold, the
    last status of each node (``{node: values}``), the exit codes and the logs' tails.
    """
    states = peer.record(JointState, '/joint_states')
    busy = subprocess.Popen([sys.executable, '-c', 'while True: pass']) if hog else None
    rt = ['-p', 'node.mode:=realtime', '-p', 'node.diagnostics_period:=0.5']
    procs = []
    try:
        procs.append(NodeProcess('controller_node', [CONFIG / 'controller.yaml'],
                                 rt + list(controller_args), log_dir=tmp_path))
        procs.append(NodeProcess('command_node', [CONFIG / 'command.yaml'],
                                 rt + ['-p', 'profile:=setpoint'], log_dir=tmp_path))
        procs.append(NodeProcess('plant_node', [CONFIG / 'plant.yaml'],
                                 rt + ['-p', 'node.realtime_wait_subscribers:=2'],
                                 log_dir=tmp_path))
        peer.wait_for(lambda: len(states) > 500, 60, 'the loop to run')
        setpoint = peer.node.create_publisher(Float64, '/setpoint', data_qos())
        reached = []
        for i, target in enumerate(TARGETS):
            if i == 0:
                _first_setpoint(target)
            else:
                setpoint.publish(Float64(data=target))
            peer.spin(HOLD)
            reached.append(states[-1].position[0])
        diags = {node: peer.last_diag(node)
                 for node in ('plant_node', 'controller_node', 'command_node')}
        assert all(p.poll() is None for p in procs), [p.output() for p in procs]
    finally:
        if busy is not None:
            busy.kill()
            busy.wait()
        codes = [p.stop() for p in procs]
    logs = '\n'.join(p.output()[-3000:] for p in procs)
    return reached, diags, codes, logs


def _missed(reached):
    """Return the targets missed by 1 mrad or more, with the angles reached."""
    return [(t, a) for t, a in zip(TARGETS, reached) if not abs(a - t) < 1e-3]


# Issue 14: an XFAIL while the loop at normal priority with a hog still tripped at times (7 of 7
# runs failed at load average 2-8 from other jobs, 2026-12-17). It XPASSed in every full run
# noted on 2026-12-23 and passed 3 of 3 times alone on 2026-12-24, after the pauses of the
# diagnostics and of the full collection were removed: a plain test now, a trip fails it.
def test_setpoints_reached_at_normal_priority_with_hog_and_injected_delays(peer, tmp_path):
    reached, diags, codes, logs = _run_setpoints(
        peer, tmp_path, ['-p', 'node.inject_delay:=0.008', '-p', 'node.inject_delay_every:=0.15'],
        hog=True)
    plant, ctl = diags['plant_node'], diags['controller_node']
    assert codes == [0, 0, 0], logs
    assert plant.get('fault') == 'none' and ctl.get('fault') == 'none', (plant, ctl, logs)
    assert not _missed(reached), (reached, plant, ctl)
    # the stalls happened and were late: the rule was exercised
    assert int(ctl['injected_delays']) > 10, ctl
    assert int(plant['missed_deadlines']) > 50, plant
    assert int(plant['horizons_received']) > 100, plant


@pytest.mark.parametrize('governor', [True, False], ids=['governor', 'no_governor'])
def test_stalls_during_moves_are_re_planned_not_tripped(peer, tmp_path, governor):
    """
    The controller stalled 0.3 s every second: every move but the shortest meets a stall.

    The plant's watchdog nulls the valve and the axis stops while the reference moves on. With
    the reference governor (core/governor.py, the default) the command node re-plans the move
    from the axis and every target is reached within 1 mrad without a trip; without it
    (``node.governor.window: 0``) the same stalls trip ``following_error`` or leave a target
    missed (2026-12-23: tripped in the second move, 151 mrad short).
    """
    args = ['-p', 'node.inject_delay:=0.3', '-p', 'node.inject_delay_every:=1.0']
    if not governor:
        args += ['-p', 'node.governor.window:=0.0']
    reached, diags, codes, logs = _run_setpoints(peer, tmp_path, args, hog=False)
    plant, ctl, cmd = diags['plant_node'], diags['controller_node'], diags['command_node']
    assert codes == [0, 0, 0], logs
    assert int(ctl['injected_delays']) >= 10, ctl
    assert int(plant['watchdog_expirations']) >= 1, plant
    faults = (plant.get('fault'), ctl.get('fault'))
    if governor:
        assert faults == ('none', 'none'), (faults, reached, logs)
        assert not _missed(reached), (reached, ctl, cmd)
        assert int(ctl['replans_asked']) >= 1 and int(cmd['replans']) >= 1, (ctl, cmd)
        assert int(cmd['replans']) == int(ctl['replans_asked']), (ctl, cmd)
    else:
        assert ctl.get('fault') == 'following_error' or _missed(reached), (faults, reached)
        assert int(ctl['replans_asked']) == 0 and int(cmd['replans']) == 0, (ctl, cmd)


def test_horizon_message_round_trip_and_invalid_ones():
    from ehservo_ros.nodes.horizon import decode_horizon, DelayInjector, encode_horizon
    msg = encode_horizon(1_234_567_890_123, [0.5, -0.25, 1.0], 1_000_000)
    assert [p.time_from_start.nanosec for p in msg.points] == [0, 1_000_000, 2_000_000]
    assert decode_horizon(msg, 1_000_000) == (1_234_567_890_123, [0.5, -0.25, 1.0])
    msg.points[1].effort = [float('nan')]
    assert decode_horizon(msg, 1_000_000)[1] is None
    assert decode_horizon(encode_horizon(5, [1.0], 1000, joint='other'), 1000)[1] is None
    # knots: the points at periods 0, 2, 4 and 5 only; the plant interpolates between them
    ff = [0.0, 0.5, 1.0, 3.0, 5.0, -1.0]
    sparse = encode_horizon(7, ff, 1000, knots=[0, 2, 4, 5])
    assert [p.time_from_start.nanosec for p in sparse.points] == [0, 2000, 4000, 5000]
    assert decode_horizon(sparse, 1000) == (7, ff)
    # a horizon too long to expand (a last point beyond max_periods)
    long = encode_horizon(7, [0.0, 1.0], 1000, knots=[0, 1])
    long.points[1].time_from_start.sec = 10 ** 6
    assert decode_horizon(long, 1000)[1] is None
    assert decode_horizon(encode_horizon(7, [0.0] * 4, 1000), 1000, max_periods=2)[1] is None
    # a point between two periods, times not increasing, or a first point after 0
    for times in ([0, 1500, 4000, 5000], [0, 4000, 2000, 5000], [1000, 2000, 4000, 5000]):
        for p, ns in zip(sparse.points, times):
            p.time_from_start.nanosec = ns
        assert decode_horizon(sparse, 1000)[1] is None, times
    idle = DelayInjector()
    assert not idle.maybe_stall() and idle.count == 0
