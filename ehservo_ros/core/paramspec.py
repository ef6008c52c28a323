"""
Validated parameter dataclasses: the one source of truth for every tunable number.

A parameter is a dataclass field made with :func:`param`, which records its description,
unit and allowed range. The same record serves three readers:

* :func:`validate` refuses a bad value with a :class:`ParameterError` that names the
  parameter, the value and what is allowed;
* :func:`from_mapping` builds a dataclass from the ``ros__parameters`` mapping of a ROS 2
  parameter file (nested mappings or dotted names, as ROS itself accepts);
* :func:`flat_specs` lists ``(dotted_name, default, Spec)`` so that a node can declare every
  parameter with a ``ParameterDescriptor`` built from the same description and range.

Nothing here imports ROS.
"""

from dataclasses import dataclass, field, fields, MISSING
import math
from pathlib import Path
from typing import (Any, cast, Dict, List, Mapping, Optional, Sequence, Tuple, Type, TypeVar,
                    Union)

import yaml

T = TypeVar('T')

__all__ = [
    'ParameterError',
    'Spec',
    'param',
    'nested',
    'validate',
    'from_mapping',
    'to_flat',
    'flat_specs',
    'read_yaml',
    'load_ros_parameters',
    'load_params',
    'update',
]


class ParameterError(ValueError):
    """A parameter value is missing, of the wrong type or outside its allowed range."""


@dataclass(frozen=True)
class Spec:
    """
    What a parameter means and which values it may take.

    Parameters
    ----------
    description : str
        One line for humans (also the ROS ``ParameterDescriptor.description``).
    unit : str
        SI unit of the value, ``'-'`` for dimensionless.
    low, high : float or None
        Range bounds; ``None`` for unbounded.
    low_open, high_open : bool
        Whether the bound itself is excluded (``low_open=True`` means ``value > low``).
    choices : tuple or None
        For string parameters, the allowed values.
    item : type or None
        For list parameters, the type of the items (``str``, ``float``, ``int``, ``bool``).
    drop_empty : bool
        For string lists, drop ``''`` items: a YAML file cannot hold a typed empty list, so
        ``['']`` stands for none.

    """

    description: str
    unit: str = '-'
    low: Optional[float] = None
    high: Optional[float] = None
    low_open: bool = False
    high_open: bool = False
    choices: Optional[tuple] = None
    item: Optional[type] = None
    drop_empty: bool = False

    def allowed(self) -> str:
        """Return the allowed set as text, e.g. ``'0 < value <= 10'``."""
        if self.choices is not None:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        parts = []
        if self.low is not None:
            parts.append(f'{self.low:g} {"<" if self.low_open else "<="} ')
        parts.append('value')
        if self.high is not None:
            parts.append(f' {"<" if self.high_open else "<="} {self.high:g}')
        text = ''.join(parts)
        return 'a finite number' if text == 'value' else f'finite, {text}'

    def check(self, name: str, value: Any) -> None:
        """Raise :class:`ParameterError` unless ``value`` is allowed."""
        if self.choices is not None:
            if value not in self.choices:
                raise ParameterError(
                    f'parameter {name!r} = {value!r} is not allowed: {self.allowed()}')
            return
        if isinstance(value, (bool, str)):
            return
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise ParameterError(
                f'parameter {name!r} = {value!r} is not a number: {self.allowed()}') from None
        bad = not math.isfinite(number)
        if self.low is not None:
            bad = bad or (number <= self.low if self.low_open else number < self.low)
        if self.high is not None:
            bad = bad or (number >= self.high if self.high_open else number > self.high)
        if bad:
            raise ParameterError(
                f'parameter {name!r} = {value!r} is out of range: allowed {self.allowed()}')


def param(default: Any, description: str, unit: str = '-', *, low: Optional[float] = None,
          high: Optional[float] = None, low_open: bool = False, high_open: bool = False,
          choices: Optional[tuple] = None, item: Optional[type] = None,
          drop_empty: bool = False) -> Any:
    """
    Declare a validated dataclass field (see :class:`Spec` for the keywords).

    A list default is stored as a tuple (a dataclass default must be immutable); its items are
    checked against ``low``/``high``/``choices`` one by one. ``item`` defaults to the type of
    the first item of the default; give it for an empty default.
    """
    if isinstance(default, list):
        default = tuple(default)
    if isinstance(default, tuple) and item is None and default:
        item = type(default[0])
    spec = Spec(description, unit, low, high, low_open, high_open,
                tuple(choices) if choices is not None else None, item, bool(drop_empty))
    return field(default=default, metadata={'spec': spec})


def nested(cls: type, description: str = '') -> Any:
    """Declare a field that holds another parameter dataclass (a ROS parameter group)."""
    return field(default_factory=cls, metadata={'nested': cls, 'description': description})


def _coerce(name, value, default, spec=None):
    """Convert ``value`` to the type of ``default`` (ints become floats, never the reverse)."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ParameterError(f'parameter {name!r} = {value!r} must be true or false')
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f'parameter {name!r} = {value!r} must be a number')
        return float(value)
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                (isinstance(value, float) and not value.is_integer()):
            raise ParameterError(f'parameter {name!r} = {value!r} must be an integer')
        return int(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ParameterError(f'parameter {name!r} = {value!r} must be a string')
        return value
    if isinstance(default, (list, tuple)):
        if not isinstance(value, (list, tuple)):
            raise ParameterError(f'parameter {name!r} = {value!r} must be a list')
        item = spec.item if spec is not None else None
        if item is not None:
            value = [_coerce(name, v, item()) for v in value]
            if spec.drop_empty:
                value = [v for v in value if v != '']
        return type(default)(value)
    return value


def validate(obj: T, prefix: str = '') -> T:
    """Check every field of a parameter dataclass (recursively); return ``obj``."""
    for f in fields(cast(Any, obj)):
        value = getattr(obj, f.name)
        name = prefix + f.name
        if 'nested' in f.metadata:
            validate(value, name + '.')
        elif 'spec' in f.metadata:
            spec = f.metadata['spec']
            if isinstance(value, (list, tuple)):
                for item in value:
                    spec.check(name, item)
            else:
                spec.check(name, value)
    check = getattr(obj, 'check', None)
    if callable(check):
        check(prefix)
    return obj


def _unflatten(mapping):
    """Turn ``{'a.b': 1}`` into ``{'a': {'b': 1}}``, leaving nested mappings as they are."""
    out = {}
    for key, value in mapping.items():
        head, _, rest = str(key).partition('.')
        if rest:
            out.setdefault(head, {})
            if not isinstance(out[head], dict):
                raise ParameterError(f'parameter {head!r} is both a value and a group')
            out[head].update(_unflatten({rest: value}))
        elif isinstance(value, dict):
            out.setdefault(head, {})
            out[head].update(_unflatten(value))
        else:
            out[head] = value
    return out


def from_mapping(cls: Type[T], mapping: Optional[Mapping[str, Any]] = None, *,
                 prefix: str = '', strict: bool = True) -> T:
    """
    Build and validate a ``cls`` from a (possibly nested or dotted) mapping.

    Parameters
    ----------
    cls : type
        A dataclass whose fields were declared with :func:`param` and :func:`nested`.
    mapping : dict, optional
        Values to override the defaults with.
    prefix : str
        Dotted prefix used in error messages.
    strict : bool
        Refuse names that ``cls`` does not know (a typo in a YAML file is an error).

    """
    mapping = _unflatten(mapping or {})
    known = {f.name: f for f in fields(cast(Any, cls))}
    if strict:
        unknown = sorted(set(mapping) - set(known))
        if unknown:
            raise ParameterError(
                f'unknown parameter {prefix + unknown[0]!r}; known: '
                + ', '.join(prefix + k for k in sorted(known)))
    kwargs = {}
    for name, f in known.items():
        if name not in mapping:
            continue
        value = mapping[name]
        if 'nested' in f.metadata:
            if not isinstance(value, dict):
                raise ParameterError(f'parameter group {prefix + name!r} must be a mapping')
            kwargs[name] = from_mapping(f.metadata['nested'], value,
                                        prefix=prefix + name + '.', strict=strict)
        else:
            default = f.default if f.default is not MISSING else None
            kwargs[name] = _coerce(prefix + name, value, default, f.metadata.get('spec'))
    return validate(cls(**kwargs), prefix)


def update(obj: T, mapping: Mapping[str, Any], *, prefix: str = '') -> T:
    """Return a validated copy of ``obj`` with the (dotted) values of ``mapping`` applied."""
    flat = to_flat(obj)
    for key, value in mapping.items():
        if key not in flat:
            raise ParameterError(f'unknown parameter {prefix + key!r}')
        flat[key] = value
    return from_mapping(type(obj), flat, prefix=prefix)


def to_flat(obj: Any, prefix: str = '') -> Dict[str, Any]:
    """Return ``{'dotted.name': value}`` for every parameter of a dataclass instance."""
    out = {}
    for f in fields(obj):
        value = getattr(obj, f.name)
        if 'nested' in f.metadata:
            out.update(to_flat(value, prefix + f.name + '.'))
        else:
            out[prefix + f.name] = value
    return out


def flat_specs(cls: type, prefix: str = '') -> List[Tuple[str, Any, 'Spec']]:
    """Return ``[(dotted_name, default, Spec)]`` for every parameter of a dataclass type."""
    out = []
    for f in fields(cls):
        if 'nested' in f.metadata:
            out.extend(flat_specs(f.metadata['nested'], prefix + f.name + '.'))
        elif 'spec' in f.metadata:
            out.append((prefix + f.name, f.default, f.metadata['spec']))
    return out


def read_yaml(path: Union[str, Path], what: str = 'parameter file') -> Any:
    """
    Return the YAML document in ``path``.

    Raises
    ------
    ParameterError
        The file cannot be read or is not YAML; the message names ``what`` and the path.

    """
    try:
        return yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise ParameterError(f'cannot read {what} {str(path)!r}: {exc}') from None
    except yaml.YAMLError as exc:
        raise ParameterError(f'{what} {str(path)!r} is not valid YAML: {exc}') from None


def load_ros_parameters(path: Union[str, Path], node_name: str) -> Dict[str, Any]:
    """
    Read the ``ros__parameters`` of ``node_name`` from a ROS 2 parameter file.

    Accepts the standard ``<node>: ros__parameters: ...`` layout, also under a namespace
    key or the ``/**`` wildcard, as ``rcl`` does.

    Raises
    ------
    ParameterError
        The file is missing, is not YAML, or holds no section for ``node_name``.

    """
    path = Path(path)
    data = read_yaml(path, 'parameter file')
    if not isinstance(data, dict):
        raise ParameterError(f'parameter file {str(path)!r} holds no node sections')
    candidates = [node_name, '/' + node_name, '/**']
    for key, value in data.items():
        if isinstance(value, dict) and key not in candidates:
            for sub in (node_name, '/' + node_name):
                if sub in value:
                    candidates.append(key)
    for key in candidates:
        section = data.get(key)
        if isinstance(section, dict):
            if 'ros__parameters' in section:
                params = section['ros__parameters']
                return dict(params or {})
            for sub in (node_name, '/' + node_name):
                inner = section.get(sub)
                if isinstance(inner, dict) and 'ros__parameters' in inner:
                    return dict(inner['ros__parameters'] or {})
    raise ParameterError(
        f'parameter file {str(path)!r} has no "{node_name}: ros__parameters:" section')


def load_params(cls: Type[T], path: Union[str, Path], node_name: str, *,
                extra_keys: Sequence[str] = ()) -> T:
    """
    Build and validate a ``cls`` from the ``node_name`` section of a ROS 2 parameter file.

    Parameters
    ----------
    cls : type
        A dataclass whose fields were declared with :func:`param` and :func:`nested`.
    path : str or pathlib.Path
        The parameter file.
    node_name : str
        The node whose ``ros__parameters`` are read (see :func:`load_ros_parameters`).
    extra_keys : iterable of str
        Top-level keys of the section that belong to the node, not to ``cls``; ignored.

    Raises
    ------
    ParameterError
        The file cannot be read, or a value is bad; the message starts with the path.

    """
    raw = load_ros_parameters(path, node_name)
    for key in extra_keys:
        raw.pop(key, None)
    try:
        return from_mapping(cls, raw)
    except ParameterError as exc:
        raise ParameterError(f'{path}: {exc}') from None
