"""
QoS profiles as rosbag2 stores them (metadata version 9, the Jazzy form), without ROS.

rosbag2 keeps the offered QoS of each topic as one YAML *string*: a sequence with one mapping
per publisher (``rosbag2_storage/qos.cpp``), policies as lower-case names and durations as
``{sec, nsec}``. The same string is the ``offered_qos_profiles`` entry of the MCAP channel
metadata and of the topic in ``metadata.yaml``.
"""

from dataclasses import asdict, dataclass
from typing import Iterable, List

import yaml

__all__ = ['INFINITE_NS', 'QosProfile', 'dump_qos_profiles', 'parse_qos_profiles']

# RMW_DURATION_INFINITE: {sec: 9223372036, nsec: 854775807}, i.e. INT64_MAX nanoseconds.
INFINITE_NS = 2 ** 63 - 1

_HISTORY = ('keep_last', 'keep_all', 'system_default', 'unknown')
_RELIABILITY = ('reliable', 'best_effort', 'system_default', 'best_available', 'unknown')
_DURABILITY = ('volatile', 'transient_local', 'system_default', 'best_available', 'unknown')
_LIVELINESS = ('automatic', 'manual_by_topic', 'manual_by_node', 'system_default',
               'best_available', 'unknown')


@dataclass(frozen=True)
class QosProfile:
    """
    One offered QoS profile, in the terms of ``rmw_qos_profile_t``.

    Parameters
    ----------
    history, reliability, durability, liveliness : str
        Policy names as rosbag2 writes them (``'keep_last'``, ``'reliable'``, ...).
    depth : int
        History depth (0 when the publisher's history is unknown, as discovery reports it).
    deadline_ns, lifespan_ns, liveliness_lease_duration_ns : int
        Durations [ns]; 0 means unspecified, :data:`INFINITE_NS` infinite.
    avoid_ros_namespace_conventions : bool
        As in ``rmw_qos_profile_t``.

    """

    history: str = 'keep_last'
    depth: int = 10
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline_ns: int = 0
    lifespan_ns: int = 0
    liveliness: str = 'automatic'
    liveliness_lease_duration_ns: int = 0
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self):
        """Refuse names rosbag2 would not read back."""
        for name, allowed in (('history', _HISTORY), ('reliability', _RELIABILITY),
                              ('durability', _DURABILITY), ('liveliness', _LIVELINESS)):
            value = getattr(self, name)
            if value not in allowed:
                raise ValueError(f'QoS {name} = {value!r} is not one of {", ".join(allowed)}')
        if int(self.depth) < 0:
            raise ValueError(f'QoS depth = {self.depth!r} must be >= 0')

    @classmethod
    def from_dict(cls, data: dict) -> 'QosProfile':
        """Build a profile from one mapping of a rosbag2 ``offered_qos_profiles`` string."""
        def ns(value):
            if isinstance(value, dict):
                return int(value.get('sec', 0)) * 1_000_000_000 + int(value.get('nsec', 0))
            return int(value or 0)

        def policy(value, names):
            # metadata versions below 9 stored the rmw enum values as integers
            if isinstance(value, int):
                return names[value] if 0 <= value < len(names) else 'unknown'
            return str(value)

        return cls(
            history=policy(data.get('history', 'keep_last'),
                           ('system_default', 'keep_last', 'keep_all', 'unknown')),
            depth=int(data.get('depth', 0)),
            reliability=policy(data.get('reliability', 'reliable'),
                               ('system_default', 'reliable', 'best_effort', 'unknown',
                                'best_available')),
            durability=policy(data.get('durability', 'volatile'),
                              ('system_default', 'transient_local', 'volatile', 'unknown',
                               'best_available')),
            deadline_ns=ns(data.get('deadline')),
            lifespan_ns=ns(data.get('lifespan')),
            liveliness=policy(data.get('liveliness', 'automatic'),
                              ('system_default', 'automatic', 'manual_by_node',
                               'manual_by_topic', 'unknown', 'best_available')),
            liveliness_lease_duration_ns=ns(data.get('liveliness_lease_duration')),
            avoid_ros_namespace_conventions=bool(
                data.get('avoid_ros_namespace_conventions', False)),
        )

    def as_dict(self) -> dict:
        """Return the mapping rosbag2 writes for this profile (durations as sec/nsec)."""
        out = asdict(self)
        for key in ('deadline_ns', 'lifespan_ns', 'liveliness_lease_duration_ns'):
            value = int(out.pop(key))
            out[key[:-3]] = {'sec': value // 1_000_000_000, 'nsec': value % 1_000_000_000}
        order = ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
                 'liveliness', 'liveliness_lease_duration', 'avoid_ros_namespace_conventions')
        return {key: out[key] for key in order}


def dump_qos_profiles(profiles: Iterable['QosProfile']) -> str:
    """
    Return the YAML string rosbag2 stores for a list of offered QoS profiles.

    The layout follows ``yaml-cpp``'s block style as ``ros2 bag record`` writes it on Jazzy:
    ``- history: keep_last`` then ``  depth: 10`` ... one line per entry.

    """
    lines = []
    for profile in profiles:
        first = True
        for key, value in profile.as_dict().items():
            lead = '- ' if first else '  '
            first = False
            if isinstance(value, dict):
                lines.append(f'{lead}{key}:')
                lines.append(f'    sec: {value["sec"]}')
                lines.append(f'    nsec: {value["nsec"]}')
            elif isinstance(value, bool):
                lines.append(f'{lead}{key}: {"true" if value else "false"}')
            else:
                lines.append(f'{lead}{key}: {value}')
    return '\n'.join(lines)


def parse_qos_profiles(text: str) -> List['QosProfile']:
    """Parse an ``offered_qos_profiles`` string into a list of :class:`QosProfile`."""
    if not text:
        return []
    data = yaml.safe_load(text)
    if not isinstance(data, list):
        raise ValueError(f'offered_qos_profiles is not a YAML sequence: {text[:80]!r}')
    return [QosProfile.from_dict(item) for item in data]
