"""ParamBinding: a runtime set is validated in on-set and applied in post-set, all or nothing."""

from dataclasses import dataclass

from ehservo_ros.core.paramspec import param, ParameterError
from ehservo_ros.nodes.paramsupport import ParamBinding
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
    from ehservo_ros.nodes.plant_node import PlantNode
    node = PlantNode(context=context)
    # a wrong type passes the descriptor's range check and reaches the on-set callbacks, where
    # rclpy calls the safety binding (registered last) before the plant's, which refuses
    try:
        before = node.safety.value
        inertia = node.plant_params.value.hydraulics.inertia
        result = node.set_parameters_atomically([
            Parameter('safety.max_speed', value=before.max_speed / 2),
            Parameter('hydraulics.inertia', value='heavy')])
        assert not result.successful and 'hydraulics.inertia' in result.reason
        assert node.safety.value == before and node.station.trips.params == before
        assert node.plant_params.value.hydraulics.inertia == inertia
        assert node.get_parameter('safety.max_speed').value == before.max_speed
    finally:
        node.destroy_node()
