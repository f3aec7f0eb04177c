"""The Boids baseline controller node over rclpy: topics in, the expert's setpoint out."""

import numpy as np
import pytest
from rclpy.parameter import Parameter
from swarm_testing import controller_round_trip

from boids_expert.controller_node import BoidsControllerNode
from boids_expert.policy import make_policy
from swarm_sim.ros.params import ConfigError


POS = np.array([[-1.0, 1.0, 0.5], [-1.0, 0.5, 0.5], [-0.6, 0.2, 0.5]])
VEL = np.array([[0.2, 0.1, 0.0], [0.3, 0.0, 0.0], [0.1, 0.2, 0.0]])


def test_controller_publishes_the_boids_setpoint_for_its_tick(ros_context, executor):
    node = BoidsControllerNode(context=ros_context, namespace='/drone1')
    cmd, inputs = controller_round_trip(node, ros_context, executor, 1, POS, VEL,
                                        2_000_000_000)
    assert (cmd.header.stamp.sec, cmd.header.stamp.nanosec) == (2, 0)
    expected = make_policy('default').command(**inputs)[0]
    np.testing.assert_allclose([cmd.twist.linear.x, cmd.twist.linear.y], expected, rtol=1e-12)
    node.destroy_node()


def test_unknown_preset_is_a_config_error(ros_context):
    with pytest.raises(ConfigError, match='no_such_preset'):
        BoidsControllerNode(context=ros_context, namespace='/drone0',
                            parameter_overrides=[Parameter('preset', value='no_such_preset')])


def test_with_safety_distance_the_command_is_shielded_from_a_close_neighbour(ros_context,
                                                                             executor):
    from swarm_sim.core.safety import SafetyParams, shield
    from swarm_sim.core.view import DroneView

    node = BoidsControllerNode(context=ros_context, namespace='/drone1', parameter_overrides=[
        Parameter('safety_distance', value=0.45)])
    cmd, inputs = controller_round_trip(node, ros_context, executor, 1, POS, VEL,
                                        2_000_000_000)
    policy = make_policy('default').command(**inputs)[0]
    world = inputs['obstacles'][0], inputs['obstacle_radii'][0]
    view = DroneView.exact(inputs['own'][0], np.arange(3), POS,
                           np.c_[world[0], np.zeros(len(world[1]))], world[1], velocity=VEL)
    expected = shield(policy, 1, view, SafetyParams(distance=0.45))
    got = np.array([cmd.twist.linear.x, cmd.twist.linear.y])
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    assert np.linalg.norm(got - policy) > 0.05   # the neighbours 0.5 m away held it back
    node.destroy_node()
