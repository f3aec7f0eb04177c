"""Garbage on every topic and service of the graph: rejected, counted, and without effect.

The whole per-drone loop is composed over rclpy (simulator, metrics, and per drone a relay, a
controller and a PID) and flies a lockstep episode twice: clean, then with garbage published on
every topic the nodes read, all through the flight. Lockstep makes the claim exact: the second
trajectory must equal the first bit for bit, and every node must have counted what it rejected.
"""

import math

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
import rclpy
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from swarm_testing import sample_world, spin_until, write_scenario

from swarm_msgs.msg import MotorCommand, SwarmEvent, SwarmState, World
from swarm_msgs.srv import ResetEpisode
from swarm_sim.core.arrays import check_ids, MessageError
from swarm_sim.ros import qos
from swarm_sim.ros.codec import (
    fill_swarm_state,
    fill_world,
    read_swarm_state,
    stamp_to_ns,
    to_float64_array,
)
from swarm_sim.ros.nodes.controller_node import ControllerNode
from swarm_sim.ros.nodes.metrics_node import MetricsNode
from swarm_sim.ros.nodes.noise_relay_node import NoiseRelayNode
from swarm_sim.ros.nodes.pid_node import PidNode
from swarm_sim.ros.nodes.sim_node import SimNode


class GoalSeeker:
    """A controller policy for the test: fly at 0.5 m/s towards the goal."""

    def command(self, own, others, others_mask, goal, obstacles, obstacle_radii):
        error = goal - own[:, :2]
        return 0.5 * error / np.linalg.norm(error, axis=1, keepdims=True)


class SeekerNode(ControllerNode):
    """The stack's controller node around :class:`GoalSeeker`."""

    def make_policy(self, cfg):
        return GoalSeeker()


FUTURE = (864_000, 0)         # ten days of sim time ahead
STALE = (0, 12_500_000)       # 12.5 ms: older than anything after the first step, never 0


def stamped(msg, stamp):
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    return msg


def garbage_messages(n):
    """Return [(message type, topic, QoS, [messages])] of garbage for every input topic."""
    nan = math.nan
    ids = np.arange(n)
    ok = np.zeros((n, 3))
    bad_lengths = fill_swarm_state(SwarmState(), 1, 0.025, ids, ok, ok, np.ones(n, np.uint8))
    bad_lengths.positions = to_float64_array(np.zeros(3 * n - 1))
    unknown_ids = fill_swarm_state(SwarmState(), 1, 0.025, [0, 99], ok[:2], ok[:2],
                                   np.ones(2, np.uint8))
    non_finite = fill_swarm_state(SwarmState(), 1, 0.025, ids, np.full((n, 3), nan), ok,
                                  np.ones(n, np.uint8))
    stale_states = stamped(fill_swarm_state(SwarmState(), 1, 0.0, ids, ok, ok,
                                            np.ones(n, np.uint8)), STALE)
    world = sample_world()
    bad_world = fill_world(World(), 0.0, world)
    bad_world.obstacle_radii = to_float64_array([0.5, 0.5])   # 1 centre, 2 radii
    nan_world = fill_world(World(), 0.0, world)
    nan_world.goal.x = nan
    # On the tick grid, far ahead: decoded before the stamp is judged (a relay reads ticks only).
    states = [stamped(m, FUTURE) for m in (bad_lengths, unknown_ids, non_finite)]
    states.append(stale_states)
    worlds = [bad_world, nan_world]

    def odom(values, stamp):
        msg = stamped(Odometry(), stamp)
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        p.x, p.y, p.z, q.x, q.y, q.z, q.w = values
        return msg

    good_pose = (0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 1.0)
    odoms = [odom((nan, *good_pose[1:]), (0, 25_000_000)),
             odom((*good_pose[:3], 0.0, 0.0, 0.0, 0.0), (0, 25_000_000)),   # no quaternion
             odom(good_pose, STALE), odom(good_pose, FUTURE)]
    cmds = []
    for speed, stamp in ((nan, (0, 0)), (1e3, (0, 0)), (0.3, FUTURE), (0.3, STALE)):
        msg = stamped(TwistStamped(), stamp)
        msg.twist.linear.x = speed
        cmds.append(msg)
    topics = [(SwarmState, '/swarm/states', qos.LOCKSTEP_STATE, states),
              (World, '/swarm/world', qos.LATCHED, worlds),
              (SwarmEvent, '/swarm/events', qos.EVENTS,
               [SwarmEvent(kind=SwarmEvent.COLLISION_DRONE_DRONE, drone_id=7, other_id=99)]),
              (ClockMsg, '/clock', qos.CLOCK, [ClockMsg()])]
    for i in range(n):
        ns = f'/drone{i}'
        rpm = [MotorCommand(drone_id=i + 1, step=0), MotorCommand(drone_id=i, step=10**9),
               MotorCommand(drone_id=i, step=0)]
        rpm[0].rpm = rpm[1].rpm = [14_468.0] * 4
        rpm[2].rpm = [nan] * 4
        topics += [(MotorCommand, f'{ns}/motor_rpm', qos.COMMAND, rpm),
                   (Odometry, f'{ns}/odom', qos.LOCKSTEP_STATE, odoms),
                   (TwistStamped, f'{ns}/cmd_vel', qos.COMMAND, cmds),
                   (SwarmState, f'{ns}/observed_states', qos.LOCKSTEP_STATE, states),
                   (World, f'{ns}/observed_world', qos.LOCKSTEP_STATE, worlds)]
    return topics


def fly(ros_context, executor, scenario, n, with_garbage):
    """Compose the graph, fly the episode; return (trajectory (T, n, 3), {label: node})."""
    nodes = {'sim': SimNode(context=ros_context, parameter_overrides=[
        Parameter('scenario', value=scenario), Parameter('startup_timeout_s', value=5.0),
        Parameter('min_state_subscribers', value=n + 2)]),
        'metrics': MetricsNode(context=ros_context, namespace='/swarm')}
    for i in range(n):
        ns = f'/drone{i}'
        nodes[f'{ns}/noise_relay'] = NoiseRelayNode(context=ros_context, namespace=ns)
        nodes[f'{ns}/controller'] = SeekerNode(context=ros_context, namespace=ns)
        nodes[f'{ns}/pid'] = PidNode(context=ros_context, namespace=ns)
    probe = rclpy.create_node('garbage_probe', context=ros_context)
    states = {}

    def record(msg):   # the simulator's states; the probe's own garbage is on the topic too
        try:
            state = read_swarm_state(msg)
            check_ids(state, n)
        except MessageError:
            return
        if stamp_to_ns(msg.header.stamp) == msg.step * 25_000_000:
            states.setdefault(msg.step, state.position)

    probe.create_subscription(SwarmState, '/swarm/states', record, qos.LOCKSTEP_STATE)
    publishers = []
    if with_garbage:
        publishers = [(probe.create_publisher(kind, topic, profile), messages)
                      for kind, topic, profile, messages in garbage_messages(n)]
        reset = probe.create_client(ResetEpisode, '/swarm/reset')
    for node in (*nodes.values(), probe):
        executor.add_node(node)
    sim = nodes['sim']
    replies, burst_at = [], [None]

    def step():
        # Every kind on every topic once per simulator step (60 bursts a flight), so the flood
        # is as large on a slow machine as on a fast one. A burst every 20 ms of wall time
        # starved the single executor on a slow day: the flight passed its 180 s bound.
        if burst_at[0] != sim.step:
            burst_at[0] = sim.step
            for publisher, messages in publishers:
                for message in messages:
                    publisher.publish(message)
        if with_garbage and sim.step == 20 and not replies:
            replies.append(reset.call_async(ResetEpisode.Request(n_drones=n + 3)))
            replies.append(reset.call_async(ResetEpisode.Request(scenario='elsewhere.yaml')))
        return sim.finished and len(states) == sim.max_step + 1

    try:
        assert spin_until(executor, step, timeout_s=180.0)
        assert spin_until(executor, lambda: all(r.done() for r in replies), timeout_s=10.0)
        assert all(not r.result().success for r in replies)   # a bad reset changes nothing
    except BaseException:   # the caller gets no nodes to destroy: a latched world left
        for node in nodes.values():   # behind would reach the next test in this domain
            executor.remove_node(node)
            node.destroy_node()
        nodes = {}
        raise
    finally:
        for node in (*nodes.values(), probe):
            executor.remove_node(node)
        probe.destroy_node()
    trajectory = np.array([states[k] for k in range(sim.max_step + 1)]).reshape(-1, n, 3)
    return trajectory, nodes


def test_garbage_on_every_topic_is_rejected_counted_and_changes_nothing(
        ros_context, executor, tmp_path):
    n = 2
    scenario = write_scenario(tmp_path, [[0.0, 0.0], [0.0, 0.6]], duration=1.5,
                              lockstep_timeout_s=5.0)
    clean, clean_nodes = fly(ros_context, executor, scenario, n, with_garbage=False)
    for node in clean_nodes.values():
        node.destroy_node()
    dirty, nodes = fly(ros_context, executor, scenario, n, with_garbage=True)
    try:
        assert clean[-1, :, 0].min() > 0.2          # the drones flew towards the goal ...
        np.testing.assert_array_equal(dirty, clean)   # ... and the garbage changed nothing
        counters = {label: dict(node.health.counters) for label, node in nodes.items()}
        assert nodes['sim'].late_inputs.sum() == 0
        expected = {'sim': [f'/drone{i}/motor_rpm' for i in range(n)],
                    'metrics': ['/swarm/states', '/swarm/world', '/swarm/events']}
        for i in range(n):
            expected[f'/drone{i}/noise_relay'] = ['/swarm/states', '/swarm/world']
            expected[f'/drone{i}/controller'] = ['odom', 'observed_states', 'observed_world']
            expected[f'/drone{i}/pid'] = ['odom', 'cmd_vel']
        for label, topics in expected.items():
            for topic in topics:
                assert counters[label].get(f'rejected {topic}', 0) > 0, (label, topic,
                                                                           counters[label])
        # Every kind of garbage was told apart, with its reason.
        pid = nodes['/drone0/pid'].health.counters
        assert pid['rejected odom'] >= 4 and pid['rejected cmd_vel'] >= 4
    finally:
        for node in nodes.values():
            node.destroy_node()
