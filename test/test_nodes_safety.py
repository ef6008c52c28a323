"""plant_node under faults: command loss (watchdog), bad commands, latched trips and reset."""

from pathlib import Path

from diagnostic_msgs.msg import DiagnosticStatus
from ehservo_ros.nodes.procs import NodeProcess
import pytest
from rosutil import held, PlantBench
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

ROOT = Path(__file__).resolve().parents[1]
PLANT_YAML = ROOT / 'config' / 'plant.yaml'
pytestmark = pytest.mark.timeout(120)


@pytest.fixture
def bench():
    """Yield a test bench in a private rclpy context: the test commands a real-time plant."""
    yield from held(PlantBench('test_safety'))


def start_plant(tmp_path, *extra):
    return NodeProcess('plant_node', [PLANT_YAML],
                       ['-p', 'node.mode:=realtime', '-p', 'node.diagnostics_period:=0.2',
                        *extra], log_dir=tmp_path)


def test_command_loss_nulls_the_valve_and_is_reported(bench, tmp_path):
    # 0.1 s: longer than this loaded test process's worst gap between commands
    plant = start_plant(tmp_path, '-p', 'safety.cmd_timeout_steps:=100')
    try:
        assert bench.wait_for(lambda: len(bench.states) > 10, 30), plant.output()
        bench.spin(1.0, command=2.0)
        bench.catch_up(2.0)
        moving = bench.states[-1].velocity[0]
        assert moving > 1.0
        assert not any(d[2].get('watchdog_expired') == 'True' for d in bench.diags[-2:])
        # the controller dies: no command any more
        n_diag = len(bench.diags)
        bench.spin(1.5)
        bench.catch_up()
        after = bench.diags[n_diag:]
        assert any(d[2]['watchdog_expired'] == 'True' and d[0] == DiagnosticStatus.WARN
                   for d in after)
        assert int(after[-1][2]['watchdog_expirations']) >= 1
        # the valve is at null: the shaft stops (friction and the closed valve hold it)
        assert abs(bench.states[-1].velocity[0]) < 0.05 * moving
        # commands return: normal operation again
        bench.spin(1.0, command=2.0)
        bench.catch_up(2.0)
        assert bench.states[-1].velocity[0] > 1.0
        assert plant.poll() is None
    finally:
        code = plant.stop()
    assert code == 0, plant.output()


def test_bad_commands_are_rejected_and_state_stays_finite(bench, tmp_path):
    plant = start_plant(tmp_path)
    try:
        assert bench.wait_for(lambda: len(bench.states) > 10, 30), plant.output()
        for value in (float('nan'), float('inf'), -float('inf'), 1e9):
            bench.cmd.publish(Float64(data=value))
            bench.spin(0.05)
        bench.spin(0.6)
        last = bench.diags[-1][2]
        assert int(last['input_non_finite']) == 3
        assert int(last['input_absurd']) == 1
        assert last['fault'] == 'none'
        assert all(abs(v) < 1e3 for m in bench.states[-100:]
                   for v in (m.position[0], m.velocity[0], m.effort[0]))
        assert 'rejected' in plant.output()
        assert plant.poll() is None
    finally:
        code = plant.stop()
    assert code == 0, plant.output()


def test_overspeed_trip_latches_until_reset(bench, tmp_path):
    plant = start_plant(tmp_path, '-p', 'safety.max_speed:=1.0', '-p',
                        'safety.cmd_timeout_steps:=100')
    try:
        assert bench.wait_for(lambda: len(bench.states) > 10, 30), plant.output()
        bench.spin(1.5, command=5.0)
        bench.catch_up(5.0)
        assert any(d[2]['fault'] == 'overspeed' and d[0] == DiagnosticStatus.ERROR
                   for d in bench.diags)
        # latched: valve at null although commands keep coming, the shaft stops
        assert abs(bench.states[-1].velocity[0]) < 0.5
        client = bench.node.create_client(Trigger, '/plant_node/reset_fault')
        assert client.wait_for_service(timeout_sec=10)
        future = client.call_async(Trigger.Request())
        assert bench.wait_for(future.done, 10)
        assert future.result().success and 'overspeed' in future.result().message
        n_diag = len(bench.diags)
        # 0.1 V: about 0.35 rad/s, inside the 1 rad/s limit
        bench.spin(1.0, command=0.1)
        bench.catch_up(0.1)
        assert bench.diags[n_diag:] and bench.diags[-1][2]['fault'] == 'none', plant.output()
        assert bench.states[-1].velocity[0] > 0.1
    finally:
        code = plant.stop()
    assert code == 0, plant.output()
