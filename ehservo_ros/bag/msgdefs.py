"""
Message definitions for MCAP ``ros2msg`` schemas, read from the installed ROS packages.

rosbag2 (``LocalMessageDefinitionSource``) stores, for a type, its ``.msg`` text followed by
every dependency, depth first, each once, in sorted order within one file, each introduced by
a line of 80 ``=`` and ``MSG: pkg/Type``. This module builds the same text from the
``share/<pkg>/msg/<Type>.msg`` files the ROS wheels install, and reads the type hash
(``RIHS01_...``) from the ``.json`` type description installed beside them.
"""

import functools
import importlib.util
import json
import os
from pathlib import Path
import re
import sys
from typing import List

from .errors import DefinitionNotFoundError

__all__ = [
    'SEPARATOR',
    'normalize_type',
    'share_dirs',
    'find_definition_file',
    'message_definition',
    'type_hash',
    'has_header_stamp',
]

SEPARATOR = '=' * 80
_TYPE_RE = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/(?:(msg|srv|action)/)?([a-zA-Z][a-zA-Z0-9_]*)$')
# A field type at the start of a line: "pkg/Type[] name", "Type name", "float64 x" ...
_FIELD_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'))


def normalize_type(msg_type: str) -> str:
    """
    Return ``'pkg/msg/Type'`` for ``'pkg/msg/Type'`` or ``'pkg/Type'``.

    Raises
    ------
    ValueError
        ``msg_type`` is not a ROS 2 type name.

    """
    match = _TYPE_RE.match(str(msg_type))
    if not match:
        raise ValueError(f'message type {msg_type!r} is not of the form pkg/msg/Type')
    return f'{match.group(1)}/{match.group(2) or "msg"}/{match.group(3)}'


def share_dirs() -> List[Path]:
    """Return the ``share`` folders searched for definitions, in order of preference."""
    roots = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    roots += [sys.prefix, sys.base_prefix]
    out = []
    for root in roots:
        path = Path(root) / 'share'
        if path.is_dir() and path not in out:
            out.append(path)
    return out


@functools.lru_cache(maxsize=None)
def _package_share(package):
    for base in share_dirs():
        if (base / package).is_dir():
            return base / package
    # a wheel layout: <prefix>/lib/pythonX.Y/site-packages/<pkg> beside <prefix>/share/<pkg>
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.origin:
        prefix = Path(spec.origin).resolve().parents[4]
        if (prefix / 'share' / package).is_dir():
            return prefix / 'share' / package
    return None


def find_definition_file(msg_type: str, suffix: str = '.msg') -> Path:
    """
    Return the path of the installed definition file of ``msg_type``.

    Raises
    ------
    DefinitionNotFoundError
        The package or the file is not installed.

    """
    package, kind, name = normalize_type(msg_type).split('/')
    share = _package_share(package)
    if share is None:
        raise DefinitionNotFoundError(
            f'package {package!r} of {msg_type!r} is not installed (searched '
            + ', '.join(str(p) for p in share_dirs()) + ')')
    path = share / kind / (name + suffix)
    if not path.is_file():
        raise DefinitionNotFoundError(f'no definition {str(path)!r} for {msg_type!r}')
    return path


def _dependencies(text, package):
    deps = set()
    for match in _FIELD_RE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVES:
            continue
        deps.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(deps)


@functools.lru_cache(maxsize=None)
def message_definition(msg_type: str) -> str:
    """
    Return the full ``ros2msg`` schema text of ``msg_type`` in the rosbag2 layout.

    Raises
    ------
    DefinitionNotFoundError
        The type or one of its dependencies has no installed ``.msg`` file.

    """
    seen = set()

    def text_of(name, depth):
        if depth > 50:
            raise DefinitionNotFoundError(f'definition of {msg_type!r} nests too deeply')
        path = find_definition_file(name)
        text = path.read_text(encoding='utf-8')
        package = normalize_type(name).split('/')[0]
        out = text
        for dep in _dependencies(text, package):
            if dep not in seen:
                seen.add(dep)
                out += f'\n{SEPARATOR}\nMSG: {dep}\n' + text_of(dep, depth + 1)
        return out

    return text_of(msg_type, 0)


@functools.lru_cache(maxsize=None)
def type_hash(msg_type: str) -> str:
    """Return the ``RIHS01_...`` type description hash of ``msg_type``, or ``''`` if unknown."""
    canonical = normalize_type(msg_type)
    try:
        path = find_definition_file(canonical, '.json')
        data = json.loads(path.read_text(encoding='utf-8'))
    except (DefinitionNotFoundError, OSError, ValueError):
        return ''
    for item in data.get('type_hashes', []):
        if item.get('type_name') == canonical:
            return str(item.get('hash_string', ''))
    return ''


@functools.lru_cache(maxsize=None)
def has_header_stamp(msg_type: str) -> bool:
    """
    Tell whether a CDR message of ``msg_type`` starts with a time stamp.

    True when the first field is a ``std_msgs/Header`` or a ``builtin_interfaces/Time``; the
    stamp is then the two 32-bit words right after the 4-byte CDR encapsulation header.

    """
    try:
        text = find_definition_file(msg_type).read_text(encoding='utf-8')
    except (DefinitionNotFoundError, ValueError):
        return False
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        first = line.split()[0]
        return first in ('std_msgs/Header', 'Header', 'builtin_interfaces/Time', 'Time') and \
            not ('=' in line)
    return False
