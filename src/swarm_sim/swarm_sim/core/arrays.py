"""The arrays the ROS messages decode into, and the error of input that cannot be used (no ROS).

The cores (physics, perception, the in-process runner) work on these; ``swarm_sim.ros.codec``
fills messages from them and decodes messages into them.
"""

from dataclasses import dataclass

import numpy as np


class MessageError(ValueError):
    """A message whose content cannot be used (wrong lengths, non-finite numbers, ...)."""


@dataclass(frozen=True)
class SwarmStateArrays:
    """Decoded ``swarm_msgs/SwarmState``: entry k of each array is drone ``ids[k]``."""

    step: int
    time: float        # [s] sim time of the state
    ids: np.ndarray    # (N,) int
    position: np.ndarray   # (N, 3) [m]
    velocity: np.ndarray   # (N, 3) [m/s]
    flags: np.ndarray  # (N,) uint8
    world_version: int = 0   # the World version the state was simulated in


@dataclass(frozen=True)
class WorldArrays:
    """Decoded ``swarm_msgs/World``."""

    goal: np.ndarray               # (3,) [m]
    goal_tolerance: float          # [m]
    altitude: float                # [m]
    obstacle_centres: np.ndarray   # (M, 3) [m]
    obstacle_radii: np.ndarray     # (M,) [m]
    obstacle_heights: np.ndarray   # (M,) [m]
    obstacle_shapes: np.ndarray    # (M,) uint8
    arena_min: np.ndarray          # (3,) [m]
    arena_max: np.ndarray          # (3,) [m]
    version: int = 0               # changes since the scenario's world (commands)
    plans: object = None           # swarm_sim.core.command.FlightPlans; None: all flying


@dataclass(frozen=True)
class OdometryArrays:
    """Decoded ``nav_msgs/Odometry`` of one drone."""

    stamp_ns: int            # [ns] sim time
    position: np.ndarray     # (3,) [m]
    quaternion: np.ndarray   # (4,) x, y, z, w, norm within 0.5..1.5
    velocity: np.ndarray     # (3,) [m/s]


@dataclass(frozen=True)
class MotorCommandValues:
    """Decoded ``swarm_msgs/MotorCommand``."""

    stamp_ns: int
    step: int
    drone_id: int
    rpm: tuple   # 4 floats [rpm], as sent (the simulator checks and clips them)
    source: int = 0   # what they follow: MotorCommand.SOURCE_* (0: the controller's setpoint)


def check_ids(state, n):
    """Raise MessageError unless the decoded ``state`` holds drones 0..n-1, in that order."""
    if not np.array_equal(state.ids, np.arange(n)):
        raise MessageError(f'ids {state.ids.tolist()[:8]} are not the {n} drones 0..{n - 1}')
