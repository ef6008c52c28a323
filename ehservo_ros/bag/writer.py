"""
:class:`BagWriter`: a rosbag2 bag folder with one MCAP file, as ``ros2 bag record -s mcap``.

Layout written (rosbag2 Jazzy, ``rosbag2_storage_mcap``):

* ``<bag>/metadata.yaml``: ``rosbag2_bagfile_information`` version 9;
* ``<bag>/<bag>_0.mcap``: profile ``ros2``; one ``ros2msg`` schema per type with every
  dependency appended (80 ``=`` then ``MSG: pkg/Type``); one ``cdr`` channel per topic with
  ``offered_qos_profiles`` and ``topic_type_hash`` metadata; chunked messages with message
  indexes; a ``rosbag2`` metadata record holding the serialised bag information; a summary
  with statistics, chunk, attachment and metadata indexes.

Every chunk is handed to the operating system with one ``write`` call as soon as it is full,
so a process killed with ``kill -9`` leaves a file that readers accept up to its last
complete chunk (see :func:`ehservo_ros.bag.recover`). Memory is bounded by one chunk plus a
few dozen bytes of index per chunk written.
"""

import errno as _errno
import os
from pathlib import Path
import time
from typing import Any, Dict, Iterable, Optional, Union

from mcap.writer import CompressionType, Writer

from . import msgdefs
from ._metadata import bag_information, dump_information, write_metadata_file
from .errors import BagClosedError, BagError, BagExistsError, UnknownTopicError
from .qos import dump_qos_profiles, QosProfile

__all__ = ['BagWriter', 'DEFAULT_CHUNK_SIZE', 'PROFILE', 'LIBRARY']

DEFAULT_CHUNK_SIZE = 768 * 1024  # mcap::McapWriterOptions default, kept by rosbag2
PROFILE = 'ros2'
LIBRARY = 'ehservo_ros.bag (mcap-python)'
_COMPRESSION = {None: CompressionType.NONE, 'none': CompressionType.NONE,
                'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4}


class _FileSink:
    """Unbuffered binary sink: each ``write`` is one ``os.write`` loop, errors as OSError."""

    def __init__(self, fd):
        self._fd = fd
        self._pos = 0

    def write(self, data):
        view = memoryview(data)
        while view:
            done = os.write(self._fd, view)
            view = view[done:]
            self._pos += done
        return len(data)

    def tell(self):
        return self._pos

    def flush(self):
        pass


class BagWriter:
    """
    Write a rosbag2-compatible MCAP bag folder.

    Parameters
    ----------
    path : str or os.PathLike
        The bag folder to create. It must not exist: a bag is never overwritten.
    chunk_size : int
        Uncompressed chunk size [bytes] after which a chunk is written out.
    compression : {None, 'zstd', 'lz4'}
        MCAP chunk compression (rosbag2's default is none).
    custom_data : dict, optional
        ``custom_data`` of ``metadata.yaml`` (strings to strings).

    Raises
    ------
    BagExistsError
        ``path`` exists.
    BagError
        The folder or the file cannot be created (permissions, full disk, ...).

    Examples
    --------
    >>> with BagWriter('run1') as bag:                       # doctest: +SKIP
    ...     bag.add_topic('/x', 'std_msgs/msg/Float64')
    ...     bag.write('/x', cdr_bytes, log_time_ns=1)

    """

    def __init__(self, path: Union[str, Path], *, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 compression: Optional[str] = None,
                 custom_data: Optional[Dict[str, str]] = None):
        if compression not in _COMPRESSION:
            raise ValueError(f'compression = {compression!r} is not one of None, zstd, lz4')
        chunk_size = int(chunk_size)
        if chunk_size < 1024:
            raise ValueError(f'chunk_size = {chunk_size!r} is out of range: allowed >= 1024')
        self.path = Path(path)
        self.compression = compression
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self.mcap_name = f'{self.path.name}_0.mcap'
        self.mcap_path = self.path / self.mcap_name
        self._topics: Dict[str, dict] = {}  # name -> dict(type, channel, count, qos, hash)
        self._schemas: Dict[str, int] = {}  # type -> schema id
        self._count = 0
        self._start: Optional[int] = None
        self._end: Optional[int] = None
        self._closed = False
        self._failed = None
        self._fd = None
        self._create_folder()
        try:
            self._fd = os.open(self.mcap_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            # a file-like sink the mcap Writer accepts (it only calls write and tell)
            sink: Any = _FileSink(self._fd)
            self._mcap = Writer(sink, chunk_size=chunk_size,
                                compression=_COMPRESSION[compression])
            self._mcap.start(profile=PROFILE, library=LIBRARY)
        except OSError as exc:
            self._abort_open()
            raise self._bag_error(exc, 'cannot create the bag file') from None

    def _create_folder(self):
        if self.path.exists():
            raise BagExistsError(_errno.EEXIST, 'bag exists, refusing to overwrite it',
                                 str(self.path))
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            if not self.path.parent.is_dir():
                raise NotADirectoryError(_errno.ENOTDIR, 'not a folder', str(self.path.parent))
        except OSError as exc:
            raise self._bag_error(exc, 'cannot create the bag folder', self.path) from None
        try:
            self.path.mkdir()
        except FileExistsError:
            raise BagExistsError(_errno.EEXIST, 'bag exists, refusing to overwrite it',
                                 str(self.path)) from None
        except OSError as exc:
            raise self._bag_error(exc, 'cannot create the bag folder', self.path) from None

    def _abort_open(self):
        self._closed = True
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def _bag_error(self, exc, what, filename=None):
        reason = exc.strerror or str(exc)
        if exc.errno in (_errno.ENOSPC, _errno.EFBIG, _errno.EDQUOT):
            reason += ' (the disk or the file size limit is full)'
        return BagError(exc.errno, f'{what}: {reason}', str(filename or self.mcap_path))

    # ----------------------------------------------------------------------- properties
    @property
    def closed(self) -> bool:
        """Tell whether :meth:`finish` ran (or opening failed)."""
        return self._closed

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._count

    @property
    def topic_counts(self) -> Dict[str, int]:
        """``{topic: messages written}``."""
        return {name: t['count'] for name, t in self._topics.items()}

    @property
    def topics(self) -> Dict[str, str]:
        """``{topic: message type}`` of every topic added."""
        return {name: t['type'] for name, t in self._topics.items()}

    # ----------------------------------------------------------------------- writing
    def _check_open(self):
        if self._closed:
            raise BagClosedError(f'bag {str(self.path)!r} is finished')
        if self._failed is not None:
            raise self._failed

    def _guard(self, func, *args, **kwargs):
        try:
            return func(*args, **kwargs)
        except OSError as exc:
            self._failed = self._bag_error(exc, 'writing the bag failed')
            raise self._failed from None

    def add_topic(self, name: str, msg_type: str, *, qos: Optional[Iterable[QosProfile]] = None,
                  definition: Optional[str] = None, type_hash: Optional[str] = None) -> int:
        """
        Add a topic (an MCAP channel and, for a new type, its schema); return the channel id.

        Parameters
        ----------
        name : str
            Topic name, e.g. ``'/joint_states'``.
        msg_type : str
            ``'pkg/msg/Type'`` (``'pkg/Type'`` accepted).
        qos : QosProfile or list of QosProfile or str, optional
            The offered QoS of the topic's publishers (default: one reliable, volatile,
            keep-last 10 profile), or an ``offered_qos_profiles`` string as stored.
        definition : str, optional
            The ``ros2msg`` schema text; default: built from the installed ``.msg`` files.
        type_hash : str, optional
            ``RIHS01_...``; default: from the installed type description.

        Raises
        ------
        ValueError
            The topic exists with another type, or the type name is malformed.
        DefinitionNotFoundError
            No definition was given and none is installed.

        """
        self._check_open()
        msg_type = msgdefs.normalize_type(msg_type)
        if name in self._topics:
            if self._topics[name]['type'] != msg_type:
                raise ValueError(f'topic {name!r} is already in the bag as '
                                 f'{self._topics[name]["type"]}, not {msg_type}')
            return self._topics[name]['channel']
        if qos is None:
            qos = [QosProfile()]
        elif isinstance(qos, QosProfile):
            qos = [qos]
        qos_text = qos if isinstance(qos, str) else dump_qos_profiles(qos)
        if type_hash is None:
            type_hash = msgdefs.type_hash(msg_type)
        if msg_type not in self._schemas:
            text = definition if definition is not None else msgdefs.message_definition(msg_type)
            self._schemas[msg_type] = self._guard(
                self._mcap.register_schema, name=msg_type, encoding='ros2msg',
                data=text.encode('utf-8'))
        channel = self._guard(
            self._mcap.register_channel, topic=name, message_encoding='cdr',
            schema_id=self._schemas[msg_type],
            metadata={'offered_qos_profiles': qos_text, 'topic_type_hash': type_hash})
        self._topics[name] = {'type': msg_type, 'channel': channel, 'count': 0,
                              'qos': qos_text, 'hash': type_hash}
        return channel

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: Optional[int] = None, sequence: int = 0) -> None:
        """
        Write one serialised (CDR) message.

        Parameters
        ----------
        topic : str
            A topic added with :meth:`add_topic`.
        data : bytes
            The CDR bytes as ``rclpy.serialization.serialize_message`` makes them.
        log_time_ns : int
            Receive time [ns] (the recorder node's clock; sim time in lockstep).
        publish_time_ns : int, optional
            Send time [ns]; defaults to ``log_time_ns``.
        sequence : int
            Publisher sequence number, 0 if unknown.

        Raises
        ------
        UnknownTopicError
            ``topic`` was not added.
        BagError
            The write failed (e.g. the disk is full); the bag keeps what was written before.

        """
        self._check_open()
        entry = self._topics.get(topic)
        if entry is None:
            raise UnknownTopicError(f'topic {topic!r} was not added to the bag')
        log_time_ns = int(log_time_ns)
        if log_time_ns < 0:
            raise ValueError(f'log_time_ns = {log_time_ns} must be >= 0')
        publish = log_time_ns if publish_time_ns is None else int(publish_time_ns)
        self._guard(self._mcap.add_message, channel_id=entry['channel'], log_time=log_time_ns,
                    data=bytes(data), publish_time=publish, sequence=int(sequence))
        entry['count'] += 1
        self._count += 1
        if self._start is None or log_time_ns < self._start:
            self._start = log_time_ns
        if self._end is None or log_time_ns > self._end:
            self._end = log_time_ns

    def add_metadata(self, name: str, data: Dict[str, str]) -> None:
        """Add an MCAP metadata record ``name`` holding ``data`` (a str-to-str mapping)."""
        self._check_open()
        if name == 'rosbag2':
            raise ValueError('metadata name "rosbag2" is reserved for the bag information')
        clean = {str(k): str(v) for k, v in dict(data).items()}
        self._guard(self._mcap.add_metadata, name=str(name), data=clean)

    def add_attachment(self, name: str, data: bytes,
                       media_type: str = 'application/octet-stream', *,
                       log_time_ns: Optional[int] = None,
                       create_time_ns: Optional[int] = None) -> None:
        """Add an MCAP attachment (e.g. a parameter file of the run)."""
        self._check_open()
        now = time.time_ns()
        if isinstance(data, str):
            data = data.encode('utf-8')
        self._guard(self._mcap.add_attachment,
                    create_time=int(now if create_time_ns is None else create_time_ns),
                    log_time=int(now if log_time_ns is None else log_time_ns),
                    name=str(name), media_type=str(media_type), data=bytes(data))

    # ----------------------------------------------------------------------- finishing
    def information(self) -> dict:
        """Return the ``rosbag2_bagfile_information`` mapping for what was written so far."""
        start = self._start or 0
        end = self._end or 0
        return bag_information(
            files=[{'path': self.mcap_name, 'start_ns': start, 'end_ns': end,
                    'message_count': self._count}],
            topics=[{'name': name, 'type': t['type'], 'offered_qos_profiles': t['qos'],
                     'type_hash': t['hash'], 'message_count': t['count']}
                    for name, t in self._topics.items()],
            custom_data=self.custom_data)

    def finish(self) -> None:
        """
        Write the summary, close the file and write ``metadata.yaml``; safe to call twice.

        Raises
        ------
        BagError
            The summary or the metadata could not be written (e.g. full disk); the MCAP data
            written before stays readable by the tolerant reader and :func:`recover`.

        """
        if self._closed:
            return
        self._closed = True
        failed = self._failed
        try:
            if failed is None:
                info = self.information()
                self._mcap.add_metadata(
                    name='rosbag2', data={'serialized_metadata': dump_information(info)})
                self._mcap.finish()
        except OSError as exc:
            failed = self._bag_error(exc, 'finishing the bag failed')
        finally:
            if self._fd is not None:
                try:
                    os.fsync(self._fd)
                except OSError:
                    pass
                os.close(self._fd)
                self._fd = None
        if failed is not None:
            raise failed
        write_metadata_file(self.path, info)

    def __enter__(self):
        """Return the writer."""
        return self

    def __exit__(self, exc_type, exc, tb):
        """Finish the bag, also when the block raised."""
        try:
            self.finish()
        except BagError:
            if exc_type is None:
                raise

    def __del__(self):
        """Close the file descriptor of a writer that was never finished (no summary)."""
        fd = getattr(self, '_fd', None)
        if fd is not None:
            try:
                os.close(fd)
            except OSError:
                pass
