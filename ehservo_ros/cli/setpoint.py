"""``ehservo setpoint ANGLE_RAD``: publish one target angle on ``/setpoint`` and exit."""

import math
import sys
import time

__all__ = ['publish_setpoint', 'add_parser']


def publish_setpoint(angle, *, topic='/setpoint', wait=5.0, min_readers=1, on_publish=None,
                     reader_node='command_node'):
    """
    Publish one ``std_msgs/Float64`` target [rad] reliably; return the readers that have it.

    Waits up to ``wait`` seconds for ``min_readers`` subscribers, among them one of the node
    named ``reader_node`` (the command node; None: any; a recorder of ``/setpoint`` is a
    reader too, and a target that only the recorder acknowledged was lost for the command
    node; discovering a new process took up to 3.4 s on a busy machine here), publishes to
    those there are, and waits up to ``wait`` seconds more for all of them to acknowledge.
    Returns their number, or 0 when ``reader_node`` was not there or a reader did not
    acknowledge in time (the target may then be lost: send it again, a target is
    idempotent). ``on_publish()``, if given, is called right after the target is written
    (the acknowledgement can come seconds later than the reader took it).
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

        def ready():
            if pub.get_subscription_count() < min_readers:
                return False
            return reader_node is None or reader_node in [
                info.node_name for info in node.get_subscriptions_info_by_topic(topic)]

        deadline = time.monotonic() + wait
        while not ready() and time.monotonic() < deadline:
            time.sleep(0.02)
        readers = pub.get_subscription_count() if ready() else 0
        acked = False
        if readers:
            # discovery done on our side; give the reader's side a moment to match
            time.sleep(0.2)
            pub.publish(Float64(data=float(angle)))
            if on_publish is not None:
                on_publish()
            acked = pub.wait_for_all_acked(Duration(seconds=max(wait, 0.1)))
        node.destroy_node()
        return readers if acked else 0
    finally:
        rclpy.try_shutdown(context=context)


def _main(args):
    if not math.isfinite(args.angle):
        print(f'ehservo setpoint: angle {args.angle!r} is not a finite number',
              file=sys.stderr)
        return 2
    readers = publish_setpoint(args.angle, topic=args.topic, wait=args.wait,
                               reader_node=args.node or None)
    if not readers:
        print(f'ehservo setpoint: {args.node or "no reader"} of {args.topic} did not '
              f'acknowledge the target within {args.wait:g} s (is command_node running with '
              'profile setpoint, in the same ROS_DOMAIN_ID? on a busy machine, discovery can '
              'take seconds: --wait longer)', file=sys.stderr)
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
    parser.add_argument('--node', default='command_node',
                        help="the node that must have the target (default command_node; '' "
                             'for any reader)')
    parser.add_argument('--wait', type=float, default=5.0,
                        help='seconds to wait for a subscriber and its acknowledgement')
    parser.set_defaults(func=_main)
    return parser
