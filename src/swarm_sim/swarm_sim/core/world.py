"""The task's static world (goal, obstacles, arena) as arrays, from a scenario (no ROS)."""

import numpy as np

from swarm_sim.core.arrays import WorldArrays


#: Obstacle shape codes, equal to ``swarm_msgs/World.SHAPE_*``.
SHAPES = {'sphere': 0, 'cylinder': 1}


def world_arrays(scenario):
    """Return the :class:`WorldArrays` of a scenario (goal at the flight altitude)."""
    obstacles = scenario.obstacles
    (x0, x1), (y0, y1), (z0, z1) = scenario.arena
    return WorldArrays(
        goal=np.array([*scenario.goal, scenario.altitude], dtype=float),
        goal_tolerance=scenario.goal_tolerance, altitude=scenario.altitude,
        obstacle_centres=np.array([o.centre for o in obstacles], float).reshape(-1, 3),
        obstacle_radii=np.array([o.radius for o in obstacles], float),
        obstacle_heights=np.array([o.height or 0.0 for o in obstacles], float),
        obstacle_shapes=np.array([SHAPES[o.shape] for o in obstacles], np.uint8),
        arena_min=np.array([x0, y0, z0], float), arena_max=np.array([x1, y1, z1], float))
