#!/usr/bin/env python3
"""Write the SROS2 access-control policy of the swarm graph, derived from the nodes themselves.

Every node of :func:`swarm_sim.tools.bringup.plan_graph` (both controller kinds), the bring-up's
own node (``swarm_up``, with its recorder) and ``inject`` are created in this process, on a ROS
context of their own with discovery off, and asked through the ROS graph API what they publish,
subscribe, serve and call. Each process of the process-per-node graph gets one enclave holding
exactly that (least privilege: ``/drone1/pid`` may publish ``/drone1/motor_rpm`` and nothing of
``/drone0``); ``/swarm/composed`` is the one enclave of ``swarm_up --compose``, where every node
shares the bring-up's process. The policy is in SROS2's format (version 0.2.0, as
``ros2 security generate_artifacts -p`` reads it); see docs/security.md for how it is used::

    python scripts/sros2_policy.py -o config/sros2/policy.xml       # regenerate
    python scripts/sros2_policy.py --check config/sros2/policy.xml  # exit 1 when it drifted
    python scripts/sros2_policy.py --table                          # who may do what (Markdown)

Needs the built workspace on the environment (``. scripts/lib/env.sh && swarm_prepare``).
"""

import argparse
from dataclasses import dataclass, field
import difflib
import os
from pathlib import Path
import re
import sys
import xml.etree.ElementTree as ET


ENCLAVE_ROOT = '/swarm'
SWARM_UP = ('/', 'swarm_up')        # rclpy.create_node('swarm_up') in swarm_sim.tools.swarm_up
INJECT = ('/', 'swarm_inject')      # rclpy.create_node('swarm_inject') in swarm_sim.tools.inject
TOOL_ENCLAVES = {SWARM_UP: f'{ENCLAVE_ROOT}/swarm_up', INJECT: f'{ENCLAVE_ROOT}/inject'}
COMPOSED_ENCLAVE = f'{ENCLAVE_ROOT}/composed'
# What every rclpy node has: its log and parameter-event publishers, its parameter and type
# description services. The table lists them once instead of on every row.
NODE_TOPICS = frozenset({'/rosout', '/parameter_events'})
NODE_SERVICES = frozenset(f'~/{name}' for name in (
    'describe_parameters', 'get_parameter_types', 'get_parameters', 'get_type_description',
    'list_parameters', 'set_parameters', 'set_parameters_atomically'))


@dataclass
class Access:
    """What one node does on the graph: fully qualified topic and service names."""

    publish: set = field(default_factory=set)
    subscribe: set = field(default_factory=set)
    reply: set = field(default_factory=set)     # services it serves
    request: set = field(default_factory=set)   # services it calls

    def update(self, other):
        """Add everything ``other`` does."""
        for kind in ('publish', 'subscribe', 'reply', 'request'):
            getattr(self, kind).update(getattr(other, kind))


def enclave_path(ns, name):
    """Return the enclave of node ``name`` in ``ns``: ``/swarm/drone0/pid``, ``/swarm/sim``."""
    label = f'{ns.rstrip("/")}/{name}'.strip('/')
    return f'{ENCLAVE_ROOT}/{label.removeprefix(ENCLAVE_ROOT.strip("/") + "/")}'


def node_access(node):
    """Return the :class:`Access` of ``node``, as the ROS graph reports it."""
    name, ns = node.get_name(), node.get_namespace()

    def names(query):
        return {topic for topic, _ in query(name, ns)}

    return Access(publish=names(node.get_publisher_names_and_types_by_node),
                  subscribe=names(node.get_subscriber_names_and_types_by_node),
                  reply=names(node.get_service_names_and_types_by_node),
                  request=names(node.get_client_names_and_types_by_node))


def graph_access(n_drones, scenario_name='deployment'):
    """Return ``({(ns, node): Access}, [(ns, node) of the graph in plan order])``.

    Creates the nodes (never spins them) on contexts of this process with discovery off, so
    nothing of another run on the machine is seen and nothing is sent.
    """
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter_client import AsyncParameterClient

    from swarm_msgs.msg import SwarmState
    from swarm_sim.core.resources import reward_config_path, scenario_path
    from swarm_sim.core.reward import RewardParams
    from swarm_sim.core.scenario import load_scenario
    from swarm_sim.core.spec import EpisodeSpec
    from swarm_sim.ros import qos
    from swarm_sim.tools.bringup import ComposedGraph, CONTROLLERS, plan_graph
    from swarm_sim.tools.swarm_up_ros import Supervisor

    path = scenario_path(scenario_name)
    scenario = load_scenario(path, {'n_drones': n_drones})
    access, order = {}, []
    for controller in sorted(CONTROLLERS):   # both controllers fly as /drone<i>/controller
        context = Context()
        rclpy.init(context=context, args=[])
        executor = SingleThreadedExecutor(context=context)
        graph = ComposedGraph(plan_graph(path, scenario, EpisodeSpec(controller=controller)),
                              executor, context=context)
        try:
            graph.start()
            for node in graph.nodes.values():
                key = (node.get_namespace(), node.get_name())
                if key not in access:
                    access[key] = Access()
                    order.append(key)
                access[key].update(node_access(node))
        finally:
            graph.stop()
            executor.shutdown()
            rclpy.try_shutdown(context=context)

    context = Context()
    rclpy.init(context=context, args=[])
    try:
        up = rclpy.create_node(SWARM_UP[1], namespace=SWARM_UP[0], context=context)
        Supervisor(up, scenario, RewardParams.from_yaml(reward_config_path()))
        access[SWARM_UP] = node_access(up)
        # --record: the recorder subscribes to every topic that appears in the graph, but an
        # action's own (hidden) topics, as ros2 bag record (swarm_sim.ros.recorder.GraphTap).
        for node_access_ in list(access.values()):
            access[SWARM_UP].subscribe.update(t for t in node_access_.publish
                                              if '/_action/' not in t)
        inject = rclpy.create_node(INJECT[1], namespace=INJECT[0], context=context)
        # inject --all first reads the drone ids off /swarm/states (inject._wait_for_drones).
        inject.create_subscription(SwarmState, '/swarm/states', lambda _: None,
                                   qos.SENSOR_STATE)
        relays = [key for key in order if key[1] == 'noise_relay']
        for ns, name in relays:   # what inject does for each target relay
            AsyncParameterClient(inject, f'{ns.rstrip("/")}/{name}')
        access[INJECT] = node_access(inject)
        up.destroy_node()
        inject.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    return access, order


def enclaves(access, order):
    """Return ``[(enclave path, [(ns, node), ...])]``: one per process, then the composed one."""
    return ([(enclave_path(*key), [key]) for key in order]
            + [(path, [key]) for key, path in TOOL_ENCLAVES.items()]
            + [(COMPOSED_ENCLAVE, [*order, SWARM_UP])])


def _relative(name, ns, node):
    own = f'{ns.rstrip("/")}/{node}/'
    return f'~/{name[len(own):]}' if name.startswith(own) else name


def profile_rules(access, key):
    """Return ``[(element, attribute, [names])]`` of one profile, in the policy's order."""
    ns, node = key
    a = access[key]
    rules = [('topics', 'publish', a.publish), ('topics', 'subscribe', a.subscribe),
             ('services', 'reply', a.reply), ('services', 'request', a.request)]
    return [(element, attribute, sorted(_relative(n, ns, node) for n in names))
            for element, attribute, names in rules if names]


def policy_xml(access, order, n_drones):
    """Return the policy document (text) for the graph described by ``access``."""
    root = ET.Element('policy', version='0.2.0')
    # No double hyphen in the text: an XML comment cannot hold one.
    root.append(ET.Comment(
        f" Generated by scripts/sros2_policy.py for {n_drones} drones from the nodes' own "
        'publishers, subscriptions, services and clients. Do not edit by hand: regenerate it '
        'as config/sros2/README.md says. '))
    all_enclaves = ET.SubElement(root, 'enclaves')
    for path, keys in enclaves(access, order):
        profiles = ET.SubElement(ET.SubElement(all_enclaves, 'enclave', path=path), 'profiles')
        for ns, node in keys:
            profile = ET.SubElement(profiles, 'profile', ns=ns, node=node)
            for element, attribute, names in profile_rules(access, (ns, node)):
                group = ET.SubElement(profile, element, {attribute: 'ALLOW'})
                for name in names:
                    ET.SubElement(group, element[:-1]).text = name
    ET.indent(root, '  ')
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, 'unicode') + '\n'


def _generic(name):
    return re.sub(r'/drone\d+(?=/|$)', '/drone<i>', name)


def policy_table(access, order):
    """Return a Markdown table of who may do what (per-drone rows folded into ``drone<i>``)."""
    lines = ['| enclave | node | publishes | subscribes | serves | calls |',
             '|---|---|---|---|---|---|']
    seen = set()
    for path, keys in enclaves(access, order)[:-1]:
        ns, node = keys[0]
        cells = []
        for element, attribute in (('topics', 'publish'), ('topics', 'subscribe'),
                                   ('services', 'reply'), ('services', 'request')):
            names = next((n for e, a, n in profile_rules(access, keys[0])
                          if (e, a) == (element, attribute)), [])
            standard = NODE_TOPICS if attribute == 'publish' else (
                NODE_SERVICES if attribute == 'reply' else frozenset())
            shown = sorted({_generic(n) for n in names if n not in standard})
            if standard and standard <= set(names):
                shown.append('(node defaults)')
            cells.append(', '.join(f'`{n}`' if n[0] in '/~' else n for n in shown) or '-')
        row = f'| `{_generic(path)}` | `{_generic(ns)}` `{node}` | ' + ' | '.join(cells) + ' |'
        if row not in seen:
            seen.add(row)
            lines.append(row)
    return '\n'.join(lines) + '\n'


def build_parser():
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='scripts/sros2_policy.py', description=__doc__.split('\n\n')[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('--drones', type=int, default=0,
                        help="number of drones; 0: the scenario's")
    parser.add_argument('--scenario', default='deployment', help='scenario name or YAML path')
    what = parser.add_mutually_exclusive_group()
    what.add_argument('-o', '--output', type=Path, help='write the policy here (default stdout)')
    what.add_argument('--check', type=Path, metavar='FILE',
                      help='compare with FILE instead; exit 1 and show the difference if unequal')
    what.add_argument('--table', action='store_true', help='print the Markdown table instead')
    return parser


def main(argv=None):
    """Entry point; returns the exit status."""
    args = build_parser().parse_args(argv)
    if args.drones < 0:
        print(f"error: --drones {args.drones}: give a count >= 1 (0: the scenario's)",
              file=sys.stderr)
        return 2
    n_drones = args.drones
    if not n_drones:
        from swarm_sim.core.resources import scenario_path
        from swarm_sim.core.scenario import load_scenario

        n_drones = load_scenario(scenario_path(args.scenario)).n_drones
    access, order = graph_access(n_drones, args.scenario)
    if args.table:
        sys.stdout.write(policy_table(access, order))
        return 0
    text = policy_xml(access, order, n_drones)
    if args.check:
        committed = args.check.read_text() if args.check.exists() else ''
        if committed == text:
            return 0
        sys.stdout.writelines(difflib.unified_diff(
            committed.splitlines(True), text.splitlines(True), str(args.check), 'generated'))
        print(f"error: {args.check} differs from the graph's policy; regenerate it with "
              f'python scripts/sros2_policy.py --drones {n_drones} -o {args.check}',
              file=sys.stderr)
        return 1
    if args.output:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
