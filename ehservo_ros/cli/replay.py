"""
``ehservo replay BAG``: republish a recorded bag with its timing (runs ``replay_node``).

Examples::

    ehservo replay runs/latest/sine13 --rate 0.5 --clock
    ehservo replay BAG --topics /joint_states /reference --start-offset 2.0 --loop
    ehservo replay BAG --info        # topics, types, counts and duration; publishes nothing
"""

from pathlib import Path
import sys

__all__ = ['add_parser', 'run', 'ros_arguments']


def add_parser(subparsers):
    """Register the ``replay`` subcommand."""
    parser = subparsers.add_parser(
        'replay', help='republish a bag with its recorded timing',
        description='Republish the topics of a rosbag2 MCAP bag (raw, in log-time order) '
                    'with the recorded timing scaled by --rate. Parameters: '
                    'config/replay.yaml.')
    parser.add_argument('bag', metavar='BAG', help='bag folder or .mcap file')
    parser.add_argument('--rate', type=float, default=1.0,
                        help='time scale: 2 = twice as fast (default 1)')
    parser.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                        help='skip the first S seconds of the bag')
    parser.add_argument('--topics', nargs='+', default=[], metavar='TOPIC',
                        help='replay only these topics')
    parser.add_argument('--loop', action='store_true', help='start again at the end')
    parser.add_argument('--clock', action='store_true',
                        help='publish /clock from the bag (for nodes with use_sim_time)')
    parser.add_argument('--clock-period', type=float, default=0.01, metavar='S',
                        help='bag time between /clock messages (default 0.01 s)')
    parser.add_argument('--qos-depth', type=int, default=1000,
                        help='reliable keep-last depth of the publishers (default 1000)')
    parser.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='S',
                        help='wait up to S seconds for a subscriber on every topic')
    parser.add_argument('--info', action='store_true',
                        help='print the bag contents and exit')
    parser.set_defaults(func=run)
    return parser


def ros_arguments(args):
    """Return the ``--ros-args`` list for ``replay_node`` from the parsed options."""
    def p(name, value):
        return ['-p', f'{name}:={value}']

    out = ['--ros-args']
    out += p('bag', str(Path(args.bag).resolve()))
    out += p('rate', float(args.rate))
    out += p('start_offset', float(args.start_offset))
    if args.topics:
        out += p('topics', '[' + ','.join(args.topics) + ']')
    out += p('loop', 'true' if args.loop else 'false')
    out += p('publish_clock', 'true' if args.clock else 'false')
    out += p('clock_period', float(args.clock_period))
    out += p('qos_depth', int(args.qos_depth))
    out += p('wait_for_subscribers', float(args.wait_for_subscribers))
    return out


def _info(bag):
    from ehservo_ros.bag import BagError, BagReader
    try:
        reader = BagReader(bag)
        counts = reader.message_counts()
        topics = reader.topics()
    except (BagError, ValueError) as exc:
        print(f'ehservo replay: {exc}', file=sys.stderr)
        return 1
    times = [m.log_time_ns for m in reader]
    span = (max(times) - min(times)) / 1e9 if times else 0.0
    note = '  (truncated: read up to the last complete chunk)' if reader.truncated else ''
    print(f'bag: {bag}{note}')
    print(f'messages: {sum(counts.values())}  duration: {span:.3f} s')
    for topic in sorted(topics):
        print(f'  {topic}  {topics[topic]}  {counts.get(topic, 0)}')
    return 0


def run(args):
    """Run the replay in this process; return the exit code."""
    if not Path(args.bag).exists():
        print(f'ehservo replay: no such bag: {args.bag}', file=sys.stderr)
        return 1
    if args.info:
        return _info(args.bag)
    from ehservo_ros.nodes import replay_node
    return replay_node.main(args=[sys.argv[0]] + ros_arguments(args))
