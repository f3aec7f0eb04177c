"""The controller plug-ins: the installed packages declare them, the bring-up finds them."""

import numpy as np

from swarm_sim.ros.nodes.controller_node import ControllerNode
from swarm_sim.tools.bringup import executable_path
from swarm_sim.tools.plugins import controllers, node_class, policy_factory


def test_both_controller_packages_declare_a_node_and_a_policy_for_their_default_model():
    kinds = controllers()
    assert sorted(kinds) == ['boids', 'gnn']
    for name, kind in kinds.items():
        assert executable_path(kind.package, kind.executable)   # `ros2 run` finds it
        cls = node_class(kind.package, kind.executable)           # and so does --compose
        assert issubclass(cls, ControllerNode), cls
        defaults = {p.name: p.default for p in cls.PARAMS}
        assert defaults[kind.model_param] == kind.default_model, (name, defaults)
        policy = policy_factory(name)(kind.default_model)
        command = policy.command(
            own=np.array([[0.0, 0.0, 0.0, 0.0]]), others=np.zeros((1, 0, 4)),
            others_mask=np.zeros((1, 0), bool), goal=np.array([[3.0, 0.0]]),
            obstacles=np.zeros((1, 0, 2)), obstacle_radii=np.zeros((1, 0)))
        assert command.shape == (1, 2) and command[0, 0] > 0, (name, command)  # towards the goal
