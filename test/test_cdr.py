"""The loop's byte codecs against rclpy's own serialisation, both ways (nodes/cdr.py)."""

from builtin_interfaces.msg import Duration
from ehservo_ros.core.validation import check_commands, check_references
from ehservo_ros.nodes.cdr import CdrError, decode_trajectory, encode_trajectory, FIELDS, \
    JointStateCodec, JointStateData, trajectory_arrays
from ehservo_ros.nodes.horizon import decode_horizon, encode_horizon
from ehservo_ros.nodes.refmsg import decode_batch, decode_reference, encode_batch
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

NS = 1_000_000_000


def _random_case(rng):
    n = int(rng.integers(0, 7))
    counts = [int(k) for k in rng.integers(0, 4, 4)]
    names = ['j' + 'x' * int(rng.integers(0, 6)) for _ in range(int(rng.integers(0, 3)))]
    values = [rng.normal(size=(n, k)) for k in counts]
    times = rng.integers(-3 * NS, 3 * NS, n)
    stamp = int(rng.integers(0, 2 ** 31 * NS))
    frame = 'f' * int(rng.integers(0, 5))
    return n, names, values, times, stamp, frame


@pytest.mark.parametrize('seed', range(4))
def test_encoded_bytes_are_what_rclpy_reads_and_rclpy_bytes_decode_back(seed):
    # every alignment case: 0-3 values per field (doubles aligned to 8 only when present),
    # names and frame ids of every length modulo 4, points starting at either half of 8
    rng = np.random.default_rng(seed)
    for _ in range(60):
        n, names, values, times, stamp, frame = _random_case(rng)
        data = encode_trajectory(stamp, names, time_ns=times, frame_id=frame,
                                 **dict(zip(FIELDS, values)))
        msg = deserialize_message(data, JointTrajectory)
        assert (msg.header.stamp.sec * NS + msg.header.stamp.nanosec, msg.header.frame_id,
                list(msg.joint_names), len(msg.points)) == (stamp, frame, names, n)
        for i, p in enumerate(msg.points):
            for j, field in enumerate(FIELDS):
                assert list(getattr(p, field)) == list(values[j][i])
            assert p.time_from_start.sec * NS + p.time_from_start.nanosec == times[i]
        for got in (decode_trajectory(serialize_message(msg)), trajectory_arrays(msg),
                    decode_trajectory(data)):
            assert (got.stamp_ns, got.frame_id, got.joint_names, got.points) == \
                (stamp, frame, tuple(names), n)
            for j, field in enumerate(FIELDS):
                a = getattr(got, field)
                assert a.size == 0 if n == 0 else np.array_equal(a, values[j])
            assert np.array_equal(got.time_ns, times)


def test_points_not_alike_and_broken_bytes_are_refused_with_cdr_error():
    p1 = JointTrajectoryPoint(positions=[1.0], velocities=[0.0], accelerations=[0.0])
    p2 = JointTrajectoryPoint(positions=[1.0, 2.0], velocities=[0.0], accelerations=[0.0],
                              time_from_start=Duration(nanosec=1_000_000))
    unlike = JointTrajectory(joint_names=['axis'], points=[p1, p2])
    data = serialize_message(unlike)
    with pytest.raises(CdrError, match='do not all have'):
        decode_trajectory(data)
    with pytest.raises(CdrError, match='do not all have'):
        trajectory_arrays(unlike)
    assert issubclass(CdrError, ValueError)
    with pytest.raises(CdrError, match='int32'):
        encode_trajectory(2 ** 31 * NS, ['axis'], time_ns=[0])
    with pytest.raises(CdrError, match='int32'):
        encode_trajectory(0, ['axis'], time_ns=[-2 ** 31 * NS - 1])
    good = encode_batch(0, [0.0] * 31, [0.0] * 31, [0.0] * 31, raw=True)
    for cut in (0, 3, 10, 30, len(good) // 2, len(good) - 4):
        with pytest.raises(CdrError):
            decode_trajectory(good[:cut])
    with pytest.raises(CdrError, match='encapsulation'):
        decode_trajectory(b'\x00\x00' + good[2:])  # big-endian CDR: not what rmw writes
    huge = bytearray(good)
    huge[36:40] = (2 ** 31).to_bytes(4, 'little')  # the point count
    with pytest.raises(CdrError, match='does not fit'):
        decode_trajectory(bytes(huge))
    # the conventions take a refusal as an invalid message, they do not raise
    assert decode_reference(data)[1:] == (None, 'invalid')
    assert decode_batch(data)[1] is None
    assert decode_horizon(good[:20], 1_000_000) == (None, None)


def test_conventions_read_bytes_and_messages_alike():
    r = np.linspace(0.0, 0.03, 31)
    rd, rdd = np.full(31, 1.0), np.zeros(31)
    raw = encode_batch(5 * NS + 7, r, rd, rdd, raw=True)
    msg = encode_batch(5 * NS + 7, r, rd, rdd)
    assert isinstance(raw, bytes) and isinstance(msg, JointTrajectory)
    assert deserialize_message(raw, JointTrajectory) == msg
    assert decode_batch(raw) == decode_batch(msg)
    assert decode_reference(raw) == decode_reference(msg)
    ff = [0.5, -0.25, 1.0, 0.0, 2.0, -1.0]
    for knots in (None, [0, 2, 5]):
        raw = encode_horizon(11, ff, 1000, knots=knots, raw=True)
        assert decode_horizon(raw, 1000) == decode_horizon(
            encode_horizon(11, ff, 1000, knots=knots), 1000)
    assert decode_horizon(encode_horizon(11, ff, 1000, raw=True), 1000) == (11, ff)


def test_vector_checks_judge_as_the_scalar_ones():
    assert check_commands([0.5, 12.0, -20.0], limit=10.0).reason == 'clamped'
    assert check_commands([0.5, 12.0, -20.0], limit=10.0).value.tolist() == [0.5, 10.0, -10.0]
    assert check_commands([0.5, 1.0], limit=10.0).reason == 'ok'
    assert check_commands([0.5, 2000.0, float('nan')], limit=10.0).reason == 'non_finite'
    assert check_commands([0.5, 2000.0], limit=10.0).reason == 'absurd'
    assert not check_commands([], limit=10.0).accepted
    assert not check_commands(['x'], limit=10.0).accepted
    rows = [(0.0, 1.0, 2.0, 3.0), (4.0, 5.0, 6.0, 7.0)]
    assert check_references(rows).value == (4.0, 5.0, 6.0, 7.0)
    assert check_references(rows + [(0.0, float('inf'), 0.0, 0.0)]).reason == 'non_finite'
    assert check_references(rows + [(0.0, 2e9, 0.0, 0.0)]).reason == 'absurd'
    assert not check_references([]).accepted


def test_joint_state_codec_matches_rclpy_both_ways_and_reads_any_joint_state():
    codec = JointStateCodec(['axis'])
    data = codec.encode(5_123_456_789, [1.5], [-2.0], [3.25])
    msg = deserialize_message(data, JointState)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == \
        (5, 123_456_789, '')
    assert (list(msg.name), list(msg.position), list(msg.velocity), list(msg.effort)) == \
        (['axis'], [1.5], [-2.0], [3.25])
    want = JointStateData(5_123_456_789, '', ('axis',), (1.5,), (-2.0,), (3.25,))
    # rclpy's own bytes (its padding is left unset) and the codec's read the same
    assert codec.decode(serialize_message(msg)) == want == codec.decode(data)
    # other names, lengths and frame ids are read field by field, as they are
    other = JointState(name=['a', 'axis'], position=[1.0, 2.0], velocity=[0.5], effort=[])
    other.header.frame_id = 'base'
    other.header.stamp.sec = 7
    assert codec.decode(serialize_message(other)) == JointStateData(
        7 * NS, 'base', ('a', 'axis'), (1.0, 2.0), (0.5,), ())
    two = JointStateCodec(['a', 'axis'], 'base')
    assert deserialize_message(two.encode(7 * NS, [1.0, 2.0], [0.5, 0.0], [0.0, 1.0]),
                               JointState).name == ['a', 'axis']
    for cut in (0, 6, 20, len(data) - 8):
        with pytest.raises(CdrError):
            codec.decode(data[:cut])
    with pytest.raises(CdrError, match='int32'):
        codec.encode(2 ** 31 * NS, [0.0], [0.0], [0.0])
    with pytest.raises(CdrError, match='1 joints'):
        codec.encode(0, [0.0, 1.0], [0.0], [0.0])


def test_a_trajectory_without_points_is_written_from_flat_empty_values():
    data = encode_trajectory(3, ['axis'], time_ns=[], positions=[], effort=[])
    msg = deserialize_message(data, JointTrajectory)
    assert (list(msg.joint_names), len(msg.points)) == (['axis'], 0)
    assert decode_trajectory(data).points == 0
    with pytest.raises(CdrError, match='2 points, time_ns 3'):
        encode_trajectory(0, ['axis'], time_ns=[0, 1, 2], positions=[[0.0], [1.0]])
