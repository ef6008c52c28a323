"""List parameters in paramspec and ParamBinding; recorder and replay YAML equal their defaults."""

from dataclasses import dataclass, fields
from pathlib import Path

from ehservo_ros.core.paramspec import (flat_specs, from_mapping, load_params,
                                        load_ros_parameters, param, ParameterError)
from ehservo_ros.nodes.paramsupport import ParamBinding
from ehservo_ros.nodes.recorder_node import DEFAULT_TOPICS, RecorderConfig
from ehservo_ros.nodes.replay_node import ReplayConfig
import pytest
from rcl_interfaces.msg import ParameterType
import rclpy
from rclpy.node import Node

CONFIG = Path(__file__).resolve().parents[1] / 'config'


@dataclass
class _Lists:
    names: tuple = param((), "names ('' ignored)", item=str, drop_empty=True)
    keep: tuple = param((), "kept as given, '' included", item=str)
    gains: tuple = param([1.0, 2.0], 'gains', low=0.0)
    modes: tuple = param(('a',), 'modes', choices=('a', 'b'))


def test_list_fields_coerce_items_and_drop_empty_strings():
    assert _Lists().gains == (1.0, 2.0)  # a list default is stored as a tuple
    specs = {name: spec for name, _, spec in flat_specs(_Lists)}
    assert specs['gains'].item is float and specs['names'].item is str
    got = from_mapping(_Lists, {'names': ['', 'x', ''], 'keep': ['', 'y'], 'gains': [1, 3]})
    assert got.names == ('x',) and got.keep == ('', 'y')
    assert got.gains == (1.0, 3.0) and all(isinstance(g, float) for g in got.gains)
    assert from_mapping(_Lists, {'names': ['']}).names == ()
    with pytest.raises(ParameterError, match=r"'names' = 3 must be a string"):
        from_mapping(_Lists, {'names': ['a', 3]})
    with pytest.raises(ParameterError, match=r"'gains' = -1.0 is out of range"):
        from_mapping(_Lists, {'gains': [1.0, -1.0]})
    with pytest.raises(ParameterError, match=r"'modes' = 'c' is not allowed: one of 'a', 'b'"):
        from_mapping(_Lists, {'modes': ['a', 'c']})
    with pytest.raises(ParameterError, match="'names' = 'x' must be a list"):
        from_mapping(_Lists, {'names': 'x'})


@pytest.fixture
def make_node():
    """Return ``make(*ros_args)``: a node in a private context with those --ros-args."""
    made = []

    def make(*ros_args):
        context = rclpy.Context()
        rclpy.init(args=['x', '--ros-args', *ros_args], context=context)
        node = Node('lists_node', context=context)
        made.append((node, context))
        return node

    yield make
    for node, context in made:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_binding_declares_empty_string_lists_and_reads_them_back(make_node):
    node = make_node()
    binding = ParamBinding(node, _Lists, read_only=True)
    assert binding.value == _Lists()
    desc = node.describe_parameter('names')
    assert desc.type == ParameterType.PARAMETER_STRING_ARRAY and desc.read_only
    assert "names ('' ignored)" in desc.description and desc.additional_constraints == ''
    assert node.describe_parameter('gains').type == ParameterType.PARAMETER_DOUBLE_ARRAY

    node = make_node('-p', "names:=['', a, b]", '-p', "keep:=['']", '-p', 'gains:=[1, 2]')
    value = ParamBinding(node, _Lists).value
    assert value.names == ('a', 'b') and value.keep == ('',) and value.gains == (1.0, 2.0)

    # `-p name:=[]` arrives untyped (PARAMETER_NOT_SET): it means an empty list
    node = make_node('-p', 'names:=[]', '-p', 'keep:=[]')
    value = ParamBinding(node, _Lists).value
    assert value.names == () and value.keep == ()


def test_binding_refuses_a_bad_list_item_with_a_clear_error(make_node):
    node = make_node('-p', 'modes:=[a, z]')
    with pytest.raises(ParameterError, match="'modes' = 'z' is not allowed"):
        ParamBinding(node, _Lists)
    node = make_node('-p', 'names:=[1, 2]')
    with pytest.raises(ParameterError, match="'names' has the wrong type"):
        ParamBinding(node, _Lists)
    # `[]` for a list whose default is not empty means none, not the default
    node = make_node('-p', 'modes:=[]')
    assert ParamBinding(node, _Lists).value.modes == ()


def test_recorder_yaml_equals_the_defaults():
    loaded = load_params(RecorderConfig, CONFIG / 'recorder.yaml', 'recorder_node',
                         extra_keys=('use_sim_time',))
    default = from_mapping(RecorderConfig)
    # the YAML spells the stack's types out; the default () means the same types
    assert loaded.types == tuple(DEFAULT_TOPICS.values())
    assert loaded.topic_types() == default.topic_types()
    for f in fields(RecorderConfig):
        if f.name != 'types':
            assert getattr(loaded, f.name) == getattr(default, f.name), f.name


def test_replay_yaml_equals_the_defaults():
    raw = load_ros_parameters(CONFIG / 'replay.yaml', 'replay_node')
    assert raw.pop('bag') == ''  # required: the node refuses to start without one
    with pytest.raises(ParameterError, match="'bag' = '' is not allowed"):
        from_mapping(ReplayConfig, raw)
    loaded = from_mapping(ReplayConfig, {**raw, 'bag': 'b'})
    assert loaded == from_mapping(ReplayConfig, {'bag': 'b'})


@pytest.mark.parametrize('cls, mapping, words', [
    (RecorderConfig, {'topics': ['/a', '/a']}, ['topics', 'each topic once']),
    (RecorderConfig, {'topics': ['joint_states']}, ['topics', 'absolute topic names']),
    (RecorderConfig, {'topics': ['']}, ['topics', 'at least one topic']),
    (RecorderConfig, {'types': ['std_msgs/msg/Float64']}, ['types', 'one type per topic']),
    (RecorderConfig, {'bag_name': 'a/b'}, ['bag_name', 'plain folder name']),
    (RecorderConfig, {'chunk_size': 10}, ['chunk_size', '1024 <= value <= 6.71089e+07']),
    (RecorderConfig, {'take_mode': 'push'}, ['take_mode', "'poll', 'callback'"]),
    (ReplayConfig, {'bag': 'b', 'rate': 0.0}, ['rate', '0.001 <= value <= 1000']),
    (ReplayConfig, {'bag': 'b', 'qos_depth': 0}, ['qos_depth', '1 <= value <= 100000']),
])
def test_recorder_and_replay_configs_refuse_bad_values(cls, mapping, words):
    with pytest.raises(ParameterError) as info:
        from_mapping(cls, mapping)
    for word in words:
        assert word in str(info.value)
