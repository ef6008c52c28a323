"""
Bag I/O: rosbag2-compatible MCAP bags (Jazzy layout), ROS-free apart from serialisation.

* :class:`BagWriter` writes a bag folder as ``ros2 bag record -s mcap`` does;
* :class:`BagReader` reads it back (also after a ``kill -9``, up to the last chunk);
* :func:`recover` / :func:`reindex` repair a bag cut short;
* :mod:`.qos` and :mod:`.msgdefs` build the QoS strings and schema texts rosbag2 stores;
* every error is in :mod:`.errors`.
"""

from .errors import (BagClosedError, BagError, BagExistsError, BagFormatError,
                     DefinitionNotFoundError, UnknownTopicError)
from .msgdefs import has_header_stamp, message_definition, normalize_type, type_hash
from .naming import default_bag_name, unique_bag_path
from .qos import dump_qos_profiles, parse_qos_profiles, QosProfile
from .reader import BagMessage, BagReader, deserialize, message_class
from .recover import recover, RecoveryReport, reindex
from .writer import BagWriter, DEFAULT_CHUNK_SIZE

__all__ = [
    'BagClosedError', 'BagError', 'BagExistsError', 'BagFormatError',
    'DefinitionNotFoundError', 'UnknownTopicError',
    'has_header_stamp', 'message_definition', 'normalize_type', 'type_hash',
    'default_bag_name', 'unique_bag_path',
    'dump_qos_profiles', 'parse_qos_profiles', 'QosProfile',
    'BagMessage', 'BagReader', 'deserialize', 'message_class',
    'recover', 'RecoveryReport', 'reindex',
    'BagWriter', 'DEFAULT_CHUNK_SIZE',
]
