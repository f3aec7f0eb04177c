"""Boids baseline controller node: the expert itself flies the drone (thesis Chapter 4.3).

Same topics and shared parameters as the GNN controller (see
:mod:`swarm_sim.ros.nodes.controller_node`), so a drone can be flown by either::

    ros2 run boids_expert boids_controller --ros-args -r __ns:=/drone0 -p preset:=default
"""

from boids_expert import CONTROLLER
from boids_expert.config import PRESETS
from boids_expert.policy import make_policy
from swarm_sim.ros.lifecycle import run_node
from swarm_sim.ros.nodes.controller_node import COMMON_PARAMS, ControllerNode
from swarm_sim.ros.params import ConfigError, Param


class BoidsControllerNode(ControllerNode):
    """Per-drone Boids controller: own odom + observed swarm and world -> cmd_vel."""

    PARAMS = [
        *COMMON_PARAMS,
        Param('preset', CONTROLLER['default_model'],
              f'Boids parameters: a preset ({", ".join(PRESETS)}) or a generator YAML path'),
    ]

    def __init__(self, **kwargs):
        super().__init__('controller', **kwargs)

    def make_policy(self, cfg):
        """Return the Boids policy of the configured preset."""
        try:
            return make_policy(cfg['preset'])
        except ValueError as error:
            raise ConfigError(str(error)) from None


def main(args=None):
    """Entry point of ``ros2 run boids_expert boids_controller``."""
    return run_node(BoidsControllerNode, args, prog='boids_expert boids_controller')


if __name__ == '__main__':
    raise SystemExit(main())
