"""The lockstep joint states of shipped experiments are bit-identical to the recorded digest."""

import json

from lockstep_digest import digest_experiment, EXPERIMENTS, RECORDED
import pytest


@pytest.mark.timeout(300)
@pytest.mark.parametrize('name', EXPERIMENTS)
def test_lockstep_joint_states_match_the_recorded_digest(tmp_path, name):
    # regenerate after an intended change: see test/lockstep_digest.py
    recorded = json.loads(RECORDED.read_text())
    assert digest_experiment(name, tmp_path) == recorded[name]
