"""Every recorded run checks its bag is complete; late recorder or controller lose nothing."""

import json
import math
import time

from ehservo_ros.cli.run import (check_completeness, Experiment, NODE_CONTROLLER, node_plan,
                                 NODE_PLANT, NODE_RECORDER, stats_path)
from ehservo_ros.nodes.procs import NodeProcess, stop_all
import pytest

DURATION = 0.3
STEPS = int(round(DURATION / 0.001))


def _experiment():
    return Experiment({'name': 'late', 'mode': 'lockstep', 'duration': DURATION,
                       'step': 0.001, 'controller': 'pid', 'profile': 'sine',
                       'signal': {'amplitude': math.radians(1.0), 'frequency': 13.0},
                       'record': True, 'timeout': 120})


def _run_with_late(tmp_path, late, delay=2.0):
    """Start every node, ``late`` ``delay`` s after the others; return the run folder."""
    out = tmp_path / f'late_{late}'
    plan = dict(node_plan(_experiment(), out))
    procs = [NodeProcess(node, files, log_dir=out / 'logs')
             for node, files in plan.items() if node != late]
    try:
        time.sleep(delay)
        # the plant holds step 0 back: nothing has been published beyond the first state
        plant = next(p for p in procs if p.node == NODE_PLANT)
        assert plant.poll() is None
        procs.append(NodeProcess(late, plan[late], log_dir=out / 'logs'))
        assert plant.wait(90) == 0, plant.output()
        time.sleep(0.5)
    finally:
        codes = stop_all([p for p in procs if p.node != NODE_RECORDER])
        time.sleep(0.3)
        codes.update(stop_all([p for p in procs if p.node == NODE_RECORDER]))
    assert all(c == 0 for c in codes.values()), codes
    return out


@pytest.mark.timeout(240)
@pytest.mark.parametrize('late', [NODE_RECORDER, NODE_CONTROLLER])
def test_a_node_started_last_still_gives_a_complete_bag(tmp_path, late):
    out = _run_with_late(tmp_path, late)
    rows, problems = check_completeness(out, out / 'bag', 'lockstep')
    assert problems == []
    # a state unanswered for node.lockstep.resend_timeout (1 s) is published again: with
    # the controller 2 s late the plant resent state 0 in one run of a fresh clone's CI
    # (2026-12-23), and the bag held that copy too
    resends = json.loads(stats_path(out, NODE_PLANT).read_text())['resends']
    states = STEPS + 1 + resends
    assert rows['/joint_states'] == {'published': states, 'recorded': states}
    assert rows['/valve_command'] == {'published': STEPS + 1, 'recorded': STEPS + 1}
    assert rows['/reference']['recorded'] == rows['/reference']['published'] > STEPS
    assert rows['/clock']['recorded'] == rows['/clock']['published'] > 0
    if late == NODE_RECORDER:
        # a short topic is found and named with both counts
        path = stats_path(out, NODE_CONTROLLER)
        stats = json.loads(path.read_text())
        stats['published']['/valve_command'] += 1
        path.write_text(json.dumps(stats))
        _, problems = check_completeness(out, out / 'bag', 'lockstep')
        assert problems == [f'/valve_command: {STEPS + 1} of {STEPS + 2} published messages '
                            'in the bag']
        path.unlink()
        _, problems = check_completeness(out, out / 'bag', 'lockstep')
        assert problems == ['/valve_command: controller_node reported no count of its '
                            'messages']
