"""``ros2 run swarm_sim inject``: change the noise of drones' relays while the swarm flies.

Sets parameters of ``/drone<i>/noise_relay`` through the standard ROS 2 parameter services, so
it does exactly what ``ros2 param set /drone1/noise_relay position_sigma 0.5`` does on a full
ROS install (ros2cli is not installable here)::

    ros2 run swarm_sim inject --drone 1 --position-sigma 0.5
    ros2 run swarm_sim inject --all --sigma 0.3 --dropout 0.1

Exit status 0 when every relay accepted every change, 1 otherwise (each refusal is printed).
"""

import argparse
import sys


FIELDS = (
    ('position_sigma', float, "noise on the other drones' positions [m]"),
    ('velocity_sigma', float, "noise on the other drones' velocities [m/s]"),
    ('goal_sigma', float, 'noise on the goal position [m]'),
    ('obstacle_sigma', float, 'noise on the obstacle centres [m]'),
    ('model', str, "noise model: 'gaussian' or 'uniform'"),
    ('dropout', float, "probability that a drone's observation is not refreshed"),
    ('delay_steps', int, 'publications between observation and delivery'),
)


def build_parser():
    """Return the command-line parser of inject."""
    parser = argparse.ArgumentParser(prog='ros2 run swarm_sim inject', description=__doc__.split(
        '\n\n')[0])
    who = parser.add_mutually_exclusive_group(required=True)
    who.add_argument('--drone', type=int, action='append', metavar='I',
                     help='drone id (repeat for several)')
    who.add_argument('--all', action='store_true', help='every relay found in the graph')
    parser.add_argument('--sigma', type=float, help='one sigma for positions, velocities, goal '
                                                    'and obstacles')
    for name, kind, text in FIELDS:
        parser.add_argument(f'--{name.replace("_", "-")}', type=kind, help=text)
    parser.add_argument('--timeout', type=float, default=10.0,
                        help='wait this long for each relay [s]')
    return parser


def changes_from(args):
    """Return the ``{parameter: value}`` changes the arguments ask for."""
    changes = {}
    if args.sigma is not None:
        changes.update({k: args.sigma for k in ('position_sigma', 'velocity_sigma',
                                                'goal_sigma', 'obstacle_sigma')})
    for name, _, _ in FIELDS:
        value = getattr(args, name)
        if value is not None:
            changes[name] = value
    return changes


def main(argv=None):
    """Entry point; returns the exit status."""
    args = build_parser().parse_args(argv)
    changes = changes_from(args)
    if not changes:
        print('error: nothing to change: give --sigma or one of the noise options (see --help)',
              file=sys.stderr)
        return 2

    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    rclpy.init(args=['inject'])
    node = rclpy.create_node('swarm_inject')
    status = 0
    try:
        if args.all:
            import time

            deadline = time.monotonic() + min(args.timeout, 3.0)
            targets = []
            while time.monotonic() < deadline and not targets:
                rclpy.spin_once(node, timeout_sec=0.1)
                targets = sorted(f'{ns.rstrip("/")}/{name}'
                                 for name, ns in node.get_node_names_and_namespaces()
                                 if name == 'noise_relay')
            if not targets:
                print('error: no noise_relay node found in the graph (is the swarm up, in this '
                      'ROS_DOMAIN_ID?)', file=sys.stderr)
                return 1
        else:
            targets = [f'/drone{i}/noise_relay' for i in args.drone]
        parameters = [Parameter(k, value=v) for k, v in changes.items()]
        for target in targets:
            client = AsyncParameterClient(node, target)
            if not client.wait_for_services(timeout_sec=args.timeout):
                print(f'error: {target} does not answer (is the swarm up, in this '
                      'ROS_DOMAIN_ID?)', file=sys.stderr)
                status = 1
                continue
            future = client.set_parameters(parameters)
            rclpy.spin_until_future_complete(node, future, timeout_sec=args.timeout)
            if not future.done():
                print(f'error: {target} did not reply within {args.timeout:g} s', file=sys.stderr)
                status = 1
                continue
            refused = [r.reason for r in future.result().results if not r.successful]
            if refused:
                print(f'error: {target} refused: {"; ".join(refused)}', file=sys.stderr)
                status = 1
            else:
                print(f'{target}: ' + ', '.join(f'{k}={v}' for k, v in changes.items()))
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
