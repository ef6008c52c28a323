"""
What the loop's messages cost to write and read: rclpy's message objects or bytes.

``python benchmarks/trajectory_codec.py [--json] [--count N]``

The messages of the real-time loop that the nodes write and read as bytes: the command
node's reference batch (``trajectory_msgs/JointTrajectory``, ``node.batch_span`` + 1 points,
every ``node.batch`` periods; config/command.yaml), the controller's command horizon (the
default ``node.horizon`` of the 1 deg 5 Hz sine at t = 0.6 s, every ``horizon.every``
periods) and the plant's joint state (every period). Each is written and read both ways in
one run, interleaved: as rclpy message objects (built point by point and filled in, then
``rclpy.serialization.serialize_message`` at the writer, as the nodes did before
2026-12-23; ``deserialize_message`` and the same decoder at the reader, which then reads
the object's fields in Python as the old decoders did) and as bytes (``raw=True``,
:class:`~ehservo_ros.nodes.cdr.JointStateCodec`, and the raw subscription's bytes:
:mod:`ehservo_ros.nodes.cdr`). CPU time per message from the process clock; JSON
``{"batch": {"points", "objects_write_us", "objects_read_us", "bytes_write_us",
"bytes_read_us", "ratio_objects_vs_bytes", "every"}, "horizon": {...}, "joint_state":
{...}, "saved_pct_of_a_core": {"command_node", "controller_node", "plant_node"}}``, the last
being what bytes save each node at 1 kHz (the controller reads batches and joint states
and writes horizons; a ratio of CPU to wall time, like ``cpu_pct`` of
``benchmarks/realtime.py``).
"""

import argparse
import json
import math
from pathlib import Path
import sys

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from builtin_interfaces.msg import Duration, Time  # noqa: E402
from ehservo_ros.core.paramspec import load_ros_parameters  # noqa: E402
from ehservo_ros.core.signals import Sine  # noqa: E402
from ehservo_ros.nodes.cdr import FIELDS, JointStateCodec  # noqa: E402
from ehservo_ros.nodes.horizon import decode_horizon, encode_horizon  # noqa: E402
from ehservo_ros.nodes.refmsg import decode_batch, encode_batch  # noqa: E402
from horizon_cost import cpu_us, DT_NS, sine_predictor  # noqa: E402
import numpy as np  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402


def _as_objects(stamp_ns, time_ns, **fields):
    """Build the trajectory from rclpy objects, point by point, as the nodes did before."""
    msg = JointTrajectory(joint_names=['axis'])
    msg.header.stamp = Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
    msg.points = [JointTrajectoryPoint(
        **{f: [float(fields[f][i])] for f in FIELDS if f in fields},
        time_from_start=Duration(sec=int(t) // 1_000_000_000, nanosec=int(t) % 1_000_000_000))
        for i, t in enumerate(time_ns)]
    return msg


def _both_ways(write, read, count, kind=JointTrajectory):
    """Return the four costs of ``write(raw)`` -> data and ``read(data)`` [us of CPU]."""
    as_object, as_bytes = write(False), write(True)
    wire = serialize_message(as_object)
    return {
        'objects_write_us': cpu_us(lambda: serialize_message(write(False)), count),
        'objects_read_us': cpu_us(lambda: read(deserialize_message(wire, kind)), count),
        'bytes_write_us': cpu_us(lambda: write(True), count),
        'bytes_read_us': cpu_us(lambda: read(as_bytes), count),
    }


def measure(count):
    """Return the costs of both messages."""
    batching = load_ros_parameters(ROOT / 'config' / 'command.yaml', 'command_node')['node']
    t = np.arange(batching['batch_span'] + 1) * DT_NS / 1e9
    sig = Sine(amplitude=math.radians(1.0), frequency=5.0)
    ref = sig.evaluate(t)
    r, rd, rdd = (np.asarray(v, dtype=float) for v in (ref.r, ref.rd, ref.rdd))
    steps = np.arange(len(t)) * DT_NS
    batch = _both_ways(lambda raw: encode_batch(1, r, rd, rdd, step_ns=DT_NS, raw=True) if raw
                       else _as_objects(1, steps, positions=r, velocities=rd,
                                        accelerations=rdd), decode_batch, count)
    batch.update(points=len(t), every=batching['batch'])
    pred, _ = sine_predictor()
    ff = pred.feedforward(0.6, sig.evaluate(0.6))
    knots = pred.knots
    horizon = _both_ways(lambda raw: encode_horizon(1, ff, DT_NS, knots=knots, raw=True) if raw
                         else _as_objects(1, knots * DT_NS, effort=ff[knots]),
                         lambda data: decode_horizon(data, DT_NS), count)
    horizon.update(points=len(knots), every=pred.every)
    codec, msg = JointStateCodec(['axis']), JointState(name=['axis'])

    def write_state(raw):
        if raw:
            return codec.encode(5_000_000_123, (0.1,), (0.2,), (0.3,))
        msg.header.stamp = Time(sec=5, nanosec=123)
        msg.position, msg.velocity, msg.effort = [0.1], [0.2], [0.3]
        return msg

    def read_state(data):
        state = codec.decode(data) if isinstance(data, bytes) else data
        return state.name, state.position, state.velocity, state.effort

    state = _both_ways(write_state, read_state, count, JointState)
    state.update(points=1, every=1)
    out = {'batch': batch, 'horizon': horizon, 'joint_state': state}
    for r in list(out.values()):
        r['ratio_objects_vs_bytes'] = ((r['objects_write_us'] + r['objects_read_us'])
                                       / (r['bytes_write_us'] + r['bytes_read_us']))

    def saved(msg, side):
        r = out[msg]
        return (r[f'objects_{side}_us'] - r[f'bytes_{side}_us']) / r['every'] / 10.0

    out['saved_pct_of_a_core'] = {
        'command_node': saved('batch', 'write'),
        'controller_node': (saved('batch', 'read') + saved('horizon', 'write')
                            + saved('joint_state', 'read')),
        'plant_node': saved('horizon', 'read') + saved('joint_state', 'write'),
    }
    return out


def main(argv=None):
    """Measure (twice; the second round reported: the first warms the caches up)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--json', action='store_true', help='print JSON only')
    parser.add_argument('--count', type=int, default=400, help='messages per figure')
    args = parser.parse_args(argv)
    out = {}
    for _ in range(2):
        out = measure(args.count)
    if args.json:
        print(json.dumps(out))
        return 0
    for name in ('batch', 'horizon', 'joint_state'):
        r = out[name]
        print(f'{name} ({r["points"]} points, every {r["every"]} periods): objects write '
              f'{r["objects_write_us"]:.0f} / read {r["objects_read_us"]:.0f} us, bytes write '
              f'{r["bytes_write_us"]:.0f} / read {r["bytes_read_us"]:.0f} us, ratio '
              f'{r["ratio_objects_vs_bytes"]:.1f}')
    print('saved at 1 kHz [% of a core]: ' + ', '.join(
        f'{k} {v:.1f}' for k, v in out['saved_pct_of_a_core'].items()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
