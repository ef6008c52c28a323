"""
:class:`BagReader`: read a rosbag2 MCAP bag, also one cut short by ``kill -9``.

A complete file (footer and summary present) is read through its indexes, in log-time order.
A truncated file is read linearly, record by record, up to the last record that is complete
and passes its CRC: everything in complete chunks is returned, the partial tail is skipped
and :attr:`BagReader.truncated` is set. :func:`ehservo_ros.bag.recover` turns such a file
into a complete bag.
"""

import io
import os
from pathlib import Path
import struct
from typing import Any, Dict, Iterable, Iterator, List, NamedTuple, Optional, Tuple, Union

from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Footer, Message, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader
import yaml

from ._metadata import METADATA_FILE, read_metadata_file
from .errors import BagError, BagFormatError
from .qos import parse_qos_profiles

__all__ = ['BagMessage', 'BagReader', 'ScanResult', 'scan_mcap', 'deserialize',
           'message_class', 'find_mcap_files']

MAGIC = b'\x89MCAP0\r\n'
#: a file or folder path
PathLike = Union[str, 'os.PathLike[str]']


class BagMessage(NamedTuple):
    """One message of a bag: topic, type, log time [ns] and the CDR bytes."""

    topic: str
    msg_type: str
    log_time_ns: int
    data: bytes


class ScanResult:
    """
    What a linear scan of an MCAP file found.

    Attributes
    ----------
    complete : bool
        The file ends with a footer and the magic.
    valid_bytes : int
        Length of the readable prefix [bytes].
    size : int
        File size [bytes].
    schemas, channels : dict
        By id, as found.
    messages : int
        Messages in the readable prefix.
    error : str
        Why the scan stopped early ('' when complete).

    """

    def __init__(self, size: int):
        self.complete = False
        self.valid_bytes = 0
        self.size = size
        self.schemas: Dict[int, Schema] = {}
        self.channels: Dict[int, Channel] = {}
        self.messages = 0
        self.error = ''


def _open_error(exc, path):
    return BagError(exc.errno, f'cannot read the bag: {exc.strerror}', str(path))


def scan_mcap(path: PathLike, result: Optional[ScanResult] = None) -> Iterator[Any]:
    """
    Yield the records of an MCAP file in file order, stopping at the first incomplete one.

    Chunks are broken up into their records. ``result`` (a :class:`ScanResult`, filled in
    as the scan proceeds) tells whether the file was complete and where it was cut.

    Raises
    ------
    BagFormatError
        The file does not start with the MCAP magic.

    """
    path = Path(path)
    try:
        stream = open(path, 'rb')
    except OSError as exc:
        raise _open_error(exc, path) from None
    with stream:
        size = os.fstat(stream.fileno()).st_size
        if result is None:
            result = ScanResult(size)
        result.size = size
        if stream.read(8) != MAGIC:
            raise BagFormatError(f'{path} is not an MCAP file (bad magic)')
        pos = 8
        result.valid_bytes = pos
        while True:
            head = stream.read(9)
            if len(head) < 9:
                result.error = 'file ends inside a record header' if head else \
                    'file ends without a footer'
                return
            opcode, length = struct.unpack('<BQ', head)
            if pos + 9 + length > size:
                result.error = f'record (opcode 0x{opcode:02x}) at byte {pos} is cut short'
                return
            body = stream.read(length)
            try:
                records = list(_parse_one(head + body))
            except (McapError, ValueError, struct.error, EOFError, MemoryError,
                    RuntimeError) as exc:
                result.error = f'record (opcode 0x{opcode:02x}) at byte {pos} is damaged: {exc}'
                return
            pos += 9 + length
            footer = False
            for record in records:
                if isinstance(record, Schema):
                    result.schemas[record.id] = record
                elif isinstance(record, Channel):
                    result.channels[record.id] = record
                elif isinstance(record, Message):
                    result.messages += 1
                elif isinstance(record, Footer):
                    footer = True
                yield record
            result.valid_bytes = pos
            if footer:
                result.complete = stream.read(8) == MAGIC
                if result.complete:
                    result.valid_bytes = pos + 8
                else:
                    result.error = 'footer without the closing magic'
                return


def _parse_one(raw):
    reader = StreamReader(io.BytesIO(raw), skip_magic=True, validate_crcs=True)
    records = reader.records
    while True:
        try:
            yield next(records)
        except (StopIteration, EndOfFile):
            return


def find_mcap_files(path: PathLike) -> List[Path]:
    """Return the MCAP files of a bag folder (from ``metadata.yaml`` if present) or file."""
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise BagError(2, 'no such bag', str(path))
    meta = path / METADATA_FILE
    if meta.is_file():
        info = read_metadata_file(path)
        files = [path / p for p in info.get('relative_file_paths', [])]
        if files and all(f.is_file() for f in files):
            return files
    files = sorted(path.glob('*.mcap'))
    if not files:
        raise BagFormatError(f'{path} holds no .mcap file')
    return files


class BagReader:
    """
    Read a rosbag2 MCAP bag folder (or a single ``.mcap`` file).

    Iterating yields :class:`BagMessage` ``(topic, msg_type, log_time_ns, data)`` in
    log-time order for complete files, in file order for truncated ones.

    Parameters
    ----------
    path : str or os.PathLike
        The bag folder (with or without ``metadata.yaml``) or an ``.mcap`` file.

    Attributes
    ----------
    files : list of Path
    metadata : dict or None
        ``rosbag2_bagfile_information`` from ``metadata.yaml``, None if absent.
    truncated : bool
        A file had no valid summary: it was read up to its last complete chunk.

    """

    def __init__(self, path: PathLike):
        self.path = Path(path)
        self.files = find_mcap_files(self.path)
        meta = self.path / METADATA_FILE
        self.metadata = read_metadata_file(self.path) if self.path.is_dir() and \
            meta.is_file() else None
        self.truncated = False
        self.scan_errors: Dict[Path, str] = {}
        self._summaries = {}
        for f in self.files:
            self._summaries[f] = self._summary(f)
            if self._summaries[f] is None:
                self.truncated = True

    @staticmethod
    def _summary(path):
        try:
            with open(path, 'rb') as stream:
                stream.seek(0, os.SEEK_END)
                if stream.tell() < 16:
                    return None
                stream.seek(-8, os.SEEK_END)
                if stream.read(8) != MAGIC:
                    return None
                stream.seek(0)
                summary = make_reader(stream).get_summary()
        except OSError as exc:
            raise _open_error(exc, path) from None
        except (McapError, ValueError, struct.error):
            return None
        if summary is None or summary.statistics is None:
            return None
        return summary

    def __enter__(self):
        """Return the reader."""
        return self

    def __exit__(self, *exc):
        """Nothing to release: files are opened per pass."""

    def __iter__(self):
        """Iterate over every message."""
        return self.messages()

    # ----------------------------------------------------------------------- topics
    def topics(self) -> Dict[str, str]:
        """Return ``{topic: message type}``."""
        out = {}
        for f in self.files:
            summary = self._summaries[f]
            if summary is not None:
                schemas, channels = summary.schemas, summary.channels
            else:
                scan = ScanResult(0)
                for _ in scan_mcap(f, scan):
                    pass
                schemas, channels = scan.schemas, scan.channels
            for channel in channels.values():
                schema = schemas.get(channel.schema_id)
                out[channel.topic] = schema.name if schema else ''
        return out

    def channels(self) -> Dict[str, dict]:
        """Return ``{topic: {'type', 'offered_qos_profiles', 'qos', 'topic_type_hash'}}``."""
        out = {}
        for f in self.files:
            summary = self._summaries[f]
            if summary is None:
                scan = ScanResult(0)
                for _ in scan_mcap(f, scan):
                    pass
                schemas, channels = scan.schemas, scan.channels
            else:
                schemas, channels = summary.schemas, summary.channels
            for channel in channels.values():
                schema = schemas.get(channel.schema_id)
                qos_text = channel.metadata.get('offered_qos_profiles', '')
                out[channel.topic] = {
                    'type': schema.name if schema else '',
                    'offered_qos_profiles': qos_text,
                    'qos': parse_qos_profiles(qos_text),
                    'topic_type_hash': channel.metadata.get('topic_type_hash', ''),
                    'definition': schema.data.decode('utf-8') if schema else '',
                }
        return out

    def message_counts(self) -> Dict[str, int]:
        """Return ``{topic: count}`` (from the statistics, or counted when truncated)."""
        counts: Dict[str, int] = {}
        for f in self.files:
            summary = self._summaries[f]
            if summary is not None:
                for cid, n in summary.statistics.channel_message_counts.items():
                    topic = summary.channels[cid].topic
                    counts[topic] = counts.get(topic, 0) + n
                for channel in summary.channels.values():
                    counts.setdefault(channel.topic, 0)
            else:
                scan = ScanResult(0)
                for record in scan_mcap(f, scan):
                    if isinstance(record, Message):
                        topic = scan.channels[record.channel_id].topic
                        counts[topic] = counts.get(topic, 0) + 1
                for channel in scan.channels.values():
                    counts.setdefault(channel.topic, 0)
        return counts

    @property
    def message_count(self) -> int:
        """Total number of readable messages."""
        return sum(self.message_counts().values())

    # ----------------------------------------------------------------------- messages
    def messages(self, topics: Union[None, str, Iterable[str]] = None, *,
                 start_ns: Optional[int] = None, end_ns: Optional[int] = None,
                 with_publish_time: bool = False) -> Iterator[Any]:
        """
        Yield the messages, optionally of some topics and in ``[start_ns, end_ns)``.

        With ``with_publish_time`` each item is ``(BagMessage, publish_time_ns)``.

        """
        wanted = None if topics is None else set([topics] if isinstance(topics, str)
                                                 else topics)
        for f in self.files:
            for schema, channel, message in self._file_messages(f):
                if wanted is not None and channel.topic not in wanted:
                    continue
                if start_ns is not None and message.log_time < start_ns:
                    continue
                if end_ns is not None and message.log_time >= end_ns:
                    continue
                item = BagMessage(channel.topic, schema.name if schema else '',
                                  message.log_time, message.data)
                yield (item, message.publish_time) if with_publish_time else item

    def _file_messages(self, path):
        if self._summaries[path] is not None:
            try:
                with open(path, 'rb') as stream:
                    yield from make_reader(stream).iter_messages(log_time_order=True)
            except OSError as exc:
                raise _open_error(exc, path) from None
            return
        scan = ScanResult(0)
        for record in scan_mcap(path, scan):
            if isinstance(record, Message):
                channel = scan.channels.get(record.channel_id)
                if channel is None:
                    continue
                yield scan.schemas.get(channel.schema_id), channel, record
        self.scan_errors[path] = scan.error

    def decoded_messages(self, topics: Optional[Iterable[str]] = None
                         ) -> Iterator[Tuple[BagMessage, Any]]:
        """
        Yield ``(BagMessage, decoded)`` decoded by ``mcap_ros2`` from the stored schemas.

        This needs no ROS installation: the decoder builds the types from the schema text.

        """
        from mcap_ros2.decoder import DecoderFactory
        factory = DecoderFactory()
        decoders: Dict[Tuple[Path, int], Any] = {}
        for f in self.files:
            for schema, channel, message in self._file_messages(f):
                if topics is not None and channel.topic not in topics:
                    continue
                key = (f, channel.schema_id)
                if key not in decoders:
                    decoders[key] = factory.decoder_for('cdr', schema)
                item = BagMessage(channel.topic, schema.name, message.log_time, message.data)
                yield item, decoders[key](message.data)

    # ----------------------------------------------------------------------- run data
    def metadata_records(self) -> Dict[str, dict]:
        """Return ``{name: dict}`` of the MCAP metadata records (``rosbag2`` included)."""
        out = {}
        for record in self._all_records(Metadata):
            out[record.name] = dict(record.metadata)
        return out

    def bag_information(self) -> Optional[dict]:
        """Return the bag information stored in the ``rosbag2`` metadata record, or None."""
        rec = self.metadata_records().get('rosbag2')
        if not rec or 'serialized_metadata' not in rec:
            return None
        return yaml.safe_load(rec['serialized_metadata'])

    def attachments(self) -> List[Tuple[str, str, bytes]]:
        """Return the attachments as a list of ``(name, media_type, data)``."""
        return [(a.name, a.media_type, a.data) for a in self._all_records(Attachment)]

    def statistics(self) -> List[Statistics]:
        """Return the MCAP statistics records of complete files (one per file)."""
        return [s.statistics for s in self._summaries.values() if s is not None and
                isinstance(s.statistics, Statistics)]

    def _all_records(self, kind):
        for f in self.files:
            if self._summaries[f] is not None:
                try:
                    with open(f, 'rb') as stream:
                        reader = make_reader(stream)
                        it = reader.iter_metadata() if kind is Metadata else \
                            reader.iter_attachments()
                        yield from it
                except OSError as exc:
                    raise _open_error(exc, f) from None
            else:
                for record in scan_mcap(f):
                    if isinstance(record, kind):
                        yield record


def message_class(msg_type: str) -> type:
    """Return the rclpy message class of ``'pkg/msg/Type'`` (imports the ROS package)."""
    import importlib

    from .msgdefs import normalize_type
    package, kind, name = normalize_type(msg_type).split('/')
    module = importlib.import_module(f'{package}.{kind}')
    return getattr(module, name)


def deserialize(data: bytes, msg_type: str) -> Any:
    """Deserialise CDR ``data`` into a message of ``msg_type`` with rclpy."""
    from rclpy.serialization import deserialize_message
    return deserialize_message(bytes(data), message_class(msg_type))
