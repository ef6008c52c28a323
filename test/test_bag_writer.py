"""BagWriter/BagReader: bags read back by two independent readers (rosbags and mcap)."""

import os
from pathlib import Path
import resource
import subprocess
import sys

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from ehservo_ros.bag import (BagClosedError, BagError, BagExistsError, BagReader, BagWriter,
                             deserialize, dump_qos_profiles, message_definition,
                             parse_qos_profiles, QosProfile, recover, reindex, type_hash,
                             unique_bag_path, UnknownTopicError)
from ehservo_ros.bag.qos import INFINITE_NS
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
import pytest
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.serde import SerdeError
from rosbags.typesys import get_typestore, Stores
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
import yaml

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
ROOT = Path(__file__).resolve().parents[1]


def _stack_messages(n):
    """Return [(topic, type, msg, log_time_ns)] like the stack publishes them."""
    out = []
    for i in range(n):
        t = 1_000_000 * (i + 1)
        js = JointState(name=['axis'], position=[0.001 * i], velocity=[0.1 * i],
                        effort=[-3.5 * i])
        js.header.stamp = Time(sec=t // 10 ** 9, nanosec=t % 10 ** 9)
        js.header.frame_id = 'base'
        out.append(('/joint_states', 'sensor_msgs/msg/JointState', js, t))
        out.append(('/valve_command', 'std_msgs/msg/Float64', Float64(data=0.25 * i - 3.0),
                    t + 1))
        ref = JointTrajectory(joint_names=['axis'])
        ref.header.stamp = js.header.stamp
        ref.points = [JointTrajectoryPoint(positions=[0.5 * i], velocities=[1.0],
                                           accelerations=[2.0])]
        out.append(('/reference', 'trajectory_msgs/msg/JointTrajectory', ref, t + 2))
        out.append(('/clock', 'rosgraph_msgs/msg/Clock', Clock(clock=js.header.stamp), t + 3))
        if i % 100 == 0:
            st = DiagnosticStatus(level=DiagnosticStatus.OK, name='rec', message='ok',
                                  hardware_id='sim',
                                  values=[KeyValue(key='count', value=str(i))])
            out.append(('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray',
                        DiagnosticArray(header=js.header, status=[st]), t + 4))
    return out


def _rosbags_decode(raw, msgtype):
    """
    Deserialise with rosbags; accept the padding rclpy's serialize_message leaves.

    ``rclpy.serialization.serialize_message`` returns 4 bytes more than the wire for a
    JointTrajectory (sequence of structs); rosbags' strict size check refuses more than 3
    trailing bytes. Bytes recorded from the wire are exact, so only that case is relaxed.

    """
    try:
        return TYPESTORE.deserialize_cdr(raw, msgtype)
    except SerdeError:
        assert msgtype == 'trajectory_msgs/msg/JointTrajectory'
        msgdef = TYPESTORE.get_msgdef(msgtype)
        message, pos = msgdef.deserialize_cdr_le(raw[4:], 0, msgdef.cls, TYPESTORE)
        assert 0 < len(raw) - 4 - pos <= 8
        return message


def _write(path, messages, **kwargs):
    with BagWriter(path, **kwargs) as bag:
        for topic, msg_type, _, _ in messages:
            bag.add_topic(topic, msg_type)
        for topic, _, msg, t in messages:
            bag.write(topic, serialize_message(msg), t, publish_time_ns=t + 7)
    return bag


def _same(original, decoded):
    """Compare an rclpy message to a rosbags/mcap_ros2 decoded one, field by field."""
    for name in original.get_fields_and_field_types():
        a = getattr(original, name)
        b = getattr(decoded, name)
        if hasattr(a, 'get_fields_and_field_types'):
            _same(a, b)
        elif isinstance(a, (list, tuple)) or hasattr(a, 'tolist'):
            a = list(a.tolist() if hasattr(a, 'tolist') else a)
            b = list(b.tolist() if hasattr(b, 'tolist') else b)
            assert len(a) == len(b), name
            for x, y in zip(a, b):
                if hasattr(x, 'get_fields_and_field_types'):
                    _same(x, y)
                else:
                    assert x == y, name
        else:
            if isinstance(a, bytes) and len(a) == 1:  # rclpy gives a `byte` field as bytes
                a = a[0]
            assert a == b, name


@pytest.mark.parametrize('compression', [None, 'zstd', 'lz4'])
def test_roundtrip_two_readers(tmp_path, compression):
    messages = _stack_messages(300)
    bag = tmp_path / 'run'
    _write(bag, messages, chunk_size=8192, compression=compression)

    # reader 1: rosbags, through metadata.yaml, deserialised with its Jazzy type store
    with RosbagsReader(bag) as reader:
        assert reader.message_count == len(messages)
        got = [(c.topic, c.msgtype, t, _rosbags_decode(raw, c.msgtype))
               for c, t, raw in reader.messages()]
    assert [(g[0], g[1], g[2]) for g in got] == [(m[0], m[1], m[3]) for m in messages]
    for (_, _, msg, _), (_, _, _, dec) in zip(messages, got):
        _same(msg, dec)

    # reader 2: mcap + mcap_ros2's decoder, from the schema text alone
    mcap_file = bag / 'run_0.mcap'
    with open(mcap_file, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        got = list(reader.iter_decoded_messages())
        summary = reader.get_summary()
    assert len(got) == len(messages)
    for (topic, msg_type, msg, t), (schema, channel, record, dec) in zip(messages, got):
        assert (channel.topic, schema.name, record.log_time, record.publish_time) == \
            (topic, msg_type, t, t + 7)
        assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
        _same(msg, dec)
    assert summary.statistics.message_count == len(messages)
    assert summary.statistics.chunk_count > 1
    assert len(summary.chunk_indexes) == summary.statistics.chunk_count

    # our reader agrees and rclpy deserialises the bytes back to the originals
    ours = list(BagReader(bag))
    assert len(ours) == len(messages)
    for (topic, msg_type, msg, t), item in zip(messages, ours):
        assert (item.topic, item.msg_type, item.log_time_ns) == (topic, msg_type, t)
        assert deserialize(item.data, msg_type) == msg


def test_layout_matches_rosbag2_jazzy(tmp_path):
    messages = _stack_messages(50)
    bag = tmp_path / 'layout'
    qos = QosProfile(depth=1000, deadline_ns=2 ** 63 - 1)
    with BagWriter(bag, custom_data={'experiment': 'sine13'}) as w:
        w.add_topic('/joint_states', 'sensor_msgs/msg/JointState', qos=qos)
        for topic, msg_type, msg, t in messages:
            w.add_topic(topic, msg_type)
            w.write(topic, serialize_message(msg), t)
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['relative_file_paths'] == ['layout_0.mcap']
    assert info['message_count'] == len(messages)
    assert info['starting_time']['nanoseconds_since_epoch'] == messages[0][3]
    assert info['duration']['nanoseconds'] == messages[-1][3] - messages[0][3]
    assert info['files'][0]['message_count'] == len(messages)
    assert info['custom_data'] == {'experiment': 'sine13'}
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    counts = {}
    for topic, *_ in messages:
        counts[topic] = counts.get(topic, 0) + 1
    assert {k: v['message_count'] for k, v in topics.items()} == counts
    js = topics['/joint_states']['topic_metadata']
    assert js['serialization_format'] == 'cdr'
    assert js['type_description_hash'] == \
        'RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e'
    assert isinstance(js['offered_qos_profiles'], str)
    (profile,) = parse_qos_profiles(js['offered_qos_profiles'])
    assert profile == qos
    assert 'history: keep_last' in js['offered_qos_profiles']
    assert 'sec: 9223372036\n    nsec: 854775807' in js['offered_qos_profiles']

    with open(bag / 'layout_0.mcap', 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        records = {m.name: m.metadata for m in reader.iter_metadata()}
    schema = {s.name: s for s in summary.schemas.values()}['sensor_msgs/msg/JointState']
    text = schema.data.decode()
    assert text.startswith(
        (ROOT / '.venv/share/sensor_msgs/msg/JointState.msg').read_text())
    assert '\n' + '=' * 80 + '\nMSG: std_msgs/Header\n' in text
    assert '\n' + '=' * 80 + '\nMSG: builtin_interfaces/Time\n' in text
    assert text == message_definition('sensor_msgs/msg/JointState')
    for channel in summary.channels.values():
        assert channel.metadata['topic_type_hash'] == \
            type_hash(summary.schemas[channel.schema_id].name)
        assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
        assert parse_qos_profiles(channel.metadata['offered_qos_profiles'])
    stored = yaml.safe_load(records['rosbag2']['serialized_metadata'])
    assert stored == info

    # rosbags reads the offered QoS of the metadata too
    with RosbagsReader(bag) as reader:
        conn = [c for c in reader.connections if c.topic == '/joint_states'][0]
        assert conn.ext.serialization_format == 'cdr'
        assert conn.msgcount == counts['/joint_states']


def test_schema_text_decodes_alone(tmp_path):
    """Every schema builds a decoder without ROS (mcap_ros2 parses the full text)."""
    factory = DecoderFactory()
    bag = tmp_path / 'schemas'
    _write(bag, _stack_messages(2))
    with open(bag / 'schemas_0.mcap', 'rb') as f:
        summary = make_reader(f).get_summary()
    assert len(summary.schemas) == 5
    for schema in summary.schemas.values():
        assert factory.decoder_for('cdr', schema) is not None


def test_run_configuration_is_stored(tmp_path):
    bag = tmp_path / 'cfg'
    with BagWriter(bag) as w:
        w.add_metadata('ehservo.command_line', {'argv': 'ehservo run x.yaml'})
        w.add_attachment('config/plant.yaml', 'plant_node: {}\n', 'application/yaml')
    reader = BagReader(bag)
    assert reader.metadata_records()['ehservo.command_line'] == {'argv': 'ehservo run x.yaml'}
    assert reader.attachments() == [('config/plant.yaml', 'application/yaml',
                                     b'plant_node: {}\n')]
    assert reader.bag_information()['message_count'] == 0
    with pytest.raises(ValueError):
        BagWriter(tmp_path / 'other').add_metadata('rosbag2', {})


def test_never_overwrites(tmp_path):
    bag = tmp_path / 'keep'
    _write(bag, _stack_messages(3))
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    with pytest.raises(BagExistsError) as info:
        BagWriter(bag)
    assert isinstance(info.value, FileExistsError) and 'overwrite' in str(info.value)
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before


def test_api_misuse_is_refused(tmp_path):
    w = BagWriter(tmp_path / 'misuse')
    with pytest.raises(UnknownTopicError):
        w.write('/nope', b'\x00\x01\x00\x00', 1)
    w.add_topic('/x', 'std_msgs/msg/Float64')
    with pytest.raises(ValueError):
        w.add_topic('/x', 'std_msgs/msg/String')
    with pytest.raises(ValueError):
        w.write('/x', serialize_message(Float64()), -1)
    w.finish()
    w.finish()
    with pytest.raises(BagClosedError):
        w.write('/x', serialize_message(Float64()), 1)
    with pytest.raises(ValueError):
        BagWriter(tmp_path / 'bad', compression='gzip')
    with pytest.raises(ValueError):
        BagWriter(tmp_path / 'bad2', chunk_size=10)
    assert not (tmp_path / 'bad').exists()


@pytest.mark.skipif(os.geteuid() == 0, reason='root ignores folder permissions')
def test_unwritable_folder_is_a_clear_error(tmp_path):
    locked = tmp_path / 'locked'
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(BagError) as info:
            BagWriter(locked / 'bag')
        assert isinstance(info.value, OSError)
        assert 'cannot create the bag folder' in str(info.value)
        assert str(locked / 'bag') in str(info.value)
    finally:
        locked.chmod(0o700)


def test_folder_under_a_file_is_a_clear_error(tmp_path):
    """Works as root too: the parent path is a regular file."""
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    with pytest.raises(BagError) as info:
        BagWriter(blocker / 'bag')
    assert 'cannot create the bag folder' in str(info.value)
    assert blocker.read_text() == 'x'


FULL_DISK_SCRIPT = r"""
import resource, signal, sys
from ehservo_ros.bag import BagError, BagWriter
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))
w = BagWriter(sys.argv[1], chunk_size=16384)
w.add_topic('/x', 'std_msgs/msg/Float64')
n = 0
try:
    while True:
        w.write('/x', b'\x00\x01\x00\x00' + bytes(8), n)
        n += 1
except BagError as exc:
    print('written', n)
    print('error', exc)
try:
    w.finish()
except BagError as exc:
    print('finish', exc)
"""


def test_full_disk_is_a_clear_error_and_keeps_data(tmp_path):
    """A file-size limit makes write() fail with EFBIG, as a full disk fails with ENOSPC."""
    bag = tmp_path / 'full'
    proc = subprocess.run([sys.executable, '-c', FULL_DISK_SCRIPT, str(bag)],
                          capture_output=True, text=True, timeout=60,
                          env={**os.environ, 'PYTHONPATH': str(ROOT)},
                          preexec_fn=lambda: resource.setrlimit(
                              resource.RLIMIT_CORE, (0, 0)))
    assert proc.returncode == 0, proc.stderr
    assert 'Traceback' not in proc.stderr
    lines = dict(line.split(' ', 1) for line in proc.stdout.splitlines())
    assert 'writing the bag failed' in lines['error']
    assert 'full' in lines['error']
    written = int(lines['written'])
    assert written > 1000
    reader = BagReader(bag)
    assert reader.truncated
    readable = reader.message_count
    # everything in complete chunks survives: at most the failed chunk is lost, i.e.
    # 16 KiB of 43-byte message records (9 record header + 22 fixed fields + 12 data)
    # (+1: the write that raised may have got its chunk out before the indexes failed)
    assert written - 16384 // 43 - 2 <= readable <= written + 1
    assert [m.log_time_ns for m in reader] == list(range(readable))


def test_truncated_file_reads_up_to_last_chunk_then_recovers(tmp_path):
    messages = _stack_messages(400)
    bag = tmp_path / 'cut'
    _write(bag, messages, chunk_size=8192)
    mcap_file = bag / 'cut_0.mcap'
    (bag / 'metadata.yaml').unlink()
    size = mcap_file.stat().st_size
    with open(mcap_file, 'r+b') as f:
        f.truncate(int(size * 0.6))

    # mcap's own stream reader reads the complete chunks and fails only at the cut
    seen = []
    with open(mcap_file, 'rb') as f:
        try:
            for record in StreamReader(f).records:
                if type(record).__name__ == 'Message':
                    seen.append(record.log_time)
        except Exception:  # noqa: B902 - the cut is where it must stop
            pass
    assert 0 < len(seen) < len(messages)

    reader = BagReader(bag)
    assert reader.truncated
    got = list(reader)
    assert len(got) >= len(seen) - 1 and len(got) < len(messages)
    for (topic, msg_type, msg, t), item in zip(messages, got):
        assert (item.topic, item.log_time_ns) == (topic, t)
        assert deserialize(item.data, msg_type) == msg

    report = recover(bag)
    assert report.recovered_files == ['cut_0.mcap'] and report.messages == len(got)
    assert report.bytes_dropped > 0
    assert (bag / 'cut_0.mcap.truncated').stat().st_size == int(size * 0.6)
    with RosbagsReader(bag) as rb:
        assert rb.message_count == len(got)
        decoded = [_rosbags_decode(raw, c.msgtype) for c, _, raw in rb.messages()]
    for (_, _, msg, _), dec in zip(messages, decoded):
        _same(msg, dec)
    assert not BagReader(bag).truncated
    # a second recovery has nothing to do and keeps the data
    assert recover(bag).recovered_files == []


def test_reindex_rebuilds_metadata(tmp_path):
    messages = _stack_messages(20)
    bag = tmp_path / 'ri'
    _write(bag, messages)
    original = yaml.safe_load((bag / 'metadata.yaml').read_text())
    (bag / 'metadata.yaml').unlink()
    reindex(bag)
    rebuilt = yaml.safe_load((bag / 'metadata.yaml').read_text())
    assert rebuilt == original
    with RosbagsReader(bag) as reader:
        assert reader.message_count == len(messages)


def test_qos_strings_round_trip_and_old_versions():
    profiles = [QosProfile(), QosProfile(history='unknown', depth=0, durability='transient_local',
                                         lifespan_ns=INFINITE_NS)]
    text = dump_qos_profiles(profiles)
    assert parse_qos_profiles(text) == profiles
    assert text.splitlines()[0] == '- history: keep_last'
    # metadata version <= 8 stored the rmw enum values as integers
    old = parse_qos_profiles('- history: 1\n  depth: 5\n  reliability: 2\n  durability: 1\n'
                             '  deadline: {sec: 0, nsec: 0}\n  lifespan: {sec: 0, nsec: 0}\n'
                             '  liveliness: 1\n  liveliness_lease_duration: {sec: 0, nsec: 0}\n'
                             '  avoid_ros_namespace_conventions: false')
    assert old == [QosProfile(depth=5, reliability='best_effort',
                              durability='transient_local')]
    with pytest.raises(ValueError):
        QosProfile(reliability='sometimes')


def test_unique_bag_names(tmp_path):
    assert unique_bag_path(tmp_path, 'a') == tmp_path / 'a'
    (tmp_path / 'a').mkdir()
    (tmp_path / 'a_1').mkdir()
    assert unique_bag_path(tmp_path, 'a') == tmp_path / 'a_2'
    assert unique_bag_path(tmp_path).name.startswith('rosbag2_')


def test_recover_command_line(tmp_path):
    bag = tmp_path / 'cli'
    _write(bag, _stack_messages(200), chunk_size=4096)
    (bag / 'metadata.yaml').unlink()
    mcap_file = bag / 'cli_0.mcap'
    with open(mcap_file, 'r+b') as f:
        f.truncate(mcap_file.stat().st_size // 2)
    proc = subprocess.run([sys.executable, '-m', 'ehservo_ros.bag', str(bag)],
                          capture_output=True, text=True, timeout=60,
                          env={**os.environ, 'PYTHONPATH': str(ROOT)})
    assert proc.returncode == 0, proc.stderr
    assert 'recovered' in proc.stdout
    with RosbagsReader(bag) as reader:
        assert 0 < reader.message_count < 200 * 4
    proc = subprocess.run([sys.executable, '-m', 'ehservo_ros.bag', str(tmp_path / 'none')],
                          capture_output=True, text=True, timeout=60,
                          env={**os.environ, 'PYTHONPATH': str(ROOT)})
    assert proc.returncode == 1 and 'no such bag' in proc.stderr
    assert 'Traceback' not in proc.stderr


def test_every_bag_error_is_a_bag_error_and_its_builtin_kind():
    from ehservo_ros.bag import errors
    kinds = {'BagExistsError': FileExistsError, 'BagFormatError': ValueError,
             'UnknownTopicError': KeyError, 'DefinitionNotFoundError': LookupError,
             'BagClosedError': ValueError}
    assert set(errors.__all__) == set(kinds) | {'BagError'}
    for name, builtin in kinds.items():
        cls = getattr(errors, name)
        assert issubclass(cls, errors.BagError) and issubclass(cls, builtin), name
