"""``ehservo setpoint ANGLE_RAD``: publish one target angle on ``/setpoint`` and exit."""

import math
import sys
import time

__all__ = ['publish_setpoint', 'add_parser']


def publish_setpoint(angle, *, topic='/setpoint', wait=5.0, min_readers=1):
    """
    Publish one ``std_msgs/Float64`` target [rad] reliably; return the number of readers.

    Waits up to ``wait`` seconds for ``min_readers`` subscribers (the command node; a
    recorder of ``/setpoint`` is another) and for them to acknowledge the message; with
    fewer by then it publishes to those there are.
    """
    from ehservo_ros.nodes.common import data_qos
    import rclpy
    from rclpy.duration import Duration
    from std_msgs.msg import Float64

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('ehservo_setpoint', context=context)
        pub = node.create_publisher(Float64, topic, data_qos())
        deadline = time.monotonic() + wait
        while pub.get_subscription_count() < min_readers and time.monotonic() < deadline:
            time.sleep(0.02)
        readers = pub.get_subscription_count()
        if readers:
            # discovery done on our side; give the reader's side a moment to match
            time.sleep(0.2)
            pub.publish(Float64(data=float(angle)))
            pub.wait_for_all_acked(Duration(seconds=max(wait, 0.1)))
        node.destroy_node()
        return readers
    finally:
        rclpy.try_shutdown(context=context)


def _main(args):
    if not math.isfinite(args.angle):
        print(f'ehservo setpoint: angle {args.angle!r} is not a finite number',
              file=sys.stderr)
        return 2
    readers = publish_setpoint(args.angle, topic=args.topic, wait=args.wait)
    if not readers:
        print(f'ehservo setpoint: nobody subscribes to {args.topic} (is command_node running '
              'with profile setpoint, in the same ROS_DOMAIN_ID?)', file=sys.stderr)
        return 1
    print(f'setpoint {args.angle:g} rad -> {args.topic} ({readers} reader(s))')
    return 0


def add_parser(subparsers):
    """Register ``ehservo setpoint``."""
    parser = subparsers.add_parser(
        'setpoint', help='publish one target angle [rad] for the command node',
        description='Publish one std_msgs/Float64 target angle [rad] on /setpoint (the '
                    'command node shapes it when its profile is setpoint).')
    parser.add_argument('angle', type=float, help='target angle [rad]')
    parser.add_argument('--topic', default='/setpoint', help='topic (default /setpoint)')
    parser.add_argument('--wait', type=float, default=5.0,
                        help='seconds to wait for a subscriber and its acknowledgement')
    parser.set_defaults(func=_main)
    return parser
