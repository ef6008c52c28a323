"""
:func:`recover`: make a complete rosbag2 bag out of one cut short (``kill -9``, power loss).

What it does, per MCAP file of the bag folder:

1. a complete file is left as it is;
2. a truncated file is scanned up to its last complete, CRC-valid record; the original is
   kept as ``<file>.truncated`` and a complete MCAP file is written in its place with every
   schema, channel, message, metadata record and attachment found (the same as
   ``mcap recover <file> -o <out>`` of the mcap CLI);
3. ``metadata.yaml`` is (re)written from the files' contents (what ``ros2 bag reindex``
   does), so rosbag2 and ``rosbags`` open the bag again.
"""

import errno as _errno
import os
from pathlib import Path
from typing import NamedTuple, Union

from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.writer import CompressionType, Writer

from ._metadata import bag_information, write_metadata_file
from .errors import BagError, BagExistsError, BagFormatError
from .reader import BagReader, scan_mcap, ScanResult
from .writer import _FileSink, DEFAULT_CHUNK_SIZE, LIBRARY, PROFILE

__all__ = ['RecoveryReport', 'recover', 'reindex']


class RecoveryReport(NamedTuple):
    """What :func:`recover` did."""

    bag: str
    recovered_files: list
    messages: int
    bytes_dropped: int
    errors: dict


def _rewrite(source, target):
    """Copy the readable records of ``source`` into a new complete MCAP file ``target``."""
    scan = ScanResult(0)
    fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    try:
        writer = Writer(_FileSink(fd), chunk_size=DEFAULT_CHUNK_SIZE,
                        compression=CompressionType.NONE)
        writer.start(profile=PROFILE, library=LIBRARY + ' recover')
        schema_ids, channel_ids = {}, {}
        for record in scan_mcap(source, scan):
            if isinstance(record, Schema) and record.id not in schema_ids:
                schema_ids[record.id] = writer.register_schema(
                    name=record.name, encoding=record.encoding, data=record.data)
            elif isinstance(record, Channel) and record.id not in channel_ids:
                channel_ids[record.id] = writer.register_channel(
                    topic=record.topic, message_encoding=record.message_encoding,
                    schema_id=schema_ids.get(record.schema_id, 0),
                    metadata=dict(record.metadata))
            elif isinstance(record, Message) and record.channel_id in channel_ids:
                writer.add_message(channel_id=channel_ids[record.channel_id],
                                   log_time=record.log_time, data=record.data,
                                   publish_time=record.publish_time,
                                   sequence=record.sequence)
            elif isinstance(record, Metadata) and record.name != 'rosbag2':
                writer.add_metadata(name=record.name, data=dict(record.metadata))
            elif isinstance(record, Attachment):
                writer.add_attachment(create_time=record.create_time, log_time=record.log_time,
                                      name=record.name, media_type=record.media_type,
                                      data=record.data)
        writer.finish()
        os.fsync(fd)
    finally:
        os.close(fd)
    return scan


def _information(bag_folder, files):
    """Build the bag information from complete MCAP files (their summaries)."""
    reader = BagReader(files[0] if len(files) == 1 else bag_folder)
    reader.files = list(files)
    reader._summaries = {f: reader._summary(f) for f in files}
    counts = reader.message_counts()
    channels = reader.channels()
    entries = []
    for f in files:
        stats = reader._summaries[f].statistics
        entries.append({'path': f.name, 'start_ns': stats.message_start_time,
                        'end_ns': stats.message_end_time,
                        'message_count': stats.message_count})
    topics = [{'name': name, 'type': ch['type'],
               'offered_qos_profiles': ch['offered_qos_profiles'],
               'type_hash': ch['topic_type_hash'], 'message_count': counts.get(name, 0)}
              for name, ch in channels.items()]
    return bag_information(files=entries, topics=topics)


def reindex(bag: Union[str, Path]) -> Path:
    """
    Rewrite ``metadata.yaml`` of a bag whose MCAP files are complete (``ros2 bag reindex``).

    Returns the path of the metadata file.

    """
    bag = Path(bag)
    files = sorted(bag.glob('*.mcap'))
    if not files:
        raise BagFormatError(f'{bag} holds no .mcap file')
    return write_metadata_file(bag, _information(bag, files))


def recover(bag: Union[str, Path]) -> 'RecoveryReport':
    """
    Recover a bag folder cut short, in place; return a :class:`RecoveryReport`.

    Parameters
    ----------
    bag : str or os.PathLike
        The bag folder (``<bag>/<bag>_0.mcap`` ...).

    Raises
    ------
    BagFormatError
        The folder holds no MCAP file or a file is not MCAP at all.
    BagExistsError
        A ``.truncated`` copy from an earlier recovery is in the way.
    BagError
        The folder cannot be written.

    """
    bag = Path(bag)
    if not bag.is_dir():
        raise BagError(_errno.ENOENT, 'no such bag folder', str(bag))
    files = sorted(bag.glob('*.mcap'))
    if not files:
        raise BagFormatError(f'{bag} holds no .mcap file')
    recovered, errors = [], {}
    messages = dropped = 0
    try:
        for f in files:
            if BagReader._summary(f) is not None:
                continue
            kept = f.with_name(f.name + '.truncated')
            if kept.exists():
                raise BagExistsError(_errno.EEXIST, 'an earlier recovery left this file',
                                     str(kept))
            f.rename(kept)
            scan = _rewrite(kept, f)
            recovered.append(f.name)
            errors[f.name] = scan.error
            messages += scan.messages
            dropped += scan.size - scan.valid_bytes
        write_metadata_file(bag, _information(bag, files))
    except OSError as exc:
        if isinstance(exc, BagError):
            raise
        raise BagError(exc.errno, f'recovery failed: {exc.strerror}', str(bag)) from None
    return RecoveryReport(str(bag), recovered, messages, dropped, errors)
