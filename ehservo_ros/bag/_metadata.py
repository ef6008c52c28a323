"""The rosbag2 ``metadata.yaml`` (bag information version 9, as Jazzy writes it)."""

from pathlib import Path
from typing import Dict, List, Optional, Union

import yaml

from .errors import BagError, BagFormatError

__all__ = ['METADATA_FILE', 'METADATA_VERSION', 'ROS_DISTRO', 'bag_information',
           'write_metadata_file', 'read_metadata_file']

METADATA_FILE = 'metadata.yaml'
METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'


def bag_information(*, files: List[dict], topics: List[dict],
                    custom_data: Optional[Dict[str, str]] = None, compression_format: str = '',
                    compression_mode: str = '') -> dict:
    """
    Return the ``rosbag2_bagfile_information`` mapping (``rosbag2_storage/yaml.hpp``).

    Parameters
    ----------
    files : list of dict
        Per file: ``path``, ``start_ns``, ``end_ns``, ``message_count``.
    topics : list of dict
        Per topic: ``name``, ``type``, ``offered_qos_profiles`` (str), ``type_hash``,
        ``message_count``.
    custom_data : dict, optional
        String-to-string mapping (``ros2 bag record --custom-data``).
    compression_format, compression_mode : str
        rosbag2's file/message compression; empty for MCAP chunk compression.

    """
    counted = [f for f in files if f['message_count']]
    start = min((f['start_ns'] for f in counted), default=0)
    end = max((f['end_ns'] for f in counted), default=0)
    return {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': end - start},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(f['message_count'] for f in files),
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': t['name'],
                    'type': t['type'],
                    'serialization_format': 'cdr',
                    'offered_qos_profiles': t['offered_qos_profiles'],
                    'type_description_hash': t['type_hash'],
                },
                'message_count': t['message_count'],
            }
            for t in topics
        ],
        'compression_format': compression_format,
        'compression_mode': compression_mode,
        'relative_file_paths': [f['path'] for f in files],
        'files': [
            {
                'path': f['path'],
                'starting_time': {'nanoseconds_since_epoch': f['start_ns']},
                'duration': {'nanoseconds': f['end_ns'] - f['start_ns']},
                'message_count': f['message_count'],
            }
            for f in files
        ],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ROS_DISTRO,
    }


def dump_information(info: dict) -> str:
    """Return ``info`` as YAML text (the ``serialized_metadata`` of the MCAP record)."""
    return yaml.safe_dump(info, sort_keys=False, default_flow_style=False, width=1 << 16)


def write_metadata_file(folder: Union[str, Path], info: dict) -> Path:
    """Write ``folder/metadata.yaml`` atomically (a temporary file renamed into place)."""
    folder = Path(folder)
    target = folder / METADATA_FILE
    tmp = folder / (METADATA_FILE + '.tmp')
    text = dump_information({'rosbag2_bagfile_information': info})
    try:
        tmp.write_text(text, encoding='utf-8')
        tmp.replace(target)
    except OSError as exc:
        raise BagError(exc.errno, f'cannot write bag metadata: {exc.strerror}',
                       str(target)) from None
    return target


def read_metadata_file(folder: Union[str, Path]) -> dict:
    """Return the ``rosbag2_bagfile_information`` mapping of ``folder/metadata.yaml``."""
    path = Path(folder) / METADATA_FILE
    try:
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except OSError as exc:
        raise BagError(exc.errno, f'cannot read bag metadata: {exc.strerror}',
                       str(path)) from None
    except yaml.YAMLError as exc:
        raise BagFormatError(f'{path} is not valid YAML: {exc}') from None
    if not isinstance(data, dict) or 'rosbag2_bagfile_information' not in data:
        raise BagFormatError(f'{path} has no rosbag2_bagfile_information')
    return data['rosbag2_bagfile_information']
