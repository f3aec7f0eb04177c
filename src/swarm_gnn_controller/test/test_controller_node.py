# ruff: noqa: F811 - the rclpy fixtures are imported from swarm_sim.testing
"""The GNN controller node over rclpy: topics in, v + predicted delta-v out."""

from conftest import make_dynamics
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter

from swarm_gnn_controller.checkpoint import save_checkpoint
from swarm_gnn_controller.controller_node import GnnControllerNode
from swarm_gnn_controller.policy import GnnPolicy
from swarm_msgs.msg import SwarmState, World
from swarm_sim import qos
from swarm_sim.conversions import fill_swarm_state, fill_world, WorldArrays
from swarm_sim.params import ConfigError
from swarm_sim.testing import executor, ros_context, spin_until  # noqa: F401


POS = np.array([[-1.0, 1.0, 0.5], [-1.0, 0.5, 0.5], [-0.6, 0.2, 0.5]])
VEL = np.array([[0.2, 0.1, 0.0], [0.3, 0.0, 0.0], [0.1, 0.2, 0.0]])
WORLD = WorldArrays(
    goal=np.array([3.0, 3.0, 0.5]), goal_tolerance=0.75, altitude=0.5,
    obstacle_centres=np.array([[1.5, 1.5, 0.5]]), obstacle_radii=np.array([0.5]),
    obstacle_heights=np.zeros(1), obstacle_shapes=np.zeros(1, np.uint8),
    arena_min=np.array([-5.0, -5.0, 0.0]), arena_max=np.array([6.0, 6.0, 3.0]))


@pytest.fixture
def checkpoint(tmp_path):
    path = tmp_path / 'tiny.pt'
    save_checkpoint(path, make_dynamics(output_kind='delta_velocity'), dt=0.2)
    return str(path)


def test_controller_publishes_v_plus_predicted_delta_v(ros_context, executor, checkpoint):
    node = GnnControllerNode(context=ros_context, namespace='/drone1', parameter_overrides=[
        Parameter('model', value=checkpoint), Parameter('max_speed', value=0.0)])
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
    odom.header.stamp.sec, odom.header.stamp.nanosec = 1, 600_000_000   # a 5 Hz tick
    odom.pose.pose.position.x, odom.pose.pose.position.y, odom.pose.pose.position.z = POS[1]
    odom.twist.twist.linear.x, odom.twist.twist.linear.y, _ = VEL[1]
    states = fill_swarm_state(SwarmState(), 64, 1.6, [0, 1, 2], POS, VEL, [1, 1, 1])
    world = fill_world(World(), 1.6, WORLD)

    def publish():
        for pub, msg in ((world_pub, world), (states_pub, states), (odom_pub, odom)):
            pub.publish(msg)
        return bool(commands)

    assert spin_until(executor, publish, timeout_s=10.0)
    cmd = commands[0]
    assert (cmd.header.stamp.sec, cmd.header.stamp.nanosec) == (1, 600_000_000)
    own = np.array([POS[1, 0], POS[1, 1], VEL[1, 0], VEL[1, 1]])[None]
    others = np.concatenate([POS[[0, 2], :2], VEL[[0, 2], :2]], axis=1)[None]
    expected = GnnPolicy.from_checkpoint(checkpoint).command(
        own, others, np.ones((1, 2), bool), WORLD.goal[None, :2],
        WORLD.obstacle_centres[None, :, :2], WORLD.obstacle_radii[None])[0]
    np.testing.assert_allclose([cmd.twist.linear.x, cmd.twist.linear.y], expected, rtol=1e-6)
    for n in (node, probe):
        executor.remove_node(n)
        n.destroy_node()


def test_missing_checkpoint_is_a_config_error(ros_context, tmp_path):
    with pytest.raises(ConfigError, match='missing.pt'):
        GnnControllerNode(context=ros_context, namespace='/drone0', parameter_overrides=[
            Parameter('model', value=str(tmp_path / 'missing.pt'))])
