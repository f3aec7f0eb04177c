"""``ros2 run swarm_sim inject``: change the noise of drones' relays while the swarm flies.

Sets parameters of ``/drone<i>/noise_relay`` through the standard ROS 2 parameter services, so
it does what ``ros2 param set /drone1/noise_relay position_sigma 0.5`` does (the real ros2cli,
or the workspace's stand-in), for several relays and fields at once::

    ros2 run swarm_sim inject --drone 1 --position-sigma 0.5
    ros2 run swarm_sim inject --all --sigma 0.3 --dropout 0.1

``--all`` asks the simulator which drones fly (the ids of one ``/swarm/states`` message) and
changes the relay of each, as each appears, waiting up to ``--timeout`` for the last one: a
graph still being discovered gets the noise on every drone, not on the first relay seen. It
prints a line per changed relay, then one like "changed 5 of 5 relays".

Exit status 0 when every relay (of the drones asked for, or of every drone the simulator flies)
accepted every change; 1 otherwise (each refusal or missing relay is printed, and with --all so
is a simulator that was not heard); 2 for a bad command line.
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
    paragraphs = __doc__.split('\n\n')
    parser = argparse.ArgumentParser(prog='ros2 run swarm_sim inject',
                                     description=paragraphs[0].replace('``', ''),
                                     epilog=' '.join(paragraphs[3:]).replace('``', ''))
    who = parser.add_mutually_exclusive_group(required=True)
    who.add_argument('--drone', type=int, action='append', metavar='I',
                     help='drone id (repeat for several)')
    who.add_argument('--all', action='store_true',
                     help='the relay of every drone the simulator flies (the ids of its '
                          '/swarm/states)')
    parser.add_argument('--sigma', type=float, help='one sigma for positions, velocities, goal '
                                                    'and obstacles')
    for name, kind, text in FIELDS:
        parser.add_argument(f'--{name.replace("_", "-")}', type=kind, help=text)
    # 60 s: a swarm started one process per node just before `inject` (the README's
    # `swarm_up &`) flew 27 s after inject started, beside one busy process on 2 cores (2 of 2
    # runs of the README test; the relays answered after more than 10 s, the old default).
    parser.add_argument('--timeout', type=float, default=60.0,
                        help='wait this long for each relay to answer, and with --all for the '
                             "simulator's states and every drone's relay to appear [s]")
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


def _domain():
    import os

    return os.environ.get('ROS_DOMAIN_ID', '0')


def _wait_for_drones(node, deadline):
    """Return the drone ids of the first ``/swarm/states`` heard before ``deadline``, or None.

    Best effort, so that it matches the simulator in both clock modes (reliable in lockstep,
    best effort in real time). The simulator publishes states once its episode started, and
    after its end a heartbeat.
    """
    import time

    import rclpy

    from swarm_msgs.msg import SwarmState
    from swarm_sim.ros import qos

    heard = []
    subscription = node.create_subscription(
        SwarmState, '/swarm/states', lambda msg: heard.append(list(msg.ids)), qos.SENSOR_STATE)
    try:
        while not heard and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
    finally:
        node.destroy_subscription(subscription)
    return sorted({int(i) for i in heard[0]}) if heard else None


def _relays_present(node):
    return {f'{ns.rstrip("/")}/{name}' for name, ns in node.get_node_names_and_namespaces()
            if name == 'noise_relay'}


def _set(node, target, parameters, changes, timeout):
    """Set ``parameters`` on the relay ``target``; print the outcome; return whether it took.

    The request is sent again while no reply has come (after 2 s, then 4, then 8 s, until
    ``timeout``): with Fast DDS a reply can be lost when the relay's parameter service answers
    before it has discovered this client's reply reader (ros2/rmw_fastrtps#390 waits for it
    only briefly), which on a loaded machine happened to one relay in a README run and left the
    request unanswered. Setting the same values twice is harmless; the first reply counts.
    """
    import time

    import rclpy
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(node, target)
    if not client.wait_for_services(timeout_sec=timeout):
        print(f'error: {target} does not answer (is the swarm up, in this '
              f'ROS_DOMAIN_ID={_domain()}?)', file=sys.stderr)
        return False
    deadline = time.monotonic() + timeout
    futures, wait = [], 2.0
    while not any(f.done() for f in futures) and time.monotonic() < deadline:
        futures.append(client.set_parameters(parameters))
        resend_at = min(deadline, time.monotonic() + wait)
        wait = min(2 * wait, 8.0)
        while not any(f.done() for f in futures) and time.monotonic() < resend_at:
            rclpy.spin_once(node, timeout_sec=0.05)
    answered = [f for f in futures if f.done()]
    if not answered:
        print(f'error: {target} did not reply within {timeout:g} s ({len(futures)} requests '
              'sent)', file=sys.stderr)
        return False
    refused = [r.reason for r in answered[0].result().results if not r.successful]
    if refused:
        print(f'error: {target} refused: {"; ".join(refused)}', file=sys.stderr)
        return False
    print(f'{target}: ' + ', '.join(f'{k}={v}' for k, v in changes.items()))
    return True


def _inject_all(node, parameters, changes, timeout):
    """Change the relay of every drone the simulator flies; return (changed, expected) counts."""
    import time

    import rclpy

    deadline = time.monotonic() + timeout
    ids = _wait_for_drones(node, deadline)
    if ids is None:
        if node.count_publishers('/swarm/states'):
            print(f'error: the simulator published no /swarm/states within {timeout:g} s (in '
                  "lockstep it waits for every drone's nodes before its first state): rerun "
                  'once the swarm flies, or give a longer --timeout', file=sys.stderr)
        else:
            print(f'error: no simulator found within {timeout:g} s: nothing publishes '
                  f'/swarm/states (is the swarm up, in this ROS_DOMAIN_ID={_domain()}?)',
                  file=sys.stderr)
        return None
    expected = [f'/drone{i}/noise_relay' for i in ids]
    done, changed = set(), 0
    while True:
        for target in sorted((_relays_present(node) & set(expected)) - done, key=expected.index):
            done.add(target)
            changed += _set(node, target, parameters, changes, timeout)
        if len(done) == len(expected) or time.monotonic() >= deadline:
            break
        rclpy.spin_once(node, timeout_sec=0.1)
    missing = [target for target in expected if target not in done]
    if missing:
        print(f"error: {len(missing)} of the {len(expected)} drones' relays did not appear "
              f'within {timeout:g} s, not changed: {", ".join(missing)}', file=sys.stderr)
    return changed, len(expected)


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

    rclpy.init(args=['inject'])
    node = rclpy.create_node('swarm_inject')
    parameters = [Parameter(k, value=v) for k, v in changes.items()]
    try:
        if args.all:
            counts = _inject_all(node, parameters, changes, args.timeout)
            if counts is None:
                return 1
            changed, expected = counts
        else:
            targets = [f'/drone{i}/noise_relay' for i in dict.fromkeys(args.drone)]
            changed = sum(_set(node, target, parameters, changes, args.timeout)
                          for target in targets)
            expected = len(targets)
        print(f'changed {changed} of {expected} relay{"s" if expected != 1 else ""}')
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0 if changed == expected else 1


if __name__ == '__main__':
    sys.exit(main())
