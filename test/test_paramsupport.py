"""ParamBinding: a runtime set is validated in on-set and applied in post-set, all or nothing."""

from dataclasses import dataclass, FrozenInstanceError

from ehservo_ros.core.controllers import ControllerConfig
from ehservo_ros.core.paramspec import param, ParameterError, to_flat
from ehservo_ros.core.plant_params import PlantParams
from ehservo_ros.core.safety import SafetyParams
from ehservo_ros.core.signals import Sine
from ehservo_ros.nodes.command_node import (CommandNode, CommandNodeParams, ProfileParams,
                                            SetpointParams)
from ehservo_ros.nodes.controller_node import ControllerNode
from ehservo_ros.nodes.paramsupport import ParamBinding
from ehservo_ros.nodes.plant_node import PlantNode
import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter


@dataclass(frozen=True)
class _Gains:
    gain: float = param(1.0, 'a gain', low=0.0, high=10.0)


@dataclass(frozen=True)
class _Limits:
    limit: float = param(5.0, 'a limit', low=0.0, high=10.0)
    even: int = param(2, 'an even count', low=0, high=100)


@pytest.fixture
def context():
    """Yield a private rclpy context."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _bindings(node, applied):
    def check_even(new, old):
        if new.even % 2:
            raise ParameterError(f"parameter 'l.even' = {new.even} is not allowed: even")

    gains = ParamBinding(node, _Gains, prefix='g.',
                         on_change=lambda new, old: applied.append(('g', new)))
    limits = ParamBinding(node, _Limits, prefix='l.', check=check_even,
                          on_change=lambda new, old: applied.append(('l', new)))
    return gains, limits


@pytest.mark.parametrize('order', [0, 1])
@pytest.mark.parametrize('bad', [('l.limit', 11.0), ('l.even', 3)])
def test_one_valid_and_one_invalid_parameter_at_once_changes_nothing(context, order, bad):
    node = Node('binding_node', context=context)
    try:
        applied = []
        gains, limits = _bindings(node, applied)
        params = [Parameter('g.gain', value=2.0), Parameter(bad[0], value=bad[1])]
        if order:
            params.reverse()
        result = node.set_parameters_atomically(params)
        assert not result.successful
        assert bad[0] in result.reason
        # nothing took effect: neither the values nor the node's parameters nor a callback
        assert gains.value == _Gains() and limits.value == _Limits()
        assert node.get_parameter('g.gain').value == 1.0
        assert node.get_parameter(bad[0]).value == getattr(_Limits(), bad[0][2:])
        assert applied == []
        # the valid half alone is applied, once, after it was accepted
        assert node.set_parameters_atomically([Parameter('g.gain', value=2.0)]).successful
        assert gains.value.gain == 2.0 and applied == [('g', _Gains(2.0))]
    finally:
        node.destroy_node()


def test_plant_node_refuses_a_half_valid_set_as_a_whole(context):
    node = PlantNode(context=context)
    # a wrong type passes the descriptor's range check and reaches the on-set callbacks, where
    # rclpy calls the safety binding (registered last) before the plant's, which refuses
    try:
        before = node.safety
        inertia = node.plant_params.hydraulics.inertia
        result = node.set_parameters_atomically([
            Parameter('safety.max_speed', value=before.max_speed / 2),
            Parameter('hydraulics.inertia', value='heavy')])
        assert not result.successful and 'hydraulics.inertia' in result.reason
        assert node.safety == before and node.station.trips.params == before
        assert node.plant_params.hydraulics.inertia == inertia
        assert node.get_parameter('safety.max_speed').value == before.max_speed
    finally:
        node.destroy_node()


def _value(node, attr, key):
    value = getattr(node, attr)
    return value if key is None else value[key]


# (node, attribute, dict key, dataclass, runtime set, bad value, what the change must do)
VALUES = [
    (PlantNode, 'plant_params', None, PlantParams, ('hydraulics.inertia', 0.02), 'heavy',
     lambda node, new: node.station.params == new and node.station.sim.params == new),
    (PlantNode, 'safety', None, SafetyParams, ('safety.max_speed', 50.0), -1.0,
     lambda node, new: node.station.trips.params == new),
    (PlantNode, 'cfg', None, None, ('node.stop_time', 2.5), -1.0, lambda node, new: True),
    (ControllerNode, 'config', None, ControllerConfig, ('kind', 'pid'), 'fuzzy',
     lambda node, new: type(node.controller).__name__ == 'PidController'),
    (ControllerNode, 'safety', None, SafetyParams, ('safety.cmd_timeout_steps', 7), -1,
     lambda node, new: node.trips.params == new),
    (CommandNode, 'profile', None, ProfileParams, ('profile', 'step'), 'square',
     lambda node, new: node.restart and node._build()[0] == 'step'),
    (CommandNode, 'setpoint_params', None, SetpointParams, ('setpoint.max_speed', 2.0), 0.0,
     lambda node, new: node._build('setpoint')[1].params.max_speed == 2.0),
    (CommandNode, 'signal_params', 'sine', Sine, ('sine.frequency', 7.0), 0.0,
     lambda node, new: node.restart and node._build()[1] == new),
    (CommandNode, 'cfg', None, CommandNodeParams, ('node.lookahead', 60), -1,
     lambda node, new: True),
]


@pytest.mark.parametrize('factory, attr, key, cls, change, bad, applied', VALUES,
                         ids=[f'{v[0].__name__}.{v[1]}' for v in VALUES])
def test_node_parameters_are_values_replaced_by_an_accepted_set(context, factory, attr, key,
                                                                cls, change, bad, applied):
    node = factory(context=context)
    try:
        before = _value(node, attr, key)
        # a plain frozen value, not a binding
        assert isinstance(before, cls or type(node.cfg)) and not isinstance(before, ParamBinding)
        with pytest.raises(FrozenInstanceError):
            setattr(before, next(iter(before.__dataclass_fields__)), None)
        name, value = change
        refused = node.set_parameters_atomically([Parameter(name, value=bad)])
        assert not refused.successful and _value(node, attr, key) is before
        if isinstance(node, CommandNode):
            node.restart = False  # the start-up build is not what the change must cause
        assert node.set_parameters_atomically([Parameter(name, value=value)]).successful
        after = _value(node, attr, key)
        assert isinstance(after, type(before)) and after is not before
        flat = to_flat(after)
        # the field name without the binding's prefix (hydraulics. is a group of PlantParams)
        field = name.split('.', 1)[1] if name.startswith(('node.', 'safety.', 'setpoint.',
                                                          'sine.')) else name
        assert flat[field] == value
        assert {k: v for k, v in flat.items() if k != field} == \
            {k: v for k, v in to_flat(before).items() if k != field}
        assert applied(node, after)
    finally:
        node.destroy_node()
