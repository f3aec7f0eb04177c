"""ROS-free GNN control policy: velocity setpoints from what each drone perceives.

The command of a drone is its measured velocity plus the velocity change its own node predicts
over one demonstration step (thesis Chapter 3): ``v_cmd = v + delta_v``, optionally with
``|delta_v|`` clipped. The Boids baseline of ``boids_expert`` offers the same ``command``
signature, so controller nodes and the in-process experiment runner can swap the two.
"""

from typing import Optional

import numpy as np
import torch

from swarm_gnn_controller.checkpoint import load_checkpoint
from swarm_gnn_controller.dynamics import GnnDynamics
from swarm_gnn_controller.graph import World


class GnnPolicy:
    """Decentralised velocity controller built around a trained :class:`GnnDynamics`.

    Attributes:
        dynamics: the model (eval mode, on ``device``).
        dt: time step the model predicts over [s] (the controller period it was trained for).
        max_delta_v: clip of the commanded velocity change [m/s] (None: no clip).
        source: where the checkpoint came from.

    """

    def __init__(self, dynamics: GnnDynamics, dt: float, device='cpu',
                 max_delta_v: Optional[float] = None, source: str = ''):
        self.device = torch.device(device)
        self.dynamics = dynamics.to(self.device).eval()
        for p in self.dynamics.parameters():
            p.requires_grad_(False)
        self.dim = dynamics.features.dim
        self.dt = float(dt)
        self.max_delta_v = max_delta_v
        self.source = source

    @property
    def uses_uncertainty(self) -> bool:
        """Whether the model's sender features include the estimates' std (``others_std``)."""
        return self.dynamics.features.uncertainty

    @classmethod
    def from_checkpoint(cls, name_or_path, device='cpu',
                        max_delta_v: Optional[float] = None) -> 'GnnPolicy':
        """Load a checkpoint (path or shipped name); raises ``CheckpointError``."""
        ckpt = load_checkpoint(name_or_path, device=device)
        return cls(ckpt.dynamics, ckpt.dt, device, max_delta_v, ckpt.source)

    def _tensor(self, x) -> torch.Tensor:
        return torch.as_tensor(x, dtype=torch.float32, device=self.device)

    def _world(self, goal, obstacles, obstacle_radii) -> World:
        obstacles = self._tensor(obstacles)
        mask = torch.ones(obstacles.shape[:2], dtype=torch.bool, device=self.device)
        return World(self._tensor(goal), obstacles, self._tensor(obstacle_radii), mask)

    def _clip(self, dv: torch.Tensor) -> torch.Tensor:
        if self.max_delta_v is None:
            return dv
        norm = torch.linalg.vector_norm(dv, dim=-1, keepdim=True)
        return dv * (self.max_delta_v / norm.clamp_min(self.max_delta_v))

    @staticmethod
    def _like(result: torch.Tensor, ref):
        if isinstance(ref, torch.Tensor):
            return result.to(ref.device)
        dtype = ref.dtype if np.issubdtype(np.asarray(ref).dtype, np.floating) else np.float32
        return result.cpu().numpy().astype(dtype, copy=False)

    def _local_delta(self, own_t, others, others_mask, goal, obstacles, obstacle_radii,
                     others_std=None):
        others = self.dynamics.features.sender_columns(
            self._tensor(others), None if others_std is None else self._tensor(others_std))
        mask = torch.as_tensor(others_mask, dtype=torch.bool, device=self.device)
        if len(own_t) > 1:
            others, mask = self._within_sensing(own_t, others, mask)
        return self.dynamics.local_delta(own_t, others, mask,
                                         self._world(goal, obstacles, obstacle_radii))

    def _within_sensing(self, own_t, others, mask):
        """Return each drone's others (B, K', C) and mask packed to those it can sense.

        The graph masks every other drone beyond the sensing radius, and a masked edge
        contributes exactly nothing; for a batch of drones (the in-process runner's one call
        for the swarm) those rows are dropped first, which for a hundred drones is most of the
        edges. A margin of 1 cm keeps every row the graph's own float32 distance could still
        take in. A single drone (the controller node's call) keeps its rows as given.
        """
        d = self.dim
        distance = torch.linalg.vector_norm(others[..., :d] - own_t[:, None, :d], dim=-1)
        near = mask & (distance < self.dynamics.features.sensing_radius + 0.01)
        k = max(int(near.sum(dim=1).max()), 1)
        if k == others.shape[1]:
            return others, mask
        order = torch.argsort((~near).to(torch.int8), dim=1, stable=True)[:, :k]
        packed = torch.gather(others, 1, order[..., None].expand(-1, -1, others.shape[-1]))
        return packed, torch.gather(near, 1, order)

    def command(self, own, others, others_mask, goal, obstacles, obstacle_radii,
                others_std=None):
        """Return velocity setpoints (B, d) [m/s] for B drones from their local views.

        Args:
            own: (B, 2d) each drone's own state [x, y, vx, vy] (perfect) [m, m/s].
            others: (B, K, 2d) perceived states of other drones (rows beyond the sensing
                radius are ignored by the graph).
            others_mask: (B, K) bool, True for valid rows of ``others``.
            goal: (B, d) perceived goal position [m].
            obstacles: (B, M, d) perceived obstacle centres [m].
            obstacle_radii: (B, M) obstacle radii [m].
            others_std: optional (B, K, 2) standard deviations of the ``others`` estimates,
                [position (m), velocity (m/s)] (``swarm_sim.core.perception``): an input of models
                with ``FeatureConfig.uncertainty`` (None: a perfect view), ignored by others.

        Returns:
            NumPy array (or tensor, if ``own`` is one) of shape (B, d): ``v + delta_v``.

        """
        d = self.dim
        with torch.inference_mode():
            own_t = self._tensor(own)
            delta = self._local_delta(own_t, others, others_mask, goal, obstacles,
                                      obstacle_radii, others_std)
            cmd = own_t[:, d:] + self._clip(delta[:, d:])
        return self._like(cmd, own)

    def command_swarm(self, boids, boid_mask, goal, obstacles, obstacle_radii):
        """Return setpoints (B, N, d) for every drone of B swarms seen perfectly (N, 2d each).

        Same result as :meth:`command` on each drone's view of its swarm without noise, in one
        batched pass; ``boid_mask`` (B, N) marks real drones (padded rows give 0).
        """
        d = self.dim
        with torch.inference_mode():
            boids_t = self._tensor(boids)
            mask = torch.as_tensor(boid_mask, dtype=torch.bool, device=self.device)
            delta = self.dynamics.delta(boids_t, mask,
                                        self._world(goal, obstacles, obstacle_radii))
            cmd = boids_t[..., d:] + self._clip(delta[..., d:])
            cmd = torch.where(mask[..., None], cmd, 0.0)
        return self._like(cmd, boids)
