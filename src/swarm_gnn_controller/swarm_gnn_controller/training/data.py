"""Demonstration datasets (``.npz`` schema 1 of ``boids_expert.dataset``) as padded tensors.

Read with NumPy only, so this package does not depend on the generator. Entity order in the
file: goal, the M obstacles, then the boids (padded boids at the end, masked out).
"""

from dataclasses import dataclass
import json
from typing import Optional

import numpy as np
import torch

from swarm_gnn_controller.graph import World


SUPPORTED_SCHEMA = 1
KIND_GOAL, KIND_OBSTACLE, KIND_BOID = 0, 1, 2


@dataclass
class SwarmData:
    """Trajectories of B swarms over T steps.

    Attributes:
        boids: (B, T, N, 2d) boid states [m, m/s], zeros for padded boids.
        boid_mask: (B, N) bool, True for real boids.
        world: static goal and obstacles (from the first step).
        n_boids: (B,) number of real boids.
        dt: time between steps [s].
        seed: generator seed of the file.
        params: generator parameters (dict).

    """

    boids: torch.Tensor
    boid_mask: torch.Tensor
    world: World
    n_boids: torch.Tensor
    dt: float
    seed: int
    params: dict

    @property
    def dim(self) -> int:
        """Return the spatial dimension d."""
        return self.boids.shape[-1] // 2

    def __len__(self) -> int:
        """Return the number of trajectories."""
        return self.boids.shape[0]

    def subset(self, index) -> 'SwarmData':
        """Return the trajectories selected by ``index`` (tensor of indices or bool mask)."""
        w = World(*(t[index] for t in self.world))
        return SwarmData(self.boids[index], self.boid_mask[index], w, self.n_boids[index],
                         self.dt, self.seed, self.params)

    def trim(self) -> 'SwarmData':
        """Return the data without boid columns that are padding in every trajectory."""
        n = int(self.n_boids.max()) if len(self) else 0
        keep = self.boid_mask[:, n:].any() if n < self.boid_mask.shape[1] else False
        if keep:
            return self
        return SwarmData(self.boids[:, :, :n], self.boid_mask[:, :n], self.world, self.n_boids,
                         self.dt, self.seed, self.params)

    def to(self, device) -> 'SwarmData':
        """Return a copy on ``device``."""
        w = World(*(t.to(device) for t in self.world))
        return SwarmData(self.boids.to(device), self.boid_mask.to(device), w,
                         self.n_boids.to(device), self.dt, self.seed, self.params)


def load_npz(path: str) -> SwarmData:
    """Load a demonstration file; raise ValueError with a one-line reason if it is not usable."""
    with np.load(path, allow_pickle=False) as z:
        version = int(z['schema_version']) if 'schema_version' in z else None
        if version != SUPPORTED_SCHEMA:
            raise ValueError(f'{path}: dataset schema_version {version}, expected '
                             f'{SUPPORTED_SCHEMA}')
        states = np.asarray(z['states'], dtype=np.float32)  # (B, T, E, 2d)
        kinds = np.asarray(z['kinds'])
        mask = np.asarray(z['mask'], dtype=bool)
        radii = np.asarray(z['radii'], dtype=np.float32)
        dim = int(z['dim']) if 'dim' in z else states.shape[-1] // 2
        dt = float(z['dt'])
        seed = int(z['seed']) if 'seed' in z else -1
        params = json.loads(str(z['params'])) if 'params' in z else {}
    goal_idx = np.flatnonzero(kinds == KIND_GOAL)
    obst_idx = np.flatnonzero(kinds == KIND_OBSTACLE)
    boid_idx = np.flatnonzero(kinds == KIND_BOID)
    if len(goal_idx) != 1 or len(boid_idx) == 0 or states.shape[-1] != 2 * dim:
        raise ValueError(f'{path}: need exactly one goal, some boids and states of size 2*dim')
    s0 = states[:, 0]
    world = World(
        goal=torch.from_numpy(s0[:, goal_idx[0], :dim].copy()),
        obstacles=torch.from_numpy(s0[:, obst_idx, :dim].copy()),
        obstacle_radii=torch.from_numpy(radii[:, obst_idx].copy()),
        obstacle_mask=torch.from_numpy(mask[:, obst_idx].copy()),
    )
    boid_mask = mask[:, boid_idx]
    boids = states[:, :, boid_idx] * boid_mask[:, None, :, None]
    return SwarmData(
        boids=torch.from_numpy(np.ascontiguousarray(boids)),
        boid_mask=torch.from_numpy(boid_mask.copy()),
        world=world,
        n_boids=torch.from_numpy(boid_mask.sum(1).astype(np.int64)),
        dt=dt, seed=seed, params=params)


def split_indices(n: int, val_fraction: float, test_fraction: float, seed: int):
    """Return (train, val, test) index tensors of a seeded random split of n trajectories."""
    perm = torch.from_numpy(np.random.default_rng(seed).permutation(n))
    n_val = int(round(n * val_fraction))
    n_test = int(round(n * test_fraction))
    return perm[n_val + n_test:], perm[:n_val], perm[n_val:n_val + n_test]


def windows(data: SwarmData, traj: torch.Tensor, start: torch.Tensor, horizon: int):
    """Return states (W, horizon + 1, N, 2d), masks (W, N) and world of windows.

    Window w covers steps ``start[w] .. start[w] + horizon`` of trajectory ``traj[w]``.
    """
    steps = start[:, None] + torch.arange(horizon + 1, device=start.device)
    states = data.boids[traj[:, None], steps]
    w = World(*(t[traj] for t in data.world))
    return states, data.boid_mask[traj], w


def all_starts(data: SwarmData, horizon: int, traj: Optional[torch.Tensor] = None):
    """Return (traj, start) of every window of length ``horizon`` (of the given trajectories)."""
    if traj is None:
        traj = torch.arange(len(data))
    n_start = data.boids.shape[1] - horizon
    if n_start <= 0:
        raise ValueError(f'trajectories of {data.boids.shape[1]} steps are too short for '
                         f'horizon {horizon}')
    t = traj.repeat_interleave(n_start)
    s = torch.arange(n_start).repeat(len(traj))
    return t, s


def persistence_mse(data: SwarmData) -> float:
    """Return Eq. 3.2: MSE of "next state equals current state" over all real boids."""
    diff = data.boids[:, 1:] - data.boids[:, :-1]  # (B, T-1, N, 2d)
    m = data.boid_mask[:, None, :, None].expand_as(diff)
    return float((diff[m] ** 2).mean())
