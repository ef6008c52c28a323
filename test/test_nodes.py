"""Multi-process tests of plant_node: lockstep exactness, parameters, real time, diagnostics."""

import math
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from ehservo_ros.core.plant import PlantSimulator
from ehservo_ros.core.plant_params import load_plant_params
from ehservo_ros.nodes.common import data_qos, ns_from_stamp
from ehservo_ros.nodes.procs import NodeProcess
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rosutil import spin_until
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

pytestmark = pytest.mark.timeout(120)

PLANT_YAML = str(Path(__file__).resolve().parents[1] / 'config' / 'plant.yaml')


def command_of(k):
    """Open-loop test command of step k [V]: deterministic, exercises both directions."""
    return 3.0 * math.sin(0.05 * k) + 0.5


class Driver:
    """The test process as the controller of a lockstep plant (open-loop commands)."""

    def __init__(self, node):
        self.states = []
        self.pub = node.create_publisher(Float64, '/valve_command', data_qos())
        self.sub = node.create_subscription(JointState, '/joint_states', self.on_state,
                                            data_qos())

    def on_state(self, msg):
        k = len(self.states)
        self.states.append((ns_from_stamp(msg.header.stamp), msg.name[0], msg.position[0],
                            msg.velocity[0], msg.effort[0]))
        self.pub.publish(Float64(data=command_of(k)))


def offline(steps):
    """Return the measurements of the same open-loop run with the core simulator."""
    sim = PlantSimulator(load_plant_params(PLANT_YAML, extra_keys=('node',)))
    out = []
    for k in range(steps + 1):
        m = sim.measure()
        out.append((float(m.angle), float(m.speed), float(m.torque)))
        sim.step(command_of(k))
    return out


def test_lockstep_plant_equals_offline_simulator(ros, tmp_path):
    node, executor = ros
    driver = Driver(node)
    steps = 200
    plant = NodeProcess('plant_node', [PLANT_YAML],
                        ['-p', f'node.stop_time:={steps * 1e-3}', '-p',
                         'node.exit_when_done:=true', '-p', 'node.lockstep.start_timeout:=30.0'],
                        log_dir=tmp_path)
    try:
        assert spin_until(executor, lambda: plant.poll() is not None, 60), plant.output()
        spin_until(executor, lambda: len(driver.states) >= steps + 1, 2)
    finally:
        code = plant.stop()
    assert code == 0, plant.output()
    assert len(driver.states) == steps + 1
    stamps = [s[0] for s in driver.states]
    assert stamps == [k * 1_000_000 for k in range(steps + 1)]
    assert {s[1] for s in driver.states} == {'axis'}
    expected = offline(steps)
    got = [s[2:] for s in driver.states]
    # bit-identical: the node adds nothing to the core's arithmetic
    assert got == expected
    assert max(abs(s[2]) for s in driver.states) > 1e-3


def _param_value(value):
    if isinstance(value, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    if isinstance(value, str):
        return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)


def call(executor, client, request, timeout=10.0, attempts=3):
    """
    Call a service and spin until the answer arrives; ask again when none came.

    A server drops its response when the client's response reader has not matched it
    within 100 ms (rmw_fastrtps#390, #467), which a loaded machine's discovery can
    exceed although ``wait_for_service`` returned: once in a full run here. The calls
    made with it are idempotent (parameter sets and gets).
    """
    assert client.wait_for_service(timeout_sec=timeout)
    for _ in range(attempts):
        future = client.call_async(request)
        if spin_until(executor, future.done, timeout / attempts * 2):
            return future.result()
        client.remove_pending_request(future)
    raise AssertionError(f'no answer from {client.service_name} in {attempts} calls')


def test_runtime_parameter_set_and_refusal(ros, tmp_path):
    node, executor = ros
    diags = []
    node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, data_qos())
    plant = NodeProcess('plant_node', [PLANT_YAML],
                        ['-p', 'node.mode:=realtime', '-p', 'node.diagnostics_period:=0.2'],
                        log_dir=tmp_path)
    try:
        setp = node.create_client(SetParameters, '/plant_node/set_parameters')
        getp = node.create_client(GetParameters, '/plant_node/get_parameters')
        req = SetParameters.Request(parameters=[
            Parameter(name='load.constant', value=_param_value(40.0))])
        res = call(executor, setp, req)
        assert res.results[0].successful, res.results[0].reason
        bad = SetParameters.Request(parameters=[
            Parameter(name='hydraulics.inertia', value=_param_value(-2.0))])
        res = call(executor, setp, bad)
        assert not res.results[0].successful
        assert 'hydraulics.inertia' in res.results[0].reason
        assert '-2' in res.results[0].reason
        wrong = SetParameters.Request(parameters=[
            Parameter(name='hydraulics.inertia', value=_param_value('heavy'))])
        assert not call(executor, setp, wrong).results[0].successful
        ro = SetParameters.Request(parameters=[
            Parameter(name='integrator.step', value=_param_value(0.002))])
        assert not call(executor, setp, ro).results[0].successful
        got = call(executor, getp, GetParameters.Request(
            names=['hydraulics.inertia', 'load.constant', 'integrator.step']))
        assert [v.double_value for v in got.values] == [2.9955, 40.0, 0.001]
        # the load torque takes effect: with no command the shaft turns backwards
        states = []
        node.create_subscription(JointState, '/joint_states', states.append, data_qos())
        assert spin_until(executor, lambda: len(states) > 300, 20)
        assert states[-1].velocity[0] < 0.0
        assert states[-1].position[0] < states[0].position[0]
        assert spin_until(executor, lambda: len(diags) >= 2, 10)
        assert plant.poll() is None
    finally:
        code = plant.stop()
    assert code == 0, plant.output()


def test_invalid_parameter_file_fails_fast(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('plant_node:\n  ros__parameters:\n    hydraulics:\n      bulk_modulus: -7\n')
    plant = NodeProcess('plant_node', [PLANT_YAML, bad], log_dir=tmp_path)
    code = plant.wait(30)
    out = plant.output()
    assert code == 2, out
    assert 'hydraulics.bulk_modulus' in out and '-7' in out and '0 < value' in out
    assert 'Traceback' not in out


def test_realtime_reports_statistics(ros, tmp_path):
    node, executor = ros
    diags = []
    node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, data_qos())
    states = []

    pub = node.create_publisher(Float64, '/valve_command', data_qos())

    def echo(msg):
        states.append(msg)
        pub.publish(Float64(data=0.0))

    # the diagnostics subscription before the state subscription, and the plant waits for the
    # state subscription and the command publisher before its first step: this process's
    # endpoints are announced in the order they were created, so the plant has matched the
    # diagnostics reader too when it starts. Started at once (the default), the plant ran its
    # 3 s before a slow test process was matched, and not one diagnostics message came
    node.create_subscription(JointState, '/joint_states', echo, data_qos())
    plant = NodeProcess('plant_node', [PLANT_YAML],
                        ['-p', 'node.mode:=realtime', '-p', 'node.diagnostics_period:=0.5',
                         '-p', 'node.stop_time:=3.0', '-p', 'node.exit_when_done:=true',
                         '-p', 'node.sched_priority:=20',
                         '-p', 'node.realtime_wait_subscribers:=1'],
                        log_dir=tmp_path)
    try:
        assert spin_until(executor, lambda: plant.poll() is not None, 30), plant.output()
        spin_until(executor, lambda: False, 0.3)
    finally:
        code = plant.stop()
    assert code == 0, plant.output()
    assert diags
    values = {kv.key: kv.value for kv in diags[-1].status[0].values}
    assert diags[-1].status[0].name == 'ehservo/plant_node'
    for key in ('steps', 'missed_deadlines', 'period_jitter_us', 'compute_mean_us',
                'latency_p50_us', 'latency_p99_us', 'stale_inputs', 'commands_lost',
                'commands_unpaired', 'states_dropped'):
        assert key in values
    # 3 s of plant time: 3000 steps, and one state per tick; a tick more than a period late
    # first steps the periods it left out (plant time keeps the wall clock), so the ticks
    # and those catch-up steps add up to the 3001 states of steps 0..3000
    assert int(values['step']) == 3000
    assert int(values['steps']) + int(values['caught_up_steps']) == 3001, values
    assert len(states) == int(values['steps'])
    # the priority is applied, or the node says why not and runs on (exit code 0 above)
    out = plant.output()
    assert 'SCHED_FIFO priority 20 on every thread' in out or 'not permitted' in out, out
    assert math.isfinite(float(values['latency_p50_us']))
    # wall-clock stamps, strictly increasing
    stamps = [ns_from_stamp(m.header.stamp) for m in states]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
