"""
Declare, validate and update ROS parameters from a validated parameter dataclass.

A node calls :class:`ParamBinding` once per parameter dataclass it owns (the plant's
``PlantParams``, its own node-level dataclass, a controller configuration, ...):

* every field of the dataclass (:func:`~ehservo_ros.core.paramspec.flat_specs`) is declared
  with a ``ParameterDescriptor`` built from its ``Spec``: the description with its unit and
  allowed values, a ``FloatingPointRange``/``IntegerRange`` when both bounds are finite, and
  ``read_only`` where a change at run time makes no sense;
* the values given by ``--params-file`` are read back and the dataclass is built and validated;
  a bad value raises :class:`~ehservo_ros.core.paramspec.ParameterError` naming the
  parameter, the value and the allowed range (the node's ``main`` turns it into a one-line
  fatal error and a non-zero exit);
* a set at run time is validated with the same dataclass in the on-set callback; an invalid
  one is refused with the reason and the node keeps its old value. ``check(new, old)`` may
  refuse a valid value too by raising ``ParameterError`` (e.g. a controller that cannot be
  rebuilt). Nothing is applied there: rclpy calls every on-set callback of a node in turn and
  stops at the first refusal, so a binding that applied its part in on-set would leave a
  refused set half done. The accepted set is applied in the post-set callback (the pattern of
  ros2/demos ``demo_nodes_py/parameters/set_parameters_callback.py``): :attr:`value` is
  replaced, then ``on_change(new, old)`` runs.

Values of float parameters may be given as integers in YAML (``inertia: 3``): parameters are
declared with dynamic typing and converted by the dataclass, which also refuses a wrong type
with a clear message.
"""

from dataclasses import is_dataclass
import math

from ehservo_ros.core.paramspec import flat_specs, from_mapping, ParameterError, to_flat
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterAlreadyDeclaredException)
from rclpy.parameter import Parameter

__all__ = ['ParamBinding', 'descriptor_for', 'check_unknown_overrides', 'ROS_BUILTIN_PARAMS']

# Parameters rclpy or rcl declare themselves; never reported as unknown.
ROS_BUILTIN_PARAMS = ('use_sim_time', 'start_type_description_service')

_INT_MAX = 2 ** 63 - 1


def _ros_type(default, spec=None):
    """Return the ParameterType of a default value (of its items' type for an empty list)."""
    if isinstance(default, bool):
        return ParameterType.PARAMETER_BOOL
    if isinstance(default, int):
        return ParameterType.PARAMETER_INTEGER
    if isinstance(default, float):
        return ParameterType.PARAMETER_DOUBLE
    if isinstance(default, str):
        return ParameterType.PARAMETER_STRING
    if isinstance(default, (list, tuple)) and (default or getattr(spec, 'item', None)):
        item = type(default[0]) if default else spec.item
        return {bool: ParameterType.PARAMETER_BOOL_ARRAY,
                int: ParameterType.PARAMETER_INTEGER_ARRAY,
                float: ParameterType.PARAMETER_DOUBLE_ARRAY,
                str: ParameterType.PARAMETER_STRING_ARRAY}.get(item,
                                                               ParameterType.PARAMETER_NOT_SET)
    return ParameterType.PARAMETER_NOT_SET


def _typed_empty(default, spec):
    """
    Tell whether a field is an empty list of strings or bools, declared statically typed.

    rclpy types an empty default as a byte array; declaring the array type instead keeps
    ``ros2 param describe`` right and refuses an item of another type. Numeric lists stay
    dynamically typed, so that YAML integers may stand for floats.
    """
    return (isinstance(default, (list, tuple)) and not default
            and getattr(spec, 'item', None) in (str, bool))


def descriptor_for(name, default, spec, *, read_only=False):
    """
    Return the ``ParameterDescriptor`` of one dataclass field.

    Parameters
    ----------
    name : str
        Dotted ROS parameter name.
    default : object
        The field's default (gives the parameter type).
    spec : ehservo_ros.core.paramspec.Spec
        Description, unit and range of the field.
    read_only : bool
        Refuse any change after start-up.

    """
    text = isinstance(default, str) or (isinstance(default, (list, tuple))
                                        and getattr(spec, 'item', None) is str)
    numeric = not (text or isinstance(default, bool))
    desc = ParameterDescriptor(
        name=name, type=_ros_type(default, spec),
        description=f'{spec.description} [{spec.unit}]',
        additional_constraints=spec.allowed() if numeric or spec.choices else '',
        read_only=bool(read_only), dynamic_typing=not _typed_empty(default, spec))
    both = spec.low is not None and spec.high is not None
    if both and isinstance(default, float) and not isinstance(default, bool):
        if math.isfinite(spec.low) and math.isfinite(spec.high):
            desc.floating_point_range = [FloatingPointRange(
                from_value=float(spec.low), to_value=float(spec.high), step=0.0)]
    elif both and isinstance(default, int) and not isinstance(default, bool):
        low, high = int(math.ceil(spec.low)), int(math.floor(spec.high))
        if -_INT_MAX <= low <= high <= _INT_MAX:
            desc.integer_range = [IntegerRange(from_value=low, to_value=high, step=1)]
    return desc


class ParamBinding:
    """
    The ROS parameters of one validated parameter dataclass, kept valid for a node's life.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that declares the parameters.
    cls : type
        A dataclass made with :func:`~ehservo_ros.core.paramspec.param` and ``nested``.
    prefix : str
        Prefix of the ROS parameter names (``'node.'`` gives ``node.mode``); ``''`` for none.
    read_only : bool or iterable of str
        ``True`` for all, or the dotted field names (without prefix) that cannot change at run
        time; a name ending in ``.`` marks a whole group.
    check : callable, optional
        ``check(new, old)`` in the on-set callback, after the dataclass validated a runtime
        set; raise ``ParameterError`` to refuse it. It must not change anything.
    on_change : callable, optional
        ``on_change(new, old)`` in the post-set callback, once the whole set was accepted by
        every callback of the node; it applies the change and must not fail.
    base : object, optional
        An instance whose values replace the dataclass defaults as declared defaults (e.g. the
        configuration read from a parameter file the node was pointed at).

    Attributes
    ----------
    value : object
        The current validated dataclass instance.

    """

    def __init__(self, node, cls, *, prefix='', read_only=(), check=None, on_change=None,
                 base=None):
        if not is_dataclass(cls):
            raise TypeError(f'{cls!r} is not a parameter dataclass')
        self.node = node
        self.cls = cls
        self.prefix = prefix
        self.check = check
        self.on_change = on_change
        self._all_read_only = read_only is True
        self._read_only = () if read_only is True else tuple(read_only)
        defaults = to_flat(base) if base is not None else {}
        self.names = {}
        values = {}
        for name, default, spec in flat_specs(cls):
            default = defaults.get(name, default)
            full = prefix + name
            desc = descriptor_for(full, default, spec, read_only=self._is_read_only(name))
            try:
                if _typed_empty(default, spec):
                    param = node.declare_parameter(full, Parameter.Type(desc.type), desc)
                else:
                    param = node.declare_parameter(full, default, desc)
            except InvalidParameterValueException as exc:
                value = node._parameter_overrides.get(full)
                value = value.value if value is not None else '?'
                raise ParameterError(
                    f'parameter {full!r} = {value!r} is out of range: allowed '
                    f'{spec.allowed()}') from exc
            except InvalidParameterTypeException as exc:
                raise ParameterError(f'parameter {full!r} has the wrong type: {exc}') from exc
            except ParameterAlreadyDeclaredException:
                param = node.get_parameter(full)
            self.names[full] = name
            value = param.value
            if value is None and isinstance(default, (list, tuple)):
                value = ()  # a typed empty list not set, or `-p name:=[]` (untyped)
            values[name] = value
        self.value = from_mapping(cls, values, prefix=prefix)
        node.add_on_set_parameters_callback(self._on_set)
        node.add_post_set_parameters_callback(self._post_set)

    def _is_read_only(self, name):
        if self._all_read_only:
            return True
        return any(name == r or (r.endswith('.') and name.startswith(r))
                   for r in self._read_only)

    def _validated(self, params):
        """Return the dataclass a set of parameters makes, or None if none is ours."""
        mine = {self.names[p.name]: p.value for p in params if p.name in self.names}
        if not mine:
            return None
        flat = to_flat(self.value)
        flat.update(mine)
        return from_mapping(self.cls, flat, prefix=self.prefix)

    def _on_set(self, params):
        """Validate a runtime set of our parameters; refuse it with the reason if invalid."""
        try:
            new = self._validated(params)
            if new is not None and self.check is not None:
                self.check(new, self.value)
        except ParameterError as exc:
            self.node.get_logger().warning(f'refused parameter set: {exc}')
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _post_set(self, params):
        """Apply a set every on-set callback accepted (validated again: the same result)."""
        new = self._validated(params)
        if new is None:
            return
        old, self.value = self.value, new
        if self.on_change is not None:
            self.on_change(new, old)


def check_unknown_overrides(node, bindings, extra=()):
    """
    Raise ``ParameterError`` for a parameter-file value that no binding declared (a typo).

    Parameters
    ----------
    node : rclpy.node.Node
        The node whose ``--params-file`` overrides are checked.
    bindings : iterable of ParamBinding
        Everything the node declared from dataclasses.
    extra : iterable of str
        Other parameter names the node declares by hand.

    """
    known = set(ROS_BUILTIN_PARAMS) | set(extra)
    for binding in bindings:
        known |= set(binding.names)
    for name in sorted(node._parameter_overrides):
        if name in known or name.startswith('qos_overrides.'):
            continue
        close = sorted(k for k in known if k.split('.')[-1] == name.split('.')[-1])
        hint = f' (did you mean {close[0]!r}?)' if close else ''
        raise ParameterError(f'unknown parameter {name!r} for node {node.get_name()!r}{hint}')
