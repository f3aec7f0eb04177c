# ruff: noqa: F811 - the rclpy fixtures are imported from swarm_testing
"""The GNN controller node over rclpy: topics in, v + predicted delta-v out."""

from conftest import make_dynamics
import numpy as np
import pytest
from rclpy.parameter import Parameter
from swarm_testing import controller_round_trip, executor, ros_context  # noqa: F401

from swarm_gnn_controller.checkpoint import save_checkpoint
from swarm_gnn_controller.controller_node import GnnControllerNode
from swarm_gnn_controller.policy import GnnPolicy
from swarm_sim.ros.params import ConfigError


POS = np.array([[-1.0, 1.0, 0.5], [-1.0, 0.5, 0.5], [-0.6, 0.2, 0.5]])
VEL = np.array([[0.2, 0.1, 0.0], [0.3, 0.0, 0.0], [0.1, 0.2, 0.0]])


@pytest.fixture
def checkpoint(tmp_path):
    path = tmp_path / 'tiny.pt'
    save_checkpoint(path, make_dynamics(output_kind='delta_velocity'), dt=0.2)
    return str(path)


def test_controller_publishes_v_plus_predicted_delta_v(ros_context, executor, checkpoint):
    node = GnnControllerNode(context=ros_context, namespace='/drone1', parameter_overrides=[
        Parameter('model', value=checkpoint), Parameter('max_speed', value=0.0)])
    cmd, inputs = controller_round_trip(node, ros_context, executor, 1, POS, VEL,
                                        1_600_000_000)
    assert (cmd.header.stamp.sec, cmd.header.stamp.nanosec) == (1, 600_000_000)
    expected = GnnPolicy.from_checkpoint(checkpoint).command(**inputs)[0]
    np.testing.assert_allclose([cmd.twist.linear.x, cmd.twist.linear.y], expected, rtol=1e-6)
    node.destroy_node()


def test_missing_checkpoint_is_a_config_error(ros_context, tmp_path):
    with pytest.raises(ConfigError, match='missing.pt'):
        GnnControllerNode(context=ros_context, namespace='/drone0', parameter_overrides=[
            Parameter('model', value=str(tmp_path / 'missing.pt'))])
