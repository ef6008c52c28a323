"""Trips through plant_node: overpressure, a diverging and a non-finite state, each latched."""

import math
from pathlib import Path
import time

from diagnostic_msgs.msg import DiagnosticStatus
from ehservo_ros.core.plant_model import OMEGA
from ehservo_ros.nodes.plant_node import PlantNode
from ehservo_ros.nodes.procs import NodeProcess
import pytest
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rosutil import held, PlantBench
from std_srvs.srv import Trigger

ROOT = Path(__file__).resolve().parents[1]
PLANT_YAML = ROOT / 'config' / 'plant.yaml'
pytestmark = pytest.mark.timeout(120)


@pytest.fixture
def bench():
    """Yield the answering test controller: one command ``bench.u`` per joint state."""
    yield from held(PlantBench('test_trips', answer=True, period=0.01))


def start_plant(tmp_path, *extra):
    return NodeProcess('plant_node', [PLANT_YAML],
                       ['-p', 'node.diagnostics_period:=0.1', *extra], log_dir=tmp_path)


def test_overpressure_trip_latches_valve_null_until_reset(bench, tmp_path):
    plant = start_plant(tmp_path, '-p', 'safety.max_pressure:=3.0e6')
    try:
        bench.u = 3.0     # accelerating the 3 kg*m^2 inertia needs more than 3 MPa
        bench.wait_for(lambda: bench.fault() == 'overpressure', 60, 'the overpressure trip')
        level, message, values = bench.diags[-1]
        assert level == DiagnosticStatus.ERROR and 'max_pressure' in message
        # latched: commands keep coming but the valve is at null, the shaft stops
        n = len(bench.states)
        bench.wait_for(lambda: len(bench.states) > n + 1500, 60, '1.5 s more')
        assert abs(bench.states[-1].velocity[0]) < 0.05
        assert bench.fault() == 'overpressure'
        bench.u = 0.05
        res = bench.call(Trigger, '/plant_node/reset_fault', Trigger.Request())
        assert res.success and 'overpressure' in res.message
        n = len(bench.diags)
        bench.wait_for(lambda: len(bench.diags) > n + 2, 20, 'diagnostics after the reset')
        assert bench.fault() == 'none' and bench.diags[-1][0] == DiagnosticStatus.OK
        assert 'trip overpressure' in plant.output() and plant.poll() is None
    finally:
        code = plant.stop()
    assert code == 0, plant.output()


def test_diverging_state_trips_and_what_is_published_stays_finite(bench, tmp_path):
    plant = start_plant(tmp_path)
    try:
        bench.u = 0.5
        bench.wait_for(lambda: len(bench.states) > 300, 60, '300 steps')
        assert bench.states[-1].velocity[0] > 0.5
        # a runtime set that passes validation but makes the model unstable (negative
        # viscous friction beyond what the inertia damps): the simulation diverges
        req = SetParameters.Request(
            parameters=[Parameter('friction.k6', value=-1.0e4).to_parameter_msg()])
        res = bench.call(SetParameters, '/plant_node/set_parameters', req)
        assert res.results[0].successful
        n = len(bench.states)
        bench.wait_for(lambda: bench.fault() == 'diverging_state', 30, 'the divergence trip')
        bench.wait_for(lambda: len(bench.states) > n + 500, 30, '500 more steps')
        after = bench.states[n:]
        assert all(math.isfinite(v) and abs(v) < 1e3 for m in after
                   for v in (m.position[0], m.velocity[0], m.effort[0]))
        assert bench.diags[-1][0] == DiagnosticStatus.ERROR
        assert bench.diags[-1][2]['finite_state'] == 'True'
        assert plant.poll() is None and 'Traceback' not in plant.output()
    finally:
        code = plant.stop()
    assert code == 0, plant.output()


def test_non_finite_state_trips_in_process(tmp_path):
    # a NaN in the state (a bit flip, a broken model): injected into a real PlantNode
    context = rclpy.Context()
    rclpy.init(context=context)
    node = PlantNode(context=context, cli_args=['--ros-args', '--params-file', str(PLANT_YAML)],
                     parameter_overrides=[Parameter('node.mode', value='realtime')])
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        deadline = time.monotonic() + 10
        while node.station.k < 20 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        assert node.station.k >= 20 and not node.station.trips.tripped
        node.station.sim.x[OMEGA] = float('nan')
        k = node.station.k
        while node.station.k < k + 20 and time.monotonic() < deadline + 10:
            executor.spin_once(timeout_sec=0.01)
        station = node.station
        assert station.trips.fault is not None and station.trips.fault.kind == 'non_finite_state'
        assert all(math.isfinite(float(v)) for v in node.station.sim.x.ravel())
        meas = node.station.measure()
        assert math.isfinite(meas.angle) and math.isfinite(meas.speed)
        resp = node._on_reset_fault(Trigger.Request(), Trigger.Response())
        assert resp.success and 'non_finite_state' in resp.message
        assert not station.trips.tripped
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
