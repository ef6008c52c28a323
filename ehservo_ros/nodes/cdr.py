"""
The loop's messages as serialised CDR bytes: trajectories as numpy arrays, joint states.

rclpy builds one Python object per trajectory point (and one per ``time_from_start``) to
publish a ``JointTrajectory`` and again to hand one to a subscriber: 0.3-0.5 ms at each
end for the 31 points of a reference batch, 0.1-0.2 ms for a 12-point command horizon, 3 to
7 times what the bytes cost (``python benchmarks/trajectory_codec.py``; docs/realtime.md,
"The messages as bytes"). The loop sends one batch every tenth
period and one horizon every fifth, so those objects took several percent of a core in
the command node, the controller and the plant each. rclpy publishes ``bytes`` as they are
(``Publisher.publish``) and gives a ``raw=True`` subscription the bytes it got: the nodes
write and read these messages here, with numpy, and the conventions built on them
(:mod:`~ehservo_ros.nodes.refmsg`, :mod:`~ehservo_ros.nodes.horizon`) read a
:class:`TrajectoryArrays`, from bytes or from a message object alike.

The format is what rmw_fastrtps writes: a 4-byte encapsulation header (``00 01 00 00``:
plain CDR, little-endian), then the fields in order, each aligned to its own size counted
from the end of the header. A string is its length with the terminating NUL, the bytes and
the NUL; a sequence is its count, then its elements (the doubles aligned to 8 only when
there is one). Padding is written as zeros; bytes after the message are ignored, as the
middleware ignores them (``rclpy.serialization.serialize_message`` returns some). Both
directions are checked against ``rclpy.serialization`` in test/test_cdr.py.

Only trajectories whose points all have the same number of positions, velocities,
accelerations and efforts are arrays; every convention of the loop is such a trajectory,
and anything else (or bytes that are not a ``JointTrajectory``) raises :class:`CdrError`,
a ``ValueError``, for the caller to refuse the message.
"""

import functools
import struct
from typing import NamedTuple, Sequence, Tuple

import numpy as np

__all__ = [
    'CdrError',
    'TrajectoryArrays',
    'FIELDS',
    'encode_trajectory',
    'decode_trajectory',
    'trajectory_arrays',
    'JointStateData',
    'JointStateCodec',
]

# plain CDR, little-endian (RTPS encapsulation identifier CDR_LE, options 0)
ENCAPSULATION = b'\x00\x01\x00\x00'
_HEAD = len(ENCAPSULATION)
_U32 = struct.Struct('<I')
_TIME = struct.Struct('<iI')
_NS = 1_000_000_000
# the per-point double sequences of trajectory_msgs/JointTrajectoryPoint, in wire order
FIELDS = ('positions', 'velocities', 'accelerations', 'effort')


class CdrError(ValueError):
    """Bytes or a message that are not a trajectory of points alike."""


class TrajectoryArrays(NamedTuple):
    """
    A ``JointTrajectory`` whose points are alike, as arrays.

    ``positions``, ``velocities``, ``accelerations`` and ``effort`` are float arrays of shape
    (points, values per point); ``time_ns`` is each point's ``time_from_start`` [ns].
    """

    stamp_ns: int
    frame_id: str
    joint_names: Tuple[str, ...]
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    effort: np.ndarray
    time_ns: np.ndarray

    @property
    def points(self) -> int:
        """Return the number of points."""
        return len(self.time_ns)


def _layout(start, counts):
    """
    Return the offsets of one point that starts at ``start`` (from the header's end).

    ``(count offsets, first-value offsets or -1, time offset, end)`` for the four
    sequences of ``counts`` values each.
    """
    pos, count_at, data_at = start, [], []
    for k in counts:
        pos += -pos % 4
        count_at.append(pos)
        pos += 4
        if k:
            pos += -pos % 8
            data_at.append(pos)
            pos += 8 * k
        else:
            data_at.append(-1)
    pos += -pos % 4
    return count_at, data_at, pos, pos + 8


class _Points(NamedTuple):
    """Where ``n`` alike points lie, as indices into 4- and 8-byte views of the message."""

    counts: np.ndarray   # u32 indices of the 4 n counts, field by field
    expected: np.ndarray  # the count each of them holds
    values: tuple        # per field: f64 indices (n, k), or None when k = 0
    times: np.ndarray    # u32 indices of (sec, nanosec) per point, (n, 2)
    end: int             # where the last point ends (from the header's end)


@functools.lru_cache(maxsize=64)
def _points(first, n, counts):
    """
    Return the :class:`_Points` of ``n`` points of ``counts`` values from ``first`` on.

    Cached and read-only: the loop's messages keep their shape. A point's layout depends
    only on where it starts modulo 8 (each start is a multiple of 4: two layouts at most).
    """
    rel = {}
    for key in (0, 4):
        c, d, t, end = _layout(key, counts)
        rel[key] = (np.array(c) - key, np.array(d) - key, t - key, end - key)
    starts = np.empty(n, dtype=np.int64)
    pos = first
    for i in range(n):
        starts[i] = pos
        pos += rel[pos % 8][3]
    keys = starts % 8
    counts_at = np.empty((4, n), dtype=np.int64)
    data_at = np.empty((4, n), dtype=np.int64)
    times_at = np.empty(n, dtype=np.int64)
    for key, (c, d, t, _) in rel.items():
        at = keys == key
        counts_at[:, at] = c[:, None] + starts[at]
        data_at[:, at] = d[:, None] + starts[at]
        times_at[at] = t + starts[at]
    values = tuple(data_at[j][:, None] // 8 + np.arange(k) if k else None
                   for j, k in enumerate(counts))
    out = _Points((counts_at // 4).ravel(), np.repeat(np.array(counts, dtype='<u4'), n),
                  values, times_at[:, None] // 4 + np.arange(2), pos)
    for a in (out.counts, out.expected, out.times, *(v for v in values if v is not None)):
        a.flags.writeable = False
    return out


def _split_ns(ns):
    """Return ``(sec, nanosec)`` of ``ns``; :class:`CdrError` beyond an int32 of seconds."""
    sec, nsec = divmod(int(ns), _NS)
    if not -2 ** 31 <= sec < 2 ** 31:
        raise CdrError(f'{ns} ns is beyond the int32 seconds of a ROS time')
    return sec, nsec


def _string(text):
    data = str(text).encode('utf-8')
    if b'\x00' in data:
        raise CdrError(f'a CDR string cannot hold a NUL character: {text!r}')
    return data + b'\x00'


def encode_trajectory(stamp_ns: int, joint_names: Sequence[str], *, time_ns: Sequence[int],
                      positions=None, velocities=None, accelerations=None, effort=None,
                      frame_id: str = '') -> bytes:
    """
    Return a serialised ``trajectory_msgs/JointTrajectory``.

    Parameters
    ----------
    stamp_ns : int
        ``header.stamp`` [ns].
    joint_names : sequence of str
        ``joint_names``.
    time_ns : sequence of int
        Each point's ``time_from_start`` [ns] (one per point).
    positions, velocities, accelerations, effort : array_like, optional
        The points' values, shape (points,) for one value each or (points, k); None: empty.
    frame_id : str
        ``header.frame_id``.

    """
    times = np.asarray(time_ns, dtype=np.int64).ravel()
    n = times.size
    values = []
    for name, v in zip(FIELDS, (positions, velocities, accelerations, effort)):
        a = np.zeros((n, 0)) if v is None else np.asarray(v, dtype='<f8')
        if a.ndim < 2:
            # one value per point; no point: no value either
            a = a.reshape(n, -1) if a.size else np.zeros((n, 0))
        if a.shape[0] != n:
            raise CdrError(f'{name} has {a.shape[0]} points, time_ns {n}')
        values.append(a)
    frame = _string(frame_id)
    head = bytearray(_TIME.pack(*_split_ns(stamp_ns)) + _U32.pack(len(frame)) + frame)
    names = [_string(x) for x in joint_names]
    head += bytes(-len(head) % 4) + _U32.pack(len(names))
    for s in names:
        head += bytes(-len(head) % 4) + _U32.pack(len(s)) + s
    head += bytes(-len(head) % 4) + _U32.pack(n)
    at = _points(len(head), n, tuple(a.shape[1] for a in values))
    buf = bytearray(_HEAD + at.end)
    buf[:_HEAD] = ENCAPSULATION
    buf[_HEAD:_HEAD + len(head)] = head
    u32 = np.frombuffer(buf, dtype='<u4', offset=_HEAD, count=at.end // 4)
    f64 = np.frombuffer(buf, dtype='<f8', offset=_HEAD, count=at.end // 8)
    u32[at.counts] = at.expected
    for index, a in zip(at.values, values):
        if index is not None:
            f64[index] = a
    sec = times // _NS
    if n and not (-2 ** 31 <= sec.min() and sec.max() < 2 ** 31):
        raise CdrError('a time_from_start is beyond the int32 seconds of a ROS duration')
    u32[at.times] = np.stack((sec, times % _NS), axis=1).astype('<i4').view('<u4')
    return bytes(buf)


class _Reader:
    """Read the fields before the points, checking every length against what is left."""

    def __init__(self, data):
        if bytes(data[:2]) != ENCAPSULATION[:2]:
            raise CdrError(f'not little-endian plain CDR: encapsulation '
                           f'{bytes(data[:4]).hex()!r}')
        self.data = data
        self.size = len(data) - _HEAD
        self.pos = 0

    def take(self, fmt):
        self.pos += -self.pos % 4
        if self.pos + fmt.size > self.size:
            raise CdrError(f'the message ends at byte {self.size}, {fmt.size} more were '
                           f'expected at {self.pos}')
        value = fmt.unpack_from(self.data, _HEAD + self.pos)
        self.pos += fmt.size
        return value

    def count(self, least):
        """Read a sequence's count; refuse one that its ``least``-byte elements cannot fill."""
        n = self.take(_U32)[0]
        if n * least > self.size - self.pos:
            raise CdrError(f'a sequence of {n} elements at {self.pos} does not fit in the '
                           f'{self.size}-byte message')
        return n

    def string(self):
        n = self.count(1)
        start = _HEAD + self.pos
        if n == 0 or self.data[start + n - 1] != 0:
            raise CdrError(f'the string at {self.pos} is not terminated')
        try:
            text = bytes(self.data[start:start + n - 1]).decode('utf-8')
        except UnicodeDecodeError as exc:
            raise CdrError(f'the string at {self.pos} is not UTF-8: {exc}') from None
        self.pos += n
        return text

    def point_counts(self):
        """Return the four sequence counts of the point here (the position is not moved)."""
        pos = self.pos
        counts = []
        for _ in FIELDS:
            k = self.count(8)
            counts.append(k)
            if k:
                self.pos += -self.pos % 8 + 8 * k
        self.pos = pos
        return counts


def decode_trajectory(data: bytes) -> TrajectoryArrays:
    """Return the trajectory in ``data`` (:class:`CdrError`: none, or its points unlike)."""
    r = _Reader(data)
    sec, nsec = r.take(_TIME)
    frame_id = r.string()
    names = tuple(r.string() for _ in range(r.count(5)))
    # four counts and a time: 24 bytes at least per point
    n = r.count(24)
    counts = r.point_counts() if n else [0, 0, 0, 0]
    at = _points(r.pos, n, tuple(counts))
    if at.end > r.size:
        raise CdrError(f'{n} points of {counts} values do not fit in the {r.size}-byte message')
    u32 = np.frombuffer(data, dtype='<u4', offset=_HEAD, count=r.size // 4)
    f64 = np.frombuffer(data, dtype='<f8', offset=_HEAD, count=r.size // 8)
    if not np.array_equal(u32[at.counts], at.expected):
        raise CdrError(f'the points do not all have {counts} {"/".join(FIELDS)}')
    values = [f64[index] if index is not None else np.zeros((n, 0)) for index in at.values]
    t = u32[at.times]
    time_ns = t[:, 0].view('<i4').astype(np.int64) * _NS + t[:, 1]
    return TrajectoryArrays(sec * _NS + nsec, frame_id, names, *values, time_ns)


def trajectory_arrays(msg) -> TrajectoryArrays:
    """
    Return ``msg`` as :class:`TrajectoryArrays`: serialised bytes, a message object or arrays.

    A message object is read by its fields (a ``trajectory_msgs/JointTrajectory`` or
    anything with the same ones); :class:`CdrError` if its points are not alike.
    """
    if isinstance(msg, TrajectoryArrays):
        return msg
    if isinstance(msg, (bytes, bytearray, memoryview)):
        return decode_trajectory(msg)
    points = list(msg.points)
    n = len(points)
    values = []
    for name in FIELDS:
        rows = [list(getattr(p, name)) for p in points]
        k = len(rows[0]) if rows else 0
        if any(len(row) != k for row in rows):
            raise CdrError(f'the points do not all have {k} {name}')
        values.append(np.array(rows, dtype=float).reshape(n, k))
    times = np.array([p.time_from_start.sec * _NS + p.time_from_start.nanosec
                      for p in points], dtype=np.int64)
    stamp = msg.header.stamp
    return TrajectoryArrays(stamp.sec * _NS + stamp.nanosec, str(msg.header.frame_id),
                            tuple(msg.joint_names), *values, times)


class JointStateData(NamedTuple):
    """A ``sensor_msgs/JointState``: its stamp [ns] and fields."""

    stamp_ns: int
    frame_id: str
    name: Tuple[str, ...]
    position: Tuple[float, ...]
    velocity: Tuple[float, ...]
    effort: Tuple[float, ...]


def _doubles(r):
    """Read a sequence of doubles at the reader's position."""
    n = r.count(8)
    if not n:
        return ()
    r.pos += -r.pos % 8
    if r.pos + 8 * n > r.size:
        raise CdrError(f'{n} doubles at {r.pos} do not fit in the {r.size}-byte message')
    values = struct.unpack_from(f'<{n}d', r.data, _HEAD + r.pos)
    r.pos += 8 * n
    return values


class JointStateCodec:
    """
    ``sensor_msgs/JointState`` as bytes, quick for one set of joint names (the plant's state).

    :meth:`encode` writes the names and ``frame_id`` given here; :meth:`decode` reads any
    joint state: at fixed offsets when its frame id, names and lengths are these (a few
    byte comparisons; padding is not compared, rmw_fastrtps leaves it unset), else field
    by field. Filling and serialising rclpy's message object costs about 9 us, reading one
    16-18 us; these 2 and 3-4 us (``python benchmarks/trajectory_codec.py``,
    ``joint_state``).

    Parameters
    ----------
    names : sequence of str
        ``name`` (one position, velocity and effort each).
    frame_id : str
        ``header.frame_id``.

    """

    def __init__(self, names: Sequence[str], frame_id: str = '') -> None:
        self.names = tuple(str(x) for x in names)
        self.frame_id = str(frame_id)
        n = len(self.names)
        buf = bytearray(ENCAPSULATION + bytes(8))
        # the bytes a matching message has as they are: (offset, bytes), no padding
        self._same = []

        def put(data, align=4):
            buf.extend(bytes(-(len(buf) - _HEAD) % align))
            self._same.append((len(buf), bytes(data)))
            buf.extend(data)

        frame = _string(frame_id)
        put(_U32.pack(len(frame)) + frame)
        put(_U32.pack(n))
        for name in (_string(x) for x in self.names):
            put(_U32.pack(len(name)) + name)
        self._at = []
        for _ in range(3):
            put(_U32.pack(n))
            if n:
                buf.extend(bytes(-(len(buf) - _HEAD) % 8))
                self._at.append(len(buf))
                buf.extend(bytes(8 * n))
        self._template = bytes(buf)
        self._values = struct.Struct(f'<{n}d')

    def encode(self, stamp_ns: int, position: Sequence[float], velocity: Sequence[float],
               effort: Sequence[float]) -> bytes:
        """Return the serialised joint state (one value per name in each sequence)."""
        buf = bytearray(self._template)
        _TIME.pack_into(buf, _HEAD, *_split_ns(stamp_ns))
        for at, values in zip(self._at, (position, velocity, effort)):
            if len(values) != len(self.names):
                raise CdrError(f'{len(values)} values for the {len(self.names)} joints '
                               f'{self.names}')
            self._values.pack_into(buf, at, *values)
        return bytes(buf)

    def decode(self, data: bytes) -> JointStateData:
        """Return the joint state in ``data`` (:class:`CdrError` if it is none)."""
        if len(data) >= len(self._template) and data[:2] == ENCAPSULATION[:2] and all(
                data[at:at + len(part)] == part for at, part in self._same):
            sec, nsec = _TIME.unpack_from(data, _HEAD)
            values = [self._values.unpack_from(data, at) for at in self._at] or [(), (), ()]
            return JointStateData(sec * _NS + nsec, self.frame_id, self.names, *values)
        r = _Reader(data)
        sec, nsec = r.take(_TIME)
        frame_id = r.string()
        names = tuple(r.string() for _ in range(r.count(5)))
        return JointStateData(sec * _NS + nsec, frame_id, names, _doubles(r), _doubles(r),
                              _doubles(r))
