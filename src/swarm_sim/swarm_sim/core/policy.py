"""What a controller flies: the :class:`Policy` protocol (no ROS, no torch).

A policy maps a batch of drones' local views to velocity setpoints. The control pipeline
(:class:`swarm_sim.core.pipeline.DronePipeline`) builds its inputs (:func:`policy_inputs`) and
hands it, besides what every policy takes, what the policy declares it consumes:

- ``uses_uncertainty = True``: ``command`` also takes ``others_std`` (B, K, 2), the filter's
  standard deviation of each neighbour's position [m] and velocity [m/s];
- a ``see_truth(**inputs)`` method: the same drone's inputs built from the true state, just
  before each ``command`` (privileged labels for imitation; the flight does not depend on it).

The GNN (``swarm_gnn_controller.policy.GnnPolicy``) and the Boids model
(``boids_expert.boids.BoidsPolicy``) are policies; a plug-in's policy only has to match this.
"""

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    """A batch of local views in, a batch of velocity setpoints out (arrays, SI units)."""

    #: whether :meth:`command` takes ``others_std``; a policy that does not say takes none
    uses_uncertainty: bool

    def command(self, own, others, others_mask, goal, obstacles, obstacle_radii,
                others_std=None) -> np.ndarray:
        """Return setpoints (B, 2) [m/s].

        ``own`` (B, 4) each drone's x, y, vx, vy (exact); ``others`` (B, K, 4) the perceived
        neighbours, ``others_mask`` (B, K) their valid rows; ``goal`` (B, 2); ``obstacles``
        (B, M, 2) perceived centres and ``obstacle_radii`` (B, M); ``others_std`` (B, K, 2),
        handed only to a policy that :attr:`uses_uncertainty` (others need not take it).
        """


def uses_uncertainty(policy):
    """Return whether ``policy`` declares that it consumes the estimates' uncertainty."""
    return bool(getattr(policy, 'uses_uncertainty', False))
