"""GNN controller node: one per drone, the learned decentralised controller of the thesis.

Builds the drone's graph from its own odom (perfect) and the relay's observed states and world,
runs one forward pass per controller tick and publishes ``cmd_vel`` = measured velocity +
predicted velocity change (see :mod:`swarm_sim.ros.nodes.controller_node` for topics and timing)::

    ros2 run swarm_gnn_controller gnn_controller --ros-args -r __ns:=/drone0 -p model:=gnn_noise

(default model ``gnn_general_fast``).

Only the checkpoint is loaded: no training code is imported. The safety shield is on by
default (``safety_distance`` 0.25 m), as the default model was benchmarked; ``-p
safety_distance:=0.0`` flies the bare policy.
"""

from dataclasses import replace

import numpy as np

from swarm_gnn_controller import CONTROLLER
from swarm_gnn_controller.checkpoint import CheckpointError
from swarm_gnn_controller.policy import GnnPolicy
from swarm_sim.core.safety import SafetyParams
from swarm_sim.ros.lifecycle import run_node
from swarm_sim.ros.nodes.controller_node import COMMON_PARAMS, ControllerNode
from swarm_sim.ros.params import ConfigError, Param


def _shield_on(param):
    """Return ``param``, or the shield's margin with the shield's default when it is that."""
    if param.name != 'safety_distance':
        return param
    return replace(param, default=SafetyParams.distance, description=(
        "safety shield (swarm_sim.core.safety): margin kept from the other drones' estimated "
        'centres [m], widened by safety_sigmas standard deviations of the estimates; on by '
        'default for the GNN, as gnn_general_fast was benchmarked (docs/generalization.md); 0: no '
        'shield'))


class GnnControllerNode(ControllerNode):
    """Per-drone GNN controller: own odom + observed swarm and world -> cmd_vel."""

    PARAMS = [
        *map(_shield_on, COMMON_PARAMS),
        Param('model', CONTROLLER['default_model'],
              'checkpoint: a shipped model name or a .pt file path'),
        Param('max_delta_v', 0.0,
              'clip of the predicted velocity change per tick [m/s]; 0 disables', 0.0, 20.0),
    ]

    def __init__(self, **kwargs):
        super().__init__('controller', **kwargs)

    def make_policy(self, cfg):
        """Return the GNN policy of the configured checkpoint."""
        import torch

        torch.set_num_threads(1)  # one forward pass of a tiny graph: threads only cost
        try:
            policy = GnnPolicy.from_checkpoint(cfg['model'],
                                               max_delta_v=cfg['max_delta_v'] or None)
        except CheckpointError as error:
            raise ConfigError(str(error)) from None
        # One forward pass now, so the first tick does not pay torch's first-call costs.
        policy.command(np.zeros((1, 4)), np.zeros((1, 1, 4)), np.ones((1, 1), bool),
                       np.ones((1, 2)), np.zeros((1, 1, 2)), np.ones((1, 1)))
        return policy


def main(args=None):
    """Entry point of ``ros2 run swarm_gnn_controller gnn_controller``."""
    return run_node(GnnControllerNode, args, prog='swarm_gnn_controller gnn_controller')


if __name__ == '__main__':
    raise SystemExit(main())
