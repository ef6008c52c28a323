"""
Read a bag into numpy arrays: the joint states, the valve command, the reference, diagnostics.

A bag is a rosbag2 folder (``metadata.yaml`` and one or more ``.mcap`` files) or a bare
``.mcap`` file. Records are read with the project's :class:`ehservo_ros.bag.BagReader` (which
tolerates a bag cut short, e.g. by ``kill -9``: it is read up to its last complete chunk and
:attr:`BagData.truncated` says so) and decoded with the ``rosbags`` typestore of ROS 2 Jazzy
(types unknown to it are registered from the definition stored in the bag).

Times are seconds: the message's ``header.stamp`` when it has a non-zero one (the plant's time
for joint states), else the log time. Nothing here imports rclpy.
"""

from dataclasses import dataclass, field
import json
from pathlib import Path
import re

from mcap.reader import make_reader
import numpy as np
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
import yaml

from ..bag.errors import BagError
from ..bag.reader import BagMessage, BagReader

__all__ = [
    'DEFAULT_TOPICS',
    'AnalysisError',
    'Series',
    'BagData',
    'read_bag',
    'bag_files',
    'command_latencies',
]

# Role -> topic name; the stack's conventions (issue 4). A topic of a known role missing under
# this name is looked up by message type instead (see ``_ROLE_TYPES``).
DEFAULT_TOPICS = {
    'joint_states': '/joint_states',
    'valve_command': '/valve_command',
    'reference': '/reference',
    'diagnostics': '/diagnostics',
    'friction': '/plant/friction_torque',
    'setpoint': '/setpoint',
}

_ROLE_TYPES = {
    'joint_states': ('sensor_msgs/msg/JointState',),
    'diagnostics': ('diagnostic_msgs/msg/DiagnosticArray',),
}

_SEPARATOR = re.compile(r'^={80}\s*$', re.MULTILINE)


class AnalysisError(ValueError):
    """
    A path is not a readable bag, or holds none of the topics the analysis needs.

    Not an :class:`ehservo_ros.bag.BagError` (an ``OSError`` of bag I/O): it also covers a
    readable bag that lacks the data the analysis needs. An I/O ``BagError`` while reading
    is re-raised as this class with the path in the message.

    """


@dataclass
class Series:
    """
    One topic as arrays.

    Attributes
    ----------
    topic, msgtype : str
        Topic name and ROS type (``pkg/msg/Type``).
    t : numpy.ndarray
        Sample times [s] (header stamp if set, else log time).
    t_ns : numpy.ndarray
        The same as int64 nanoseconds (exact: subtract these before converting a
        wall-clock epoch to float seconds).
    log_t : numpy.ndarray
        Log times [s].
    fields : dict
        Field name -> float array, e.g. ``position``, ``velocity``, ``effort`` for joint
        states, ``data`` for a scalar, ``r``, ``rd``, ``rdd``, ``rddd`` for a reference.

    """

    topic: str
    msgtype: str
    t: np.ndarray
    log_t: np.ndarray
    fields: dict
    t_ns: np.ndarray = None

    def __len__(self):
        """Return the number of samples."""
        return len(self.t)


@dataclass
class BagData:
    """
    What the analysis knows about one bag.

    Attributes
    ----------
    path : pathlib.Path
        The bag (folder or ``.mcap`` file).
    name : str
        The bag's name (folder name or file stem).
    series : dict
        Role (``joint_states``, ``valve_command``, ``reference``, ``friction``) -> Series.
    diagnostics : list
        ``(t, name, message, {key: value})`` for every diagnostic status recorded.
    topics : dict
        Every topic in the bag -> (type, message count).
    metadata : dict
        MCAP metadata records (name -> dict) and rosbag2 ``custom_data`` (under
        ``'rosbag2.custom_data'``).
    attachments : dict
        Attachment name -> bytes.
    truncated : bool
        The bag ended before its footer (read up to the last complete record).
    undecoded : int
        Messages of the analysed topics that could not be decoded (skipped).

    """

    path: Path
    name: str
    series: dict = field(default_factory=dict)
    diagnostics: list = field(default_factory=list)
    topics: dict = field(default_factory=dict)
    metadata: dict = field(default_factory=dict)
    attachments: dict = field(default_factory=dict)
    truncated: bool = False
    undecoded: int = 0


def bag_files(path):
    """Return the ``.mcap`` files of a bag (folder or file) in order; AnalysisError if none."""
    path = Path(path)
    if path.is_file():
        if path.suffix != '.mcap':
            raise AnalysisError(f'{path}: not an .mcap file or a rosbag2 folder')
        return [path]
    if not path.is_dir():
        raise AnalysisError(f'{path}: no such bag (expected a rosbag2 folder or an .mcap file)')
    meta = path / 'metadata.yaml'
    files = []
    if meta.is_file():
        info = _read_metadata_yaml(meta)
        files = [path / p for p in info.get('relative_file_paths', []) or []]
        files = [f for f in files if f.suffix == '.mcap' and f.is_file()]
    if not files:
        files = sorted(path.glob('*.mcap'))
    if not files:
        raise AnalysisError(f'{path}: no .mcap file in this folder')
    return files


def _read_metadata_yaml(meta):
    try:
        doc = yaml.safe_load(meta.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise AnalysisError(f'{meta}: unreadable rosbag2 metadata ({exc})') from None
    return doc.get('rosbag2_bagfile_information', {}) or {}


class _Decoder:
    """CDR decoding with the Jazzy typestore, learning unknown types from their schema text."""

    def __init__(self):
        self.store = get_typestore(Stores.ROS2_JAZZY)
        self.failed = set()

    def ensure(self, name, text):
        if name in self.store.fielddefs or name in self.failed:
            return name not in self.failed
        try:
            blocks = _SEPARATOR.split(text)
            types = dict(get_types_from_msg(blocks[0], name))
            for block in blocks[1:]:
                block = block.strip()
                if block.startswith('MSG:'):
                    head, _, body = block.partition('\n')
                    sub = head[4:].strip()
                    if '/msg/' not in sub:
                        sub = sub.replace('/', '/msg/', 1)
                    types.update(get_types_from_msg(body, sub))
            self.store.register(types)
        except Exception:  # noqa: B902 - any schema we cannot parse is skipped, and counted
            self.failed.add(name)
            return False
        return True

    def decode(self, data, name):
        return self.store.deserialize_cdr(data, name)


def _header_ns(msg):
    """Return the message's header stamp [ns], or None for a message without a header."""
    header = getattr(msg, 'header', None)
    if header is None:
        return None
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _series_times(headers, logs):
    """
    Return the sample times [ns] of one topic: header stamps, or log times.

    A topic whose header stamps are all zero (a publisher that does not fill them) falls
    back to log times; otherwise every stamp counts, zero included (a lockstep plant's
    first sample is stamped t = 0, and its log time can be a later sim time).
    """
    if any(h for h in headers if h is not None):
        return [h if h is not None else log for h, log in zip(headers, logs)]
    return list(logs)


def _duration_ns(duration):
    return duration.sec * 1_000_000_000 + duration.nanosec


def _first(seq):
    return float(seq[0]) if len(seq) else float('nan')


def _extract(msg, msgtype, joint):
    """Return ``{field: float}`` for one message of a supported type (None if unsupported)."""
    if msgtype == 'sensor_msgs/msg/JointState':
        idx = 0
        if joint is not None and joint in list(msg.name):
            idx = list(msg.name).index(joint)

        def pick(seq):
            return float(seq[idx]) if len(seq) > idx else float('nan')
        return {'position': pick(msg.position), 'velocity': pick(msg.velocity),
                'effort': pick(msg.effort)}
    if msgtype == 'trajectory_msgs/msg/JointTrajectory':
        if not msg.points:
            return None
        if len(msg.points) > 2:
            # a reference batch (docs/interface.md): every point but the closing one is a
            # sample, at the stamp + its time_from_start; :func:`_unbatch` spreads them
            return {_BATCH: [(_duration_ns(p.time_from_start), _first(p.positions),
                              _first(p.velocities), _first(p.accelerations))
                             for p in msg.points[:-1]]}
        msg, msgtype = msg.points[0], 'trajectory_msgs/msg/JointTrajectoryPoint'
    if msgtype == 'trajectory_msgs/msg/JointTrajectoryPoint':
        return {'r': _first(msg.positions), 'rd': _first(msg.velocities),
                'rdd': _first(msg.accelerations)}
    if msgtype.endswith('MultiArray'):
        labels = [d.label for d in msg.layout.dim]
        data = [float(v) for v in msg.data]
        if len(labels) == len(data) and labels:
            return dict(zip(labels, data))
        return {'data': data[0] if data else float('nan')}
    for attr in ('data', 'point', 'vector'):
        value = getattr(msg, attr, None)
        if value is None:
            continue
        if attr == 'data':
            try:
                return {'data': float(value)}
            except (TypeError, ValueError):
                return None
        return {'data': float(value.x)}
    return None


_BATCH = '_batch'


def _unbatch(ts, logs, rows):
    """
    Spread reference batches into samples: ``(stamps, log times, rows)`` one per period.

    A batch's samples count up to the next message's stamp: the newer message replaces the
    older one's prediction from its own first instant (the command node's convention). A
    message that is not a batch is one sample at its stamp.
    """
    order = sorted(range(len(rows)), key=lambda i: ts[i] if ts[i] is not None else logs[i])
    out_t, out_log, out_rows = [], [], []
    for pos, i in enumerate(order):
        start = ts[i] if ts[i] is not None else logs[i]
        nxt = order[pos + 1] if pos + 1 < len(order) else None
        end = None if nxt is None else (ts[nxt] if ts[nxt] is not None else logs[nxt])
        samples = rows[i].get(_BATCH)
        if samples is None:
            samples = [(0, rows[i].get('r', np.nan), rows[i].get('rd', np.nan),
                        rows[i].get('rdd', np.nan))]
        for offset, r, rd, rdd in samples:
            if end is not None and start + offset >= end and offset:
                break
            out_t.append(start + offset)
            out_log.append(logs[i])
            out_rows.append({'r': r, 'rd': rd, 'rdd': rdd})
    return out_t, out_log, out_rows


def _assign(topic, msgtype, wanted, roles, by_topic, raw, diag_rows):
    """
    Return the role of a newly seen topic (None if it plays none).

    A topic named as the role wants takes the role even from one that had it by type only.
    """
    for role, name in wanted.items():
        if topic == name:
            old = roles.get(role)
            if old is not None:
                by_topic[old[0]] = None
                raw.pop(role, None)
                if role == 'diagnostics':
                    diag_rows.clear()
            roles[role] = (topic, 'name')
            return role
    for role, types in _ROLE_TYPES.items():
        if msgtype in types and role not in roles:
            roles[role] = (topic, 'type')
            return role
    return None


def read_bag(path, topics=None, joint=None):
    """
    Read the analysed topics of a bag into arrays, through the project's ``BagReader``.

    Parameters
    ----------
    path : str or pathlib.Path
        A rosbag2 folder or a bare ``.mcap`` file.
    topics : dict, optional
        Role -> topic name, overriding :data:`DEFAULT_TOPICS` for the roles given.
    joint : str, optional
        Joint name to take from multi-joint ``JointState`` messages (default: the first).

    Returns
    -------
    BagData

    Raises
    ------
    AnalysisError
        The path is not a bag, cannot be read, or no joint states were found.

    """
    path = Path(path)
    bag_files(path)
    wanted = dict(DEFAULT_TOPICS)
    wanted.update(topics or {})
    data = BagData(path=path, name=path.stem if path.is_file() else path.name)
    try:
        _read(BagReader(path), data, wanted, joint)
    except BagError as exc:
        raise AnalysisError(f'{path}: {exc.strerror or exc}') from None
    if 'joint_states' not in data.series:
        found = ', '.join(sorted(data.topics)) or 'none'
        if data.truncated and not data.topics:
            raise AnalysisError(f'{path}: the bag ends before its first complete chunk: no '
                                'message can be read')
        raise AnalysisError(f'{path}: no joint states (sensor_msgs/msg/JointState on '
                            f'{wanted["joint_states"]}); topics in the bag: {found}')
    return data


def _messages(reader):
    """
    Yield the bag's messages as :class:`ehservo_ros.bag.BagMessage`, in any order.

    A truncated bag goes through ``BagReader.messages`` (its tolerant scan). A complete one
    is read with ``mcap``'s indexed reader in file order: the analysis sorts by stamp anyway,
    and ``BagReader``'s log-time merge costs more than the decoding here.
    """
    if reader.truncated:
        yield from reader.messages()
        return
    for file in reader.files:
        with open(file, 'rb') as stream:
            for schema, channel, message in make_reader(stream).iter_messages(
                    log_time_order=False):
                yield BagMessage(channel.topic, schema.name if schema else '',
                                 message.log_time, message.data)


def _read(reader, data, wanted, joint):
    data.truncated = bool(reader.truncated)
    custom = (reader.metadata or {}).get('custom_data') or {}
    if custom:
        data.metadata['rosbag2.custom_data'] = dict(custom)
    data.metadata.update(reader.metadata_records())
    for name, _media, blob in reader.attachments():
        data.attachments[name] = bytes(blob)
    channels = reader.channels()
    counts = dict.fromkeys(channels, 0)
    decoder = _Decoder()
    roles, by_topic, raw, diag_rows = {}, {}, {}, []
    for item in _messages(reader):
        topic, name = item.topic, item.msg_type
        counts[topic] = counts.get(topic, 0) + 1
        if topic not in by_topic:
            by_topic[topic] = _assign(topic, name, wanted, roles, by_topic, raw, diag_rows)
        role = by_topic[topic]
        if role is None:
            continue
        definition = channels.get(topic, {}).get('definition', '')
        if not decoder.ensure(name, definition):
            data.undecoded += 1
            continue
        try:
            msg = decoder.decode(item.data, name)
        except Exception:  # noqa: B902 - a corrupt message is skipped and counted
            data.undecoded += 1
            continue
        header_ns = _header_ns(msg)
        stamp = header_ns if header_ns else item.log_time_ns
        if role == 'diagnostics':
            for st in getattr(msg, 'status', []):
                values = {kv.key: kv.value for kv in st.values}
                diag_rows.append((stamp * 1e-9, st.name, st.message, values))
            continue
        row = _extract(msg, name, joint)
        if row is None:
            data.undecoded += 1
            continue
        entry = raw.setdefault(role, (topic, name, [], [], []))
        entry[2].append(header_ns)
        entry[3].append(item.log_time_ns)
        entry[4].append(row)
    data.diagnostics = diag_rows
    data.topics = {t: (channels.get(t, {}).get('type', ''), n) for t, n in counts.items()}
    for role, (topic, msgtype, ts, logs, rows) in raw.items():
        if any(_BATCH in row for row in rows):
            ts, logs, rows = _unbatch(ts, logs, rows)
        keys = sorted({k for row in rows for k in row})
        arrays = {k: np.array([row.get(k, np.nan) for row in rows], dtype=float)
                  for k in keys}
        t_ns = np.asarray(_series_times(ts, logs), dtype=np.int64)
        order = np.argsort(t_ns, kind='stable')
        t_ns = t_ns[order]
        log_t = np.asarray(logs, dtype=np.int64)[order] * 1e-9
        data.series[role] = Series(topic, msgtype, t_ns * 1e-9, log_t,
                                   {k: v[order] for k, v in arrays.items()}, t_ns)
        if role == 'reference' and 'r' not in data.series[role].fields:
            fields = data.series[role].fields
            for alias in ('data', 'position', 'positions'):
                if alias in fields:
                    fields['r'] = fields[alias]
                    break


def metadata_texts(data):
    """Return every stored configuration text of a bag: ``[(source, text)]``."""
    out = []
    for name, blob in data.attachments.items():
        try:
            out.append((f'attachment {name}', blob.decode()))
        except UnicodeDecodeError:
            continue
    for name, mapping in data.metadata.items():
        for key, value in mapping.items():
            out.append((f'metadata {name}.{key}', str(value)))
    return out


def parse_text(text):
    """Parse a YAML or JSON configuration text; return the object or None."""
    try:
        return json.loads(text)
    except ValueError:
        pass
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return None


def command_latencies(data):
    """
    Return the per-step command latency [s] of a real-time bag, in step order.

    The n-th valve command answers the n-th joint state (the controller answers every state
    once and in order, docs/interface.md); its latency is its log time (when the recorder,
    beside the plant, received it) minus the state's stamp (the plant's wall clock at
    publication). An approximation of the plant's own measurement
    (``latency_p50_us``/``p99_us`` of its diagnostics): the recorder is a third reader.
    Input of :func:`ehservo_ros.core.timing.fit_latencies`.

    Parameters
    ----------
    data : BagData
        A bag read by :func:`read_bag` with joint states and valve commands.

    Returns
    -------
    numpy.ndarray

    """
    try:
        states, cmds = data.series['joint_states'], data.series['valve_command']
    except KeyError as exc:
        raise AnalysisError(f'{data.path}: no {exc.args[0]} recorded: no command latency') \
            from None
    n = min(len(states), len(cmds))
    # float epoch seconds resolve 0.24 us: enough for a latency
    return np.asarray(cmds.log_t[:n], dtype=float) - np.asarray(states.t[:n], dtype=float)
