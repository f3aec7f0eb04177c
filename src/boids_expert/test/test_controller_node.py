"""The Boids baseline controller node over rclpy: topics in, the expert's setpoint out."""

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter

from boids_expert.controller_node import BoidsControllerNode
from boids_expert.policy import make_policy
from swarm_msgs.msg import SwarmState, World
from swarm_sim import qos
from swarm_sim.conversions import fill_swarm_state, fill_world, WorldArrays
from swarm_sim.params import ConfigError
from swarm_sim.testing import spin_until


POS = np.array([[-1.0, 1.0, 0.5], [-1.0, 0.5, 0.5], [-0.6, 0.2, 0.5]])
VEL = np.array([[0.2, 0.1, 0.0], [0.3, 0.0, 0.0], [0.1, 0.2, 0.0]])
WORLD = WorldArrays(
    goal=np.array([3.0, 3.0, 0.5]), goal_tolerance=0.75, altitude=0.5,
    obstacle_centres=np.array([[1.5, 1.5, 0.5]]), obstacle_radii=np.array([0.5]),
    obstacle_heights=np.zeros(1), obstacle_shapes=np.zeros(1, np.uint8),
    arena_min=np.array([-5.0, -5.0, 0.0]), arena_max=np.array([6.0, 6.0, 3.0]))


def test_controller_publishes_the_boids_setpoint_for_its_tick(ros_context, executor):
    node = BoidsControllerNode(context=ros_context, namespace='/drone1')
    probe = rclpy.create_node('probe', context=ros_context)
    commands = []
    probe.create_subscription(TwistStamped, '/drone1/cmd_vel', commands.append, qos.COMMAND)
    odom_pub = probe.create_publisher(Odometry, '/drone1/odom', qos.LOCKSTEP_STATE)
    states_pub = probe.create_publisher(SwarmState, '/drone1/observed_states',
                                        qos.LOCKSTEP_STATE)
    world_pub = probe.create_publisher(World, '/drone1/observed_world', qos.LOCKSTEP_STATE)
    executor.add_node(node)
    executor.add_node(probe)
    odom = Odometry()
    odom.header.stamp.sec = 2   # t = 2.0 s: a 5 Hz controller tick
    odom.pose.pose.position.x, odom.pose.pose.position.y, odom.pose.pose.position.z = POS[1]
    odom.twist.twist.linear.x, odom.twist.twist.linear.y, _ = VEL[1]
    states = fill_swarm_state(SwarmState(), 80, 2.0, [0, 1, 2], POS, VEL, [1, 1, 1])
    world = fill_world(World(), 2.0, WORLD)

    def publish():
        for pub, msg in ((world_pub, world), (states_pub, states), (odom_pub, odom)):
            pub.publish(msg)
        return bool(commands)

    assert spin_until(executor, publish, timeout_s=10.0)
    cmd = commands[0]
    assert (cmd.header.stamp.sec, cmd.header.stamp.nanosec) == (2, 0)
    own = np.array([POS[1, 0], POS[1, 1], VEL[1, 0], VEL[1, 1]])[None]
    others = np.concatenate([POS[[0, 2], :2], VEL[[0, 2], :2]], axis=1)[None]
    expected = make_policy('default').command(
        own, others, np.ones((1, 2), bool), WORLD.goal[None, :2],
        WORLD.obstacle_centres[None, :, :2], WORLD.obstacle_radii[None])[0]
    np.testing.assert_allclose([cmd.twist.linear.x, cmd.twist.linear.y], expected, rtol=1e-12)
    for n in (node, probe):
        executor.remove_node(n)
        n.destroy_node()


def test_unknown_preset_is_a_config_error(ros_context):
    with pytest.raises(ConfigError, match='no_such_preset'):
        BoidsControllerNode(context=ros_context, namespace='/drone0',
                            parameter_overrides=[Parameter('preset', value='no_such_preset')])
