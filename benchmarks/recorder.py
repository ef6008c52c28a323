"""
Recorder throughput and memory, measured in one run.

1. ``writer_msgs_per_s``: :class:`~ehservo_ros.bag.BagWriter` alone, in this process, with the
   stack's messages (JointState with 1 joint, Float64 command, JointTrajectory reference,
   Clock), i.e. the ceiling of the bag I/O.
2. ``recorder_lossless_msgs_per_s``: ``recorder_node`` as its own process, fed by this process
   at stack steps of 4 messages (the four topics above) at increasing step rates; the highest
   level at which the recorded count equals the published count. The 1 kHz stack produces
   ``stack_msgs_per_s`` = 4000 messages/s; ``ratio`` = lossless rate / stack rate.
3. ``rss_*``: the recorder's resident memory sampled while recording the 1 kHz stack mix for
   ``--duration`` seconds (growth after the first 20 % of the run, when the DDS buffers and
   the first chunk are warm).

Run: ``python benchmarks/recorder.py [--json] [--duration 60]``. Numbers are from one run on
a shared machine: treat them as ratios, not absolutes.
"""

import argparse
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from builtin_interfaces.msg import Time  # noqa: E402
from ehservo_ros.bag import BagReader, BagWriter  # noqa: E402
from ehservo_ros.rosenv import child_env, ensure_loopback  # noqa: E402
import psutil  # noqa: E402
import rclpy  # noqa: E402
import rclpy.executors  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

# before rclpy.init: loopback discovery and a domain of its own (children inherit both)
ensure_loopback()
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 101))  # 0..101: safe ports

STACK_TOPICS = {
    '/joint_states': JointState,
    '/valve_command': Float64,
    '/reference': JointTrajectory,
    '/clock': Clock,
}
STACK_RATE_HZ = 1000.0


def stack_messages(k):
    """Return the four messages of stack step k (1 ms apart)."""
    t = k * 1_000_000
    stamp = Time(sec=t // 10 ** 9, nanosec=t % 10 ** 9)
    js = JointState(name=['axis'], position=[1e-3 * k], velocity=[0.1], effort=[5.0])
    js.header.stamp = stamp
    ref = JointTrajectory(joint_names=['axis'])
    ref.header.stamp = stamp
    ref.points = [JointTrajectoryPoint(positions=[1e-3 * k], velocities=[0.0],
                                       accelerations=[0.0])]
    return {'/joint_states': js, '/valve_command': Float64(data=0.5),
            '/reference': ref, '/clock': Clock(clock=stamp)}


def bench_writer(n_steps, folder):
    """Messages/s of BagWriter.write with the stack mix (serialised beforehand)."""
    raw = {topic: serialize_message(msg) for topic, msg in stack_messages(1).items()}
    types = {'/joint_states': 'sensor_msgs/msg/JointState',
             '/valve_command': 'std_msgs/msg/Float64',
             '/reference': 'trajectory_msgs/msg/JointTrajectory',
             '/clock': 'rosgraph_msgs/msg/Clock'}
    proc = psutil.Process()
    rss0 = proc.memory_info().rss
    with BagWriter(Path(folder) / 'writer', chunk_size=256 * 1024) as bag:
        for topic, msg_type in types.items():
            bag.add_topic(topic, msg_type)
        start = time.perf_counter()
        for k in range(n_steps):
            t = k * 1_000_000
            for topic, data in raw.items():
                bag.write(topic, data, t)
        elapsed = time.perf_counter() - start
    rss1 = proc.memory_info().rss
    return {'writer_msgs_per_s': 4 * n_steps / elapsed,
            'writer_messages': 4 * n_steps,
            'writer_rss_growth_mb': (rss1 - rss0) / 2 ** 20,
            'bag_bytes_per_message': (Path(folder) / 'writer' / 'writer_0.mcap').stat().st_size
            / (4 * n_steps)}


class Feeder:
    """This process's publishers of the stack topics and the stats client."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('bench_feeder', context=self.context)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.pubs = {t: self.node.create_publisher(cls, t, qos)
                     for t, cls in STACK_TOPICS.items()}
        self.client = self.node.create_client(Trigger, '/recorder_node/stats')
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def wait_matched(self, timeout=30.0):
        end = time.monotonic() + timeout
        while any(p.get_subscription_count() == 0 for p in self.pubs.values()):
            if time.monotonic() > end:
                raise RuntimeError('the recorder did not subscribe')
            time.sleep(0.05)

    def stats(self):
        if not self.client.wait_for_service(timeout_sec=10.0):
            raise RuntimeError('no recorder stats service')
        future = self.client.call_async(Trigger.Request())
        self.executor.spin_until_future_complete(future, timeout_sec=10.0)
        return json.loads(future.result().message)

    def publish_steps(self, rate_hz, duration_s, first_k=0):
        """Publish stack steps at ``rate_hz`` for ``duration_s``; return (steps, seconds)."""
        raw = [{t: serialize_message(m) for t, m in stack_messages(k).items()}
               for k in range(64)]
        start = time.monotonic()
        k = 0
        n = int(rate_hz * duration_s)
        while k < n:
            due = start + k / rate_hz
            now = time.monotonic()
            if due > now:
                time.sleep(due - now)
            for topic, data in raw[(first_k + k) % 64].items():
                self.pubs[topic].publish(data)
            k += 1
        return n, time.monotonic() - start

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def start_recorder(folder, name, take_mode='poll'):
    topics = '[' + ','.join(STACK_TOPICS) + ']'
    args = [sys.executable, '-m', 'ehservo_ros.nodes.recorder_node', '--ros-args',
            '-p', f'output_dir:={folder}', '-p', f'bag_name:={name}',
            '-p', f'topics:={topics}', '-p', f'take_mode:={take_mode}']
    return subprocess.Popen(args, env=child_env({'PYTHONPATH': str(ROOT)}),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def wait_settled(feeder, expected, timeout=20.0):
    """Poll the recorder until its count stops growing or reaches ``expected``."""
    end = time.monotonic() + timeout
    last = -1
    while time.monotonic() < end:
        count = sum(feeder.stats()['topics'].get(t, 0) for t in STACK_TOPICS)
        if count >= expected or count == last:
            return count
        last = count
        time.sleep(0.5)
    return count


def bench_recorder(folder, levels, level_s, duration_s, take_mode='poll'):
    name = f'recorder_{take_mode}'
    proc = start_recorder(folder, name, take_mode)
    feeder = Feeder()
    results = []
    rss = []
    try:
        feeder.wait_matched()
        published = 0
        for rate in levels:
            steps, seconds = feeder.publish_steps(rate, level_s, published)
            published += steps
            recorded = wait_settled(feeder, 4 * published)
            results.append({'step_rate_hz': rate, 'msgs_per_s': 4 * steps / seconds,
                            'target_msgs_per_s': 4 * rate,
                            'lost': 4 * published - recorded})
            if recorded < 4 * published:
                break
        # memory: the 1 kHz stack mix for duration_s, RSS sampled every half second
        ps = psutil.Process(proc.pid)
        recorded0 = wait_settled(feeder, 4 * published)
        cpu0 = sum(ps.cpu_times()[:2])
        t_end = time.monotonic() + duration_s
        t0 = time.monotonic()
        while time.monotonic() < t_end:
            feeder.publish_steps(STACK_RATE_HZ, 0.5, published)
            published += int(STACK_RATE_HZ * 0.5)
            rss.append((time.monotonic() - t0, ps.memory_info().rss))
        recorded = wait_settled(feeder, 4 * published)
        # CPU seconds per recorded message: independent of how busy the machine is
        cpu_per_msg = (sum(ps.cpu_times()[:2]) - cpu0) / max(recorded - recorded0, 1)
        long_lost = 4 * published - recorded - results[-1]['lost']
    finally:
        feeder.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
    count = BagReader(Path(folder) / name).message_count
    lossless = [r for r in results if r['lost'] == 0]
    warm = [v for t, v in rss if t >= 0.2 * duration_s] or [rss[-1][1]]
    return {
        'levels': results,
        'recorder_lossless_msgs_per_s': max((r['msgs_per_s'] for r in lossless), default=0.0),
        # False: even the highest level lost nothing, the limit is above what was tried
        'loss_limit_found': len(lossless) < len(results) or not results,
        'stack_msgs_per_s': 4 * STACK_RATE_HZ,
        'take_mode': take_mode,
        'recorder_cpu_us_per_msg': 1e6 * cpu_per_msg,
        'recorder_core_share_at_stack_rate': cpu_per_msg * 4 * STACK_RATE_HZ,
        'long_run_s': duration_s,
        'long_run_lost': long_lost,
        'bag_messages': count,
        'rss_mb_start': warm[0] / 2 ** 20,
        'rss_mb_end': warm[-1] / 2 ** 20,
        'rss_mb_max': max(warm) / 2 ** 20,
        'rss_growth_pct': 100.0 * (warm[-1] - warm[0]) / warm[0],
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--json', action='store_true', help='print JSON only')
    parser.add_argument('--duration', type=float, default=30.0,
                        help='long-run memory phase [s] (default 30)')
    parser.add_argument('--level-seconds', type=float, default=2.0,
                        help='duration of each throughput level [s]')
    parser.add_argument('--writer-steps', type=int, default=100000,
                        help='stack steps for the writer-only figure')
    parser.add_argument('--compare-callback', action='store_true',
                        help='also measure take_mode=callback (one callback per message)')

    args = parser.parse_args(argv)
    levels = [500.0, 1000.0, 2000.0, 3000.0, 4000.0, 6000.0, 8000.0]
    with tempfile.TemporaryDirectory(prefix='ehservo_bench_') as folder:
        out = bench_writer(args.writer_steps, folder)
        out.update(bench_recorder(folder, levels, args.level_seconds, args.duration))
        if args.compare_callback:
            out['callback'] = bench_recorder(folder, levels, args.level_seconds,
                                             args.duration, 'callback')
            out['callback']['ratio'] = (out['callback']['recorder_lossless_msgs_per_s']
                                        / out['stack_msgs_per_s'])
    out['ratio'] = out['recorder_lossless_msgs_per_s'] / out['stack_msgs_per_s']
    out['writer_ratio'] = out['writer_msgs_per_s'] / out['stack_msgs_per_s']
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"BagWriter alone:       {out['writer_msgs_per_s']:10.0f} msg/s "
          f"({out['writer_ratio']:.1f} x the 1 kHz stack's {out['stack_msgs_per_s']:.0f})")
    for level in out['levels']:
        print(f"recorder at {level['target_msgs_per_s']:6.0f} msg/s target: published "
              f"{level['msgs_per_s']:7.0f} msg/s, lost {level['lost']}")
    at_least = '' if out['loss_limit_found'] else 'at least '
    print(f"recorder lossless:     {at_least}{out['recorder_lossless_msgs_per_s']:.0f} msg/s "
          f"(ratio {at_least}{out['ratio']:.2f} to the stack)")
    print(f"recorder CPU:          {out['recorder_cpu_us_per_msg']:10.1f} us/msg "
          f"({out['recorder_core_share_at_stack_rate']:.2f} of a core at the stack rate)")
    print(f"memory over {out['long_run_s']:.0f} s at the stack rate: RSS "
          f"{out['rss_mb_start']:.1f} -> {out['rss_mb_end']:.1f} MiB "
          f"({out['rss_growth_pct']:+.1f} %), lost {out['long_run_lost']}")
    if 'callback' in out:
        cb = out['callback']
        print(f"take_mode=callback:    lossless {cb['recorder_lossless_msgs_per_s']:.0f} msg/s "
              f"(ratio {cb['ratio']:.2f}), {cb['recorder_cpu_us_per_msg']:.1f} us/msg, "
              f"lost {cb['long_run_lost']} in the long run")
    return 0


if __name__ == '__main__':
    sys.exit(main())
