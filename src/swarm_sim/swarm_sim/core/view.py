"""What one drone knows of the swarm and the world at one tick: :class:`DroneView` (no ROS).

The drone's own state is exact (its odometry); everything else is as perceived (the relay's
noisy view, filtered or not) with the uncertainty the filter reports
(:class:`swarm_sim.core.perception.ObservationFilter`; zero without a filter). The safety
shield (:func:`swarm_sim.core.safety.shield`) checks a command against it; the control
pipeline (:class:`swarm_sim.core.pipeline.DronePipeline`) builds one on every tick.
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DroneView:
    """One drone's view: arrays in the world frame, SI units (m, m/s)."""

    own: np.ndarray                      # (4,) the drone's x, y, vx, vy (exact)
    ids: np.ndarray                      # (N,) drone ids of the rows below (its own included)
    position: np.ndarray                 # (N, 3) perceived positions
    obstacle_centres: np.ndarray         # (M, 3) perceived obstacle centres
    obstacle_radii: np.ndarray           # (M,) obstacle radii
    velocity: np.ndarray | None = None   # (N, 3) perceived velocities; None: unknown (at rest)
    goal: np.ndarray | None = None       # (3,) perceived goal; None: unknown
    position_std: np.ndarray | None = None   # (N,) std of each position [m]; None: zeros
    velocity_std: np.ndarray | None = None   # (N,) std of each velocity [m/s]; None: zeros
    obstacle_std: np.ndarray | None = None   # (M,) std of each obstacle centre [m]; None: zeros

    @classmethod
    def exact(cls, own, ids, position, obstacle_centres, obstacle_radii, velocity=None,
              goal=None):
        """Return the view of a drone that perceives everything exactly (every std zero)."""
        return cls(np.asarray(own, float), np.asarray(ids), np.asarray(position, float),
                   np.asarray(obstacle_centres, float).reshape(-1, 3),
                   np.asarray(obstacle_radii, float), velocity=velocity, goal=goal)

    def stds(self):
        """Return ``(position_std (N,), velocity_std (N,), obstacle_std (M,))``, zeros if unset."""
        n, m = len(self.ids), len(np.asarray(self.obstacle_radii))
        return tuple(np.zeros(k) if a is None else np.asarray(a, float)
                     for a, k in ((self.position_std, n), (self.velocity_std, n),
                                  (self.obstacle_std, m)))
