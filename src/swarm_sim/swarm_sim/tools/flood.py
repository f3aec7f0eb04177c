"""``ros2 run swarm_sim flood``: publish garbage on a command topic at a high rate.

A robustness tool: it floods ``cmd_vel`` (``geometry_msgs/TwistStamped``) or ``motor_rpm``
(``swarm_msgs/MotorCommand``) of one drone with messages that the nodes must reject (non-finite
numbers, absurd speeds, stamps from the past or the far future, another drone's id) and prints
what it sent as one JSON line. The receiving node's ``/diagnostics`` count what it rejected::

    ros2 run swarm_sim flood --topic /drone0/cmd_vel --kind nan --rate 10000 --duration 5
"""

import argparse
import json
import math
import sys
import time

from geometry_msgs.msg import TwistStamped
import rclpy

from swarm_msgs.msg import MotorCommand
from swarm_sim.ros import qos


#: Garbage kinds per message type.
KINDS = {
    'cmd_vel': ('nan', 'absurd', 'future', 'stale'),
    'motor_rpm': ('nan', 'wrong-id', 'future'),
}


def garbage(topic_kind, kind, drone_id):
    """Return one garbage message of ``kind`` for a ``cmd_vel`` or ``motor_rpm`` topic."""
    if topic_kind == 'cmd_vel':
        msg = TwistStamped()
        msg.header.frame_id = 'world'
        msg.twist.linear.x = {'nan': math.nan, 'absurd': 1e3}.get(kind, 0.3)
        # 'future': ten days ahead; 'stale': 1 ns after the start, older than any live setpoint.
        msg.header.stamp.sec = 864_000 if kind == 'future' else 0
        msg.header.stamp.nanosec = 1 if kind == 'stale' else 0
        return msg
    msg = MotorCommand(drone_id=999 if kind == 'wrong-id' else drone_id,
                       step=10**9 if kind == 'future' else 0)
    msg.rpm = [math.nan if kind == 'nan' else 14_468.0] * 4
    return msg


def build_parser():
    """Return the command-line parser of flood."""
    parser = argparse.ArgumentParser(
        prog='ros2 run swarm_sim flood',
        description="Publish garbage on a drone's cmd_vel or motor_rpm topic at a high rate "
                    '(robustness testing); prints {"sent", "seconds", "rate_hz"} as JSON.',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('--topic', required=True,
                        help='/drone<i>/cmd_vel or /drone<i>/motor_rpm')
    parser.add_argument('--kind', default='nan',
                        help=f'garbage: cmd_vel {"|".join(KINDS["cmd_vel"])}; motor_rpm '
                             f'{"|".join(KINDS["motor_rpm"])}')
    parser.add_argument('--rate', type=float, default=10_000.0, help='messages per second')
    parser.add_argument('--duration', type=float, default=5.0, help='seconds to flood')
    return parser


def _parse(argv):
    args = build_parser().parse_args(argv)
    parts = args.topic.strip('/').split('/')
    if len(parts) != 2 or not parts[0].startswith('drone') or not parts[0][5:].isdigit() \
            or parts[1] not in KINDS:
        raise ValueError(f'--topic {args.topic}: give /drone<i>/cmd_vel or /drone<i>/motor_rpm')
    if args.kind not in KINDS[parts[1]]:
        raise ValueError(f'--kind {args.kind}: {parts[1]} takes {", ".join(KINDS[parts[1]])}')
    if not (args.rate > 0 and args.duration > 0):
        raise ValueError('--rate and --duration must be positive')
    return args, parts[1], int(parts[0][5:])


def main(argv=None):
    """Entry point of ``ros2 run swarm_sim flood``; returns the exit status."""
    try:
        args, topic_kind, drone_id = _parse(argv)
    except ValueError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    rclpy.init()
    node = rclpy.create_node('flood')
    try:
        msg = garbage(topic_kind, args.kind, drone_id)
        pub = node.create_publisher(type(msg), args.topic, qos.COMMAND)
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        sent, period = 0, 1.0 / args.rate
        started = time.monotonic()
        end = started + args.duration
        while (now := time.monotonic()) < end:
            # Catch up in bursts: one sleep per message cannot pace 10 kHz.
            due = min(int((now - started) / period) + 1, round(args.duration * args.rate))
            for _ in range(due - sent):
                pub.publish(msg)
            sent = max(sent, due)
            time.sleep(0.0005)
        seconds = time.monotonic() - started
        print(json.dumps({'sent': sent, 'seconds': seconds, 'rate_hz': sent / seconds}))
    except KeyboardInterrupt:
        return 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
