"""Fault injection into the lockstep stack: a controller or a command node killed for good."""

import math
from pathlib import Path
import time

from diagnostic_msgs.msg import DiagnosticStatus
from ehservo_ros.nodes.common import ns_from_stamp
from ehservo_ros.nodes.procs import NodeProcess, stop_all
import pytest
from rosutil import Watcher

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.timeout(180)

AMPLITUDE = 0.03          # rad: stopped anywhere, the error stays inside the 5 deg window
SIGNAL = {'amplitude': AMPLITUDE, 'frequency': 3.0}
GRACE = 1.0               # node.lockstep.command_grace [s wall]


@pytest.fixture
def watcher():
    """Yield a watcher; closed after the test."""
    w = Watcher()
    yield w
    w.close()


def plan(tmp_path, plant=None, controller=None):
    """Return the parameter files of a lockstep sine run that never stops by itself."""
    from ehservo_ros.cli.run import Experiment, node_plan
    exp = Experiment({
        'name': 'faults', 'duration': 1.0, 'controller': 'smc_plus', 'profile': 'sine',
        'signal': SIGNAL, 'record': False,
        'overrides': {
            'plant_node': {'node.stop_time': 0.0, 'node.exit_when_done': False,
                           'node.lockstep.wait_subscribers': 2,
                           'node.lockstep.start_timeout': 0.0,
                           'node.diagnostics_period': 0.2, **(plant or {})},
            'controller_node': {'node.diagnostics_period': 0.2, **(controller or {})},
            'command_node': {'node.diagnostics_period': 0.2}}})
    return dict(node_plan(exp, tmp_path))


def tracks(states):
    """Whether the angles swing through most of the sine's amplitude both ways."""
    angle = [m.position[0] for m in states]
    return max(angle) > 0.8 * AMPLITUDE and min(angle) < -0.8 * AMPLITUDE


def states_after(watcher, t0, steps=800, last=400):
    """
    Wait for the plant time ``t0 + steps`` ms; return the states of its ``last`` steps.

    In plant time, not counted from the watcher's list: on a loaded machine the watcher
    takes the 1 kHz states hundreds of steps behind the diagnostics that said the loop
    resumed, so "800 states after that status" were still states from before it (the shaft
    at rest, tracks() false: the flaky failure of issue 12).
    """
    end = t0 + steps * 1e-3
    watcher.wait(lambda: watcher.states and watcher.t_last() >= end, 90,
                 f'plant time {end:.3f} s')
    return [m for m in watcher.states
            if end - last * 1e-3 < ns_from_stamp(m.header.stamp) * 1e-9 <= end]


def test_controller_killed_plant_coasts_with_valve_null_then_resumes(tmp_path, watcher):
    files = plan(tmp_path, plant={'node.lockstep.command_grace': GRACE,
                                  'node.lockstep.resend_timeout': 0.3})
    procs = []
    try:
        controller = NodeProcess('controller_node', files['controller_node'],
                                 log_dir=tmp_path / 'a')
        plant = NodeProcess('plant_node', files['plant_node'], log_dir=tmp_path)
        procs = [controller, NodeProcess('command_node', files['command_node'],
                                         log_dir=tmp_path), plant]
        watcher.wait(lambda: len(watcher.states) >= 600, 90, '600 steps')
        assert tracks(watcher.states[-400:])
        moving = max(abs(m.velocity[0]) for m in watcher.states[-400:])
        assert moving > 0.3          # 3 Hz, 0.03 rad: 0.57 rad/s peak
        controller.proc.kill()
        killed = time.monotonic()
        controller.wait(10)
        # the plant notices within the grace period (plus a diagnostics period and slack)
        watcher.wait(lambda: any(d[4].get('coasting') == 'True'
                                 for d in watcher.diag('plant_node', killed)),
                     GRACE + 10, 'the plant to report coasting')
        report = next(d for d in watcher.diag('plant_node', killed)
                      if d[4].get('coasting') == 'True')
        assert report[0] - killed < GRACE + 2.0, report[0] - killed
        assert report[2] == DiagnosticStatus.ERROR and 'watchdog' in report[3]
        assert report[4]['watchdog_expired'] == 'True'
        # it steps on in real time with the valve at null: the shaft comes to rest
        t_coast = watcher.t_last()
        watcher.wait(lambda: watcher.t_last() > t_coast + 1.0, 30, '1 s of coasting')
        tail = [m for m in watcher.states
                if ns_from_stamp(m.header.stamp) * 1e-9 > t_coast + 0.7]
        assert tail and max(abs(m.velocity[0]) for m in tail) < 0.05 * moving
        assert all(math.isfinite(m.position[0]) for m in tail)
        # a new controller: lockstep resumes and the axis tracks again
        again = NodeProcess('controller_node', files['controller_node'],
                            log_dir=tmp_path / 'b')
        procs.append(again)
        watcher.wait(lambda: any(d[4].get('coasting') == 'False' and
                                 int(d[4].get('coasts', 0)) == 1
                                 for d in watcher.diag('plant_node', report[0])),
                     90, 'lockstep to resume')
        back = next(d for d in watcher.diag('plant_node', report[0])
                    if d[4].get('coasting') == 'False' and int(d[4].get('coasts', 0)) == 1)
        # the plant's step when it said so: lockstep had resumed by then
        assert tracks(states_after(watcher, int(back[4]['step']) * 1e-3))
        last = watcher.diag('plant_node')[-1][4]
        assert int(last['missing_commands']) > 0 and last['fault'] == 'none'
        assert 'lockstep resumes' in plant.output()
        # every step published in order, none skipped
        stamps = sorted({ns_from_stamp(m.header.stamp) for m in watcher.states})
        assert stamps == [k * 1_000_000 for k in range(len(stamps))]
    finally:
        codes = stop_all(procs)
    assert all(code == 0 for node, code in codes.items()), (codes, procs[-2].output())


def test_command_node_killed_controller_commands_null_and_resumes(tmp_path, watcher):
    files = plan(tmp_path, controller={'node.lockstep_ref_timeout': 0.5})
    procs = []
    try:
        command = NodeProcess('command_node', files['command_node'], log_dir=tmp_path / 'a')
        controller = NodeProcess('controller_node', files['controller_node'],
                                 log_dir=tmp_path)
        plant = NodeProcess('plant_node', files['plant_node'], log_dir=tmp_path)
        procs = [command, controller, plant]
        watcher.wait(lambda: len(watcher.states) >= 600, 90, '600 steps')
        assert tracks(watcher.states[-400:])
        command.proc.kill()
        killed = time.monotonic()
        command.wait(10)
        watcher.wait(lambda: any(d[4].get('stale') == 'reference'
                                 for d in watcher.diag('controller_node', killed)),
                     20, 'the controller to report a stale reference')
        report = next(d for d in watcher.diag('controller_node', killed)
                      if d[4].get('stale') == 'reference')
        assert report[2] == DiagnosticStatus.WARN and 'null' in report[3]
        # the loop goes on (the plant is not starved) with null commands only
        n = len(watcher.commands)
        watcher.wait(lambda: len(watcher.commands) >= n + 500, 30, '500 more commands')
        assert all(c.data == 0.0 for c in watcher.commands[n:])
        assert all(abs(m.velocity[0]) < 0.05 for m in watcher.states[-100:])
        assert not any(d[4].get('coasting') == 'True' for d in watcher.diag('plant_node'))
        # a new command node: references return, control resumes
        procs.append(NodeProcess('command_node', files['command_node'],
                                 log_dir=tmp_path / 'b'))
        watcher.wait(lambda: any(d[4].get('stale') == 'none'
                                 for d in watcher.diag('controller_node', report[0])),
                     90, 'references to return')
        back = next(d for d in watcher.diag('controller_node', report[0])
                    if d[4].get('stale') == 'none')
        # the plant time of the newest state the controller had taken when it said so
        assert tracks(states_after(watcher, float(back[4]['state_t_s'])))
        last = watcher.diag('controller_node')[-1][4]
        # the new command node starts at the plant's step, not at step 0 (replaying every
        # reference from 0 let the plant run on with null commands while the references
        # lagged behind): core.lockstep.references_due, test_lockstep_protocol.py
        assert int(last['stale_inputs']) > 0
    finally:
        codes = stop_all(procs)
    assert all(code == 0 for node, code in codes.items()), codes


def test_silent_references_while_the_plant_coasts_turn_stale(tmp_path, watcher):
    """
    A matched reference publisher that sends nothing, the plant coasting: null, then lockstep.

    The plant coasts (1 s without a command) and streams states at the control period, much
    faster than ``node.lockstep_ref_timeout``. The controller's wait for a reference used to
    restart at every newer state, so it never turned stale and never answered: the plant
    coasted for good and the controller said nothing (a restarted controller of issue 12 took
    39000 states so). The wait counts from the oldest unanswered state.
    """
    from ehservo_ros.nodes.common import data_qos
    from trajectory_msgs.msg import JointTrajectory
    # no command node: the controller is the only /clock reader
    files = plan(tmp_path, plant={'node.lockstep.command_grace': GRACE,
                                  'node.lockstep.wait_clock_subscribers': 1},
                 controller={'node.lockstep_ref_timeout': 2.0 * GRACE})
    silent = watcher.node.create_publisher(JointTrajectory, '/reference',
                                           data_qos(10, transient_local=True))
    procs = []
    try:
        controller = NodeProcess('controller_node', files['controller_node'],
                                 log_dir=tmp_path)
        watcher.wait(lambda: silent.get_subscription_count() > 0, 30,
                     'the controller to match the silent reference publisher')
        plant = NodeProcess('plant_node', files['plant_node'], log_dir=tmp_path)
        procs = [controller, plant]
        watcher.wait(lambda: any(d[4].get('coasting') == 'True'
                                 for d in watcher.diag('plant_node')),
                     30, 'the plant to coast')
        watcher.wait(lambda: any(d[4].get('stale') == 'reference'
                                 for d in watcher.diag('controller_node')),
                     30, 'the controller to report a stale reference')
        watcher.wait(lambda: any(d[4].get('coasting') == 'False' and d[4].get('coasts') == '1'
                                 for d in watcher.diag('plant_node')),
                     30, 'lockstep to resume on null commands')
        n = len(watcher.commands)
        watcher.wait(lambda: len(watcher.commands) >= n + 200, 30, '200 more commands')
        assert watcher.commands and all(c.data == 0.0 for c in watcher.commands)
        assert 'lockstep resumes' in plant.output()
    finally:
        codes = stop_all(procs)
    assert all(code == 0 for node, code in codes.items()), codes
