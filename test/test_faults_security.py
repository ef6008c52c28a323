"""Security options of ``ehservo run``: SROS2 enclaves per node, loopback by default."""

from ehservo_ros.cli.run import Experiment
from ehservo_ros.core.paramspec import ParameterError
from ehservo_ros.rosenv import child_env
import pytest


def keystore(tmp_path, nodes=('plant_node', 'controller_node', 'command_node',
                              'recorder_node')):
    for node in nodes:
        (tmp_path / 'ks' / 'enclaves' / 'ehservo_ros' / node).mkdir(parents=True)
    return tmp_path / 'ks'


def test_no_security_by_default_and_loopback_discovery(monkeypatch):
    monkeypatch.delenv('ROS_AUTOMATIC_DISCOVERY_RANGE', raising=False)
    exp = Experiment({'name': 'x'})
    assert exp.security is None and exp.security_for('plant_node') == ([], {})
    assert child_env()['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


def test_each_node_gets_its_enclave_and_the_security_environment(tmp_path):
    ks = keystore(tmp_path)
    exp = Experiment({'name': 'x', 'security': {'keystore': str(ks)}})
    args, env = exp.security_for('controller_node')
    assert args == ['--enclave', '/ehservo_ros/controller_node']
    assert env == {'ROS_SECURITY_KEYSTORE': str(ks.resolve()), 'ROS_SECURITY_ENABLE': 'true',
                   'ROS_SECURITY_STRATEGY': 'Enforce'}


@pytest.mark.parametrize('security, name', [
    ({'keystore': '/nonexistent'}, 'experiment.security.keystore'),
    ({'keystore': 'KS', 'strategy': 'Maybe'}, 'experiment.security.strategy'),
    ({'keystore': 'KS', 'enclave_root': 'relative'}, 'experiment.security.enclave_root'),
    ({'keystore': 'KS', 'password': 'x'}, 'experiment.security'),
])
def test_bad_security_options_are_clear_errors(security, name, tmp_path):
    ks = keystore(tmp_path)
    security = {k: (str(ks) if v == 'KS' else v) for k, v in security.items()}
    with pytest.raises(ParameterError, match=name.replace('.', r'\.')):
        Experiment({'name': 'x', 'security': security})


def test_missing_enclave_names_the_command_that_makes_it(tmp_path):
    ks = keystore(tmp_path, nodes=('plant_node',))
    exp = Experiment({'name': 'x', 'security': {'keystore': str(ks)}})
    assert exp.security_for('plant_node')[0] == ['--enclave', '/ehservo_ros/plant_node']
    with pytest.raises(ParameterError, match='create_enclave .* /ehservo_ros/command_node'):
        exp.security_for('command_node')
