"""Shared fixtures: tiny synthetic demonstrations in the boids_expert schema, tiny models."""

import json
from pathlib import Path
import sys

import numpy as np
import pytest
import torch

from swarm_gnn_controller.dynamics import GnnDynamics, model_config_for
from swarm_gnn_controller.graph import FeatureConfig, World


# The rclpy test helpers (swarm_testing) sit beside swarm_sim's tests, outside the package.
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'swarm_sim' / 'test'))


torch.set_num_threads(1)

DT = 0.2


def simple_boids(n_traj=24, steps=12, min_boids=3, max_boids=5, n_obstacles=1, seed=0,
                 params=None):
    """Roll out a small flocking law; return arrays in the schema-1 layout."""
    rng = np.random.default_rng(seed)
    e = 1 + n_obstacles + max_boids
    states = np.zeros((n_traj, steps, e, 4), np.float32)
    mask = np.ones((n_traj, e), bool)
    radii = np.zeros((n_traj, e), np.float32)
    n_boids = rng.integers(min_boids, max_boids + 1, n_traj)
    for b in range(n_traj):
        n = n_boids[b]
        goal = rng.uniform(2, 4, 2)
        obst = rng.uniform(0.5, 1.5, (n_obstacles, 2))
        r_o = rng.uniform(0.3, 0.6, n_obstacles)
        p = rng.uniform(-1.5, 0.0, (n, 2))
        v = rng.uniform(-0.2, 0.2, (n, 2))
        mask[b, 1 + n_obstacles + n:] = False
        radii[b, 1:1 + n_obstacles] = r_o
        radii[b, 1 + n_obstacles:1 + n_obstacles + n] = 0.3
        for t in range(steps):
            states[b, t, 0, :2] = goal
            states[b, t, 1:1 + n_obstacles, :2] = obst
            states[b, t, 1 + n_obstacles:1 + n_obstacles + n] = np.concatenate([p, v], 1)
            to_goal = goal - p
            dist = np.linalg.norm(to_goal, axis=1, keepdims=True)
            a = 0.6 * to_goal / np.maximum(dist, 0.5) - v
            rel = p[:, None] - p[None]
            d2 = (rel ** 2).sum(-1) + np.eye(n)
            a += 0.05 * (rel / d2[..., None] * (d2 < 0.5)[..., None]).sum(1)
            ro = p[:, None] - obst[None]
            do = np.linalg.norm(ro, axis=-1)
            a += 0.2 * (ro / do[..., None] ** 2 * (do < r_o + 0.5)[..., None]).sum(1)
            v = v + np.clip(a, -1.0, 1.0) * DT
            p = p + v * DT
    kinds = np.array([0] + [1] * n_obstacles + [2] * max_boids, np.int8)
    return {
        'states': states, 'kinds': kinds, 'mask': mask, 'radii': radii,
        'n_boids': n_boids.astype(np.int32), 'dt': np.float64(DT), 'seed': np.int64(seed),
        'dim': 2, 'params': np.array(json.dumps(params or {'boids': {'size': 0.3}})),
        'schema_version': 1,
    }


@pytest.fixture
def tiny_npz(tmp_path):
    path = tmp_path / 'tiny.npz'
    np.savez(path, **simple_boids())
    return str(path)


def random_swarm(batch=3, n=5, m=2, seed=0, spread=1.5):
    """Return boids (B, N, 4), mask (B, N) and a World with m obstacles."""
    g = torch.Generator().manual_seed(seed)
    boids = torch.cat([spread * torch.randn(batch, n, 2, generator=g),
                       0.3 * torch.randn(batch, n, 2, generator=g)], -1)
    mask = torch.ones(batch, n, dtype=torch.bool)
    world = World(goal=3.0 * torch.randn(batch, 2, generator=g),
                  obstacles=2.0 * torch.randn(batch, m, 2, generator=g),
                  obstacle_radii=0.2 + 0.5 * torch.rand(batch, m, generator=g),
                  obstacle_mask=torch.ones(batch, m, dtype=torch.bool))
    return boids, mask, world


def make_dynamics(sensing_radius=2.0, seed=0, output_kind='delta_state', frame='world', **sizes):
    """Return an untrained model with non-trivial normalisation statistics."""
    torch.manual_seed(seed)
    features = FeatureConfig(dim=2, sensing_radius=sensing_radius, far_clip=4.0,
                             output=output_kind, dt=DT, frame=frame)
    sizes = {'edge_hidden': (32, 32), 'node_hidden': (16, 16), **sizes}
    dyn = GnnDynamics(features, model_config_for(features, **sizes))
    boids, mask, world = random_swarm(batch=16, n=5, m=2, seed=seed + 100)
    dyn.fit_normalization(boids, mask, world, boids + 0.1 * torch.randn_like(boids))
    return dyn.eval()


@pytest.fixture
def dynamics():
    return make_dynamics()
