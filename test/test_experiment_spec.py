"""The experiment format: a validated spec sharing the nodes' lists of modes and controllers."""

from pathlib import Path

from ehservo_ros.cli.run import Experiment, load_experiment
from ehservo_ros.core.controllers import CONTROLLERS
from ehservo_ros.core.experiment import ExperimentSpec, MODES, PROFILES
from ehservo_ros.core.paramspec import flat_specs, ParameterError
from ehservo_ros.nodes.command_node import ProfileParams
from ehservo_ros.nodes.common import MODES as NODE_MODES
import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_the_spec_uses_the_lists_the_nodes_use():
    specs = {name: spec for name, _, spec in flat_specs(ExperimentSpec)}
    assert specs['mode'].choices == MODES and NODE_MODES is MODES
    assert specs['controller'].choices == ('',) + CONTROLLERS
    profile = {name: spec for name, _, spec in flat_specs(ProfileParams)}['profile']
    assert specs['profile'].choices == ('',) + PROFILES == ('',) + profile.choices


@pytest.mark.parametrize('path', sorted((ROOT / 'config' / 'experiments').glob('*.yaml')),
                         ids=lambda p: p.stem)
def test_every_shipped_experiment_is_valid(path):
    exp = load_experiment(path)
    assert exp.name == path.stem and exp.controller in CONTROLLERS
    assert exp.profile in PROFILES and exp.mode in MODES


@pytest.mark.parametrize('data, words', [
    ({'controller': 'lqr'}, "'experiment.controller' = 'lqr' is not allowed"),
    ({'profile': 'square'}, "'experiment.profile' = 'square' is not allowed"),
    ({'mode': 'fast'}, "'experiment.mode' = 'fast' is not allowed: one of 'lockstep'"),
    ({'duration': 0}, "'experiment.duration' = 0.0 is out of range: allowed finite, 0 <"),
    ({'step': 'fast'}, "'experiment.step' = 'fast' must be a number"),
    ({'record': 'yes'}, "'experiment.record' = 'yes' must be true or false"),
    ({'durration': 1}, "unknown experiment key 'durration'"),
])
def test_a_bad_experiment_names_key_value_and_what_is_allowed(data, words):
    with pytest.raises(ParameterError, match=words.replace('(', r'\(')):
        Experiment(data)
