"""The whole stack in lockstep: deterministic, equal to the offline closed loop, nothing lost."""

import math
from pathlib import Path
import threading
import time

from ehservo_ros.core.closed_loop import simulate
from ehservo_ros.core.plant_params import load_plant_params
from ehservo_ros.core.reference import Reference
from ehservo_ros.core.signals import make_signal
from ehservo_ros.nodes.common import ns_from_stamp
from ehservo_ros.nodes.refmsg import (decode_reference, encode_reference, hermite_jerk,
                                      PositionOnlyEstimator)
import pytest
from rosutil import Watcher

ROOT = Path(__file__).resolve().parents[1]
PLANT_YAML = ROOT / 'config' / 'plant.yaml'


# -- the reference message (no ROS graph needed) ----------------------------------------------
def test_hermite_jerk_is_exact_for_quintics():
    c = [0.3, -1.2, 4.0, -7.5, 11.0, -3.0]
    h = 1e-3

    def d(n, t):
        total = 0.0
        for i in range(n, 6):
            total += c[i] * math.factorial(i) / math.factorial(i - n) * t ** (i - n)
        return total

    got = hermite_jerk(d(0, 0), d(1, 0), d(2, 0), d(0, h), d(1, h), d(2, h), h)
    assert got == pytest.approx(d(3, 0), rel=1e-6)


def test_taylor_preview_carries_the_jerk_and_sampled_preview_error_is_small():
    a, w = math.radians(1.0), 2 * math.pi * 16.0
    t = 0.0123

    def sine(t):
        return Reference(a * math.sin(w * t), a * w * math.cos(w * t),
                         -a * w * w * math.sin(w * t), -a * w ** 3 * math.cos(w * t))

    ref = sine(t)
    msg = encode_reference(12_300_000, ref, horizon_ns=1_000_000)
    stamp, back, kind = decode_reference(msg)
    assert (stamp, kind) == (12_300_000, 'full')
    assert (back.r, back.rd, back.rdd) == (ref.r, ref.rd, ref.rdd)
    assert back.rddd == pytest.approx(ref.rddd, rel=1e-9)
    nxt = sine(t + 1e-3)
    msg = encode_reference(12_300_000, ref, preview=(nxt.r, nxt.rd, nxt.rdd))
    _, sampled, _ = decode_reference(msg)
    rel = abs(sampled.rddd - ref.rddd) / (a * w ** 3)
    # O(h^3 w^3) relative error of the sampled preview: measured, and small but not zero
    assert 1e-9 < rel < 1e-2
    bad = encode_reference(0, ref, joint='other')
    assert decode_reference(bad)[2] == 'invalid'
    pos = encode_reference(0, ref, position_only=True)
    assert decode_reference(pos)[2] == 'position'


def test_position_only_estimator_exact_on_cubics():
    dt = 1e-3
    est = PositionOnlyEstimator(dt, window=8)
    c0, c1, c2, c3 = 0.1, 0.5, -2.0, 30.0
    for k in range(20):
        t = k * dt
        out = est.update(c0 + c1 * t + c2 * t * t + c3 * t ** 3)
    assert out.rd == pytest.approx(c1 + 2 * c2 * t + 3 * c3 * t * t, rel=1e-6)
    assert out.rdd == pytest.approx(2 * c2 + 6 * c3 * t, rel=1e-5)
    assert out.rddd == pytest.approx(6 * c3, rel=1e-4)


# -- the stack ----------------------------------------------------------------------------------
def run_stack(tmp_path, name, controller, duration, signal, overrides=None, profile='sine',
              during=None):
    """Run the stack through ``ehservo run``'s machinery with the test as a second reader."""
    from ehservo_ros.cli.run import Experiment, run_experiment
    merged = {'plant_node': {'node.lockstep.wait_subscribers': 2,
                             'node.lockstep.wait_command_subscribers': 2}}
    for node, values in (overrides or {}).items():
        merged[node] = {**merged.get(node, {}), **values}
    exp = Experiment({
        'name': name, 'mode': 'lockstep', 'duration': duration, 'step': 0.001,
        'controller': controller, 'profile': profile, 'signal': signal, 'record': False,
        'timeout': 120, 'overrides': merged})
    watcher = Watcher(transient_local=True)
    helper = threading.Thread(target=during, daemon=True) if during else None
    if helper:
        helper.start()
    try:
        code, summary = run_experiment(exp, tmp_path / name, log=lambda *a: None)
        if helper:
            helper.join(30)
        time.sleep(0.3)
    finally:
        watcher.close()
    assert code == 0, summary
    return watcher, summary


SIGNAL = {'amplitude': math.radians(1.0), 'frequency': 13.0}


@pytest.mark.timeout(240)
@pytest.mark.parametrize('controller', ['pid', 'smc_plus'])
def test_lockstep_deterministic_and_equal_to_offline(tmp_path, controller):
    duration = 0.3
    steps = int(round(duration / 1e-3))
    a, summary_a = run_stack(tmp_path, 'a', controller, duration, SIGNAL)
    b, summary_b = run_stack(tmp_path, 'b', controller, duration, SIGNAL)
    # nothing lost: one state per step (0..steps) and one command per state; on a failure
    # the plant's own counters (resends, missing commands, input counts) say what happened
    for w, summary in ((a, summary_a), (b, summary_b)):
        context = (len(w.states), len(w.commands), summary.get('plant_stats'))
        assert len(w.states) == steps + 1, context
        assert len(w.commands) == steps + 1, context
        assert [ns_from_stamp(m.header.stamp) for m in w.states] == \
            [k * 1_000_000 for k in range(steps + 1)], context

    def rows(w):
        return [(m.position[0], m.velocity[0], m.effort[0]) for m in w.states]

    # bit-identical joint states and commands across two runs
    assert rows(a) == rows(b)
    assert [c.data for c in a.commands] == [c.data for c in b.commands]
    offline = simulate(load_plant_params(PLANT_YAML), controller,
                       make_signal('sine', SIGNAL), duration)
    angle = [m.position[0] for m in a.states[:steps]]
    err = max(abs(x - y) for x, y in zip(angle, offline.angle[0]))
    speed_err = max(abs(m.velocity[0] - y)
                    for m, y in zip(a.states[:steps], offline.speed[0]))
    u_err = max(abs(c.data - y) for c, y in zip(a.commands[:steps], offline.u[0]))
    assert err <= 1e-9, (err, speed_err, u_err)
    # measured: 0 for pid, about 3e-12 rad/s for the SMCs (r''' through the Hermite preview)
    assert speed_err <= 1e-9
    assert u_err <= 1e-8
    # the run did track something: the reference is 1 deg
    assert max(abs(x) for x in angle) > 0.5 * SIGNAL['amplitude']


class EstimatedSignal:
    """A signal seen through a position-only stream (as controller_node estimates it)."""

    def __init__(self, signal, dt):
        self.signal = signal
        self.estimator = PositionOnlyEstimator(dt, 8)

    def evaluate(self, t):
        """Feed the next sample (once per step, in order) and return the estimate."""
        return self.estimator.update(self.signal.evaluate(t).r)


@pytest.mark.timeout(240)
def test_position_only_reference_equals_offline_with_the_same_estimator(tmp_path):
    duration = 0.3
    steps = int(round(duration / 1e-3))
    w, _ = run_stack(tmp_path, 'pos', 'smc_plus', duration, SIGNAL,
                     {'command_node': {'node.position_only': True}})
    assert len(w.states) == steps + 1 and len(w.commands) == steps + 1
    offline = simulate(load_plant_params(PLANT_YAML), 'smc_plus',
                       EstimatedSignal(make_signal('sine', SIGNAL), 1e-3), duration)
    speed_err = max(abs(m.velocity[0] - y)
                    for m, y in zip(w.states[:steps], offline.speed[0]))
    u_err = max(abs(c.data - y) for c, y in zip(w.commands[:steps], offline.u[0]))
    assert speed_err <= 1e-9 and u_err <= 1e-8, (speed_err, u_err)
    # and it differs from the full reference run: the estimate is not the exact jerk
    exact = simulate(load_plant_params(PLANT_YAML), 'smc_plus', make_signal('sine', SIGNAL),
                     duration)
    assert max(abs(c.data - y) for c, y in zip(w.commands[:steps], exact.u[0])) > 1e-3


@pytest.mark.timeout(240)
def test_setpoint_by_topic_moves_the_axis_there(tmp_path):
    from ehservo_ros.cli.setpoint import publish_setpoint
    target, max_speed = 0.3, 1.0
    sent = []
    # the setpoint is published while the stack starts; its publisher's discovery took up to
    # 3.4 s on this machine, and 5 s of plant time now take about 3.5 s of wall time (once
    # the axis never moved: the run ended first), so the plant also waits 4 s more at its
    # start gate
    w, _ = run_stack(tmp_path, 'setpoint', 'smc_plus', 5.0, {},
                     {'command_node': {'setpoint.max_speed': max_speed},
                      'plant_node': {'node.lockstep.start_delay': 4.0}}, profile='setpoint',
                     during=lambda: sent.append(publish_setpoint(target, wait=30.0)))
    assert sent == [1]
    angle = [m.position[0] for m in w.states]
    speed = [m.velocity[0] for m in w.states]
    assert abs(angle[-1] - target) < 1e-3, angle[-1]
    assert abs(speed[-1]) < 0.01
    # the shaped reference keeps the axis within (about) the shaper's speed limit
    assert max(abs(v) for v in speed) < 1.1 * max_speed
    assert max(angle) < target + 5e-3


@pytest.mark.timeout(240)
def test_controller_killed_and_restarted_resumes_lockstep(tmp_path):
    from ehservo_ros.cli.run import Experiment, node_plan
    from ehservo_ros.nodes.procs import NodeProcess, stop_all
    duration = 1.0
    exp = Experiment({'name': 'restart', 'duration': duration, 'controller': 'smc_plus',
                      'profile': 'sine', 'signal': SIGNAL, 'record': False,
                      'overrides': {'plant_node': {'node.lockstep.wait_subscribers': 2,
                                                   'node.lockstep.resend_timeout': 0.5,
                                                   # wait however long the restart takes
                                                   # (coasting: test_faults_lockstep.py)
                                                   'node.lockstep.command_grace': 0.0}}})
    plan = dict(node_plan(exp, tmp_path))
    watcher = Watcher(transient_local=True)
    procs = []
    try:
        controller = NodeProcess('controller_node', plan['controller_node'],
                                 log_dir=tmp_path / 'a')
        procs = [controller, NodeProcess('command_node', plan['command_node'],
                                         log_dir=tmp_path),
                 NodeProcess('plant_node', plan['plant_node'], log_dir=tmp_path)]
        deadline = time.monotonic() + 60
        while len(watcher.states) < 300 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert len(watcher.states) >= 300, procs[2].output()
        controller.proc.kill()
        controller.wait(10)
        time.sleep(1.0)
        stalled = len(watcher.states)
        again = NodeProcess('controller_node', plan['controller_node'], log_dir=tmp_path / 'b')
        procs.append(again)
        assert procs[2].wait(120) == 0, procs[2].output()
        time.sleep(0.3)
    finally:
        codes = stop_all(procs)
        watcher.close()
    stamps = [ns_from_stamp(m.header.stamp) for m in watcher.states]
    steps = int(round(duration / 1e-3))
    # every step once, plus the republished state(s) of the step the dead controller left
    assert sorted(set(stamps)) == [k * 1_000_000 for k in range(steps + 1)]
    assert len(stamps) > len(set(stamps))
    assert stalled < steps
    assert 'republishing' in procs[2].output()
    assert codes['plant_node'] == 0
    # control resumed: the axis tracks the 1 deg sine again at the end
    tail = [m.position[0] for m in watcher.states[-200:]]
    assert max(tail) > 0.8 * SIGNAL['amplitude'] and min(tail) < -0.8 * SIGNAL['amplitude']


@pytest.mark.timeout(240)
def test_following_error_trip_nulls_the_command(tmp_path):
    # a 3 rad jump: the axis (at most ~20 rad/s) stays outside the 5 deg window > 0.1 s
    w, _ = run_stack(tmp_path, 'trip', 'smc_plus', 0.6, {'value': 3.0}, profile='constant')
    log = (tmp_path / 'trip' / 'logs' / 'controller_node.log').read_text()
    assert 'trip following_error' in log
    # latched: after the trip every command is null and the axis stops short of the target
    first = next(i for i, c in enumerate(w.commands) if c.data == 0.0 and i > 10)
    assert all(c.data == 0.0 for c in w.commands[first:])
    assert w.states[-1].position[0] < 3.0 - 0.5
    assert abs(w.states[-1].velocity[0]) < 0.1
