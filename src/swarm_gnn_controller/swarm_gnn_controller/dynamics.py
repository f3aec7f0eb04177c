"""Learned swarm dynamics: features -> SwarmNet -> state change of every boid.

This is where the swarm meets the generic network (``model.py``): graph construction, feature
and target normalisation, and integration ``s(t+1) = s(t) + delta`` (the thesis's own code
predicts the change of each boid's state ``[x, y, vx, vy]`` over one step of 0.2 s).
"""

from dataclasses import replace
from typing import Optional

import torch
from torch import nn

from swarm_gnn_controller.graph import (
    build_local_graph,
    build_swarm_graph,
    EDGE_KINDS,
    FeatureConfig,
    from_frame,
    Graph,
    STD_COLUMNS,
    to_frame,
    World,
)
from swarm_gnn_controller.model import ModelConfig, SwarmNet


class Normalizer(nn.Module):
    """Affine standardisation ``(x - mean) / std`` with statistics stored as buffers."""

    def __init__(self, size: int):
        super().__init__()
        self.register_buffer('mean', torch.zeros(size))
        self.register_buffer('std', torch.ones(size))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Standardise x (..., size)."""
        return (x - self.mean) / self.std

    def inverse(self, y: torch.Tensor) -> torch.Tensor:
        """Undo the standardisation of y (..., size)."""
        return y * self.std + self.mean

    @torch.no_grad()
    def fit(self, x: torch.Tensor, mask: torch.Tensor, min_std: float = 1e-4) -> None:
        """Set mean/std from the rows of x (..., size) where mask (...) is True."""
        rows = x[mask]
        if rows.shape[0] == 0:
            return
        self.mean.copy_(rows.mean(0))
        std = rows.std(0, unbiased=False)
        self.std.copy_(torch.where(std < min_std, torch.ones_like(std), std))


def model_config_for(features: FeatureConfig, **sizes) -> ModelConfig:
    """Return the SwarmNet config whose input/output sizes match the feature config."""
    return ModelConfig(node_in=features.node_size(), edge_in=features.edge_sizes(),
                       out_dim=features.out_size(), kinds=EDGE_KINDS, **sizes)


class GnnDynamics(nn.Module):
    """Predicts each boid's one-step state change from the graph around it.

    All tensors are float32 on the module's device; states are ``[p (d), v (d)]`` in [m, m/s]
    and deltas are over one data step (dt of the demonstrations, 0.2 s).
    """

    def __init__(self, features: FeatureConfig, model: ModelConfig):
        super().__init__()
        self.features = features
        self.model_config = model
        self.net = SwarmNet(model)
        self.node_norm = Normalizer(model.node_in)
        self.edge_norm = nn.ModuleDict({k: Normalizer(model.edge_in[k]) for k in model.kinds})
        self.delta_norm = Normalizer(model.out_dim)

    def normalized(self, graph: Graph) -> tuple:
        """Return the network's inputs for ``graph``: standardised nodes and typed edges."""
        x = self.node_norm(graph.nodes)
        edges = {k: (self.edge_norm[k](graph.edges[k].features), graph.edges[k].mask)
                 for k in self.model_config.kinds}
        return x, edges

    def predict(self, graph: Graph) -> torch.Tensor:
        """Return the state change (B, N, 2d) of every receiver of ``graph`` [m, m/s]."""
        out = self.delta_norm.inverse(self.net(*self.normalized(graph)))
        if graph.frame is not None:   # predicted in each receiver's goal frame
            out = from_frame(out.unflatten(-1, (-1, 2)), graph.frame).flatten(-2)
        if self.features.output == 'delta_state':
            return out
        v = graph.states[..., self.features.dim:]
        return torch.cat([self.features.dt * (v + out), out], dim=-1)  # p' = p + dt v'

    def delta(self, boids: torch.Tensor, boid_mask: torch.Tensor, world: World,
              noise_sigma: float = 0.0,
              generator: Optional[torch.Generator] = None) -> torch.Tensor:
        """Return the state change (B, N, 2d) of every boid of swarms (B, N, 2d)."""
        graph = build_swarm_graph(self.features, boids, boid_mask, world, noise_sigma, generator)
        return self.predict(graph)

    def local_delta(self, own: torch.Tensor, others: torch.Tensor, others_mask: torch.Tensor,
                    world: World) -> torch.Tensor:
        """Return the state change (B, 2d) of single drones from their local view."""
        graph = build_local_graph(self.features, own, others, others_mask, world)
        return self.predict(graph)[:, 0]

    def step(self, boids: torch.Tensor, boid_mask: torch.Tensor, world: World,
             noise_sigma: float = 0.0,
             generator: Optional[torch.Generator] = None) -> torch.Tensor:
        """Return the next states (B, N, 2d); padded rows stay as they are."""
        delta = self.delta(boids, boid_mask, world, noise_sigma, generator)
        return torch.where(boid_mask[..., None], boids + delta, boids)

    def rollout(self, boids: torch.Tensor, boid_mask: torch.Tensor, world: World, horizon: int,
                noise_sigma: float = 0.0,
                generator: Optional[torch.Generator] = None) -> torch.Tensor:
        """Feed predictions back for ``horizon`` steps; return states (B, horizon, N, 2d)."""
        out = []
        for _ in range(horizon):
            boids = self.step(boids, boid_mask, world, noise_sigma, generator)
            out.append(boids)
        return torch.stack(out, dim=1)

    @torch.no_grad()
    def fit_normalization(self, boids: torch.Tensor, boid_mask: torch.Tensor, world: World,
                          next_boids: torch.Tensor) -> None:
        """Fit feature and target statistics on states (S, N, 2d) and their successors."""
        graph = build_swarm_graph(self.features, boids, boid_mask, world)
        self.node_norm.fit(graph.nodes, graph.node_mask)
        for k in self.model_config.kinds:
            self.edge_norm[k].fit(graph.edges[k].features, graph.edges[k].mask)
        delta = next_boids - boids
        if self.features.output == 'delta_velocity':
            delta = delta[..., self.features.dim:]
        if graph.frame is not None:   # the network predicts in each receiver's goal frame
            delta = to_frame(delta.unflatten(-1, (-1, 2)), graph.frame).flatten(-2)
        self.delta_norm.fit(delta, boid_mask)

    def normalization_stats(self) -> dict:
        """Return the normalisation statistics as plain lists (for reports and checkpoints)."""
        def pair(n):
            return {'mean': n.mean.tolist(), 'std': n.std.tolist()}
        return {'node': pair(self.node_norm), 'delta': pair(self.delta_norm),
                'edge': {k: pair(self.edge_norm[k]) for k in self.model_config.kinds}}


def with_uncertainty(dynamics: GnnDynamics) -> GnnDynamics:
    """Return a copy of ``dynamics`` whose boid edges also take the senders' uncertainty.

    The new inputs (``FeatureConfig.uncertainty``: position and velocity std [m, m/s]) enter
    with zero weights and unit normalisation, so the copy predicts exactly what ``dynamics``
    does until it is trained (fine-tuning under noise, ``dagger --uncertainty``).
    """
    features = replace(dynamics.features, uncertainty=True)
    model = model_config_for(features, **{
        k: getattr(dynamics.model_config, k)
        for k in ('edge_hidden', 'aggregate_hidden', 'node_hidden', 'aggregation')})
    out = GnnDynamics(features, model).to(next(dynamics.parameters()).device)
    state = dynamics.state_dict()
    extra = STD_COLUMNS
    weight = state['net.messages.boid.edge.weight']
    state['net.messages.boid.edge.weight'] = torch.cat(
        [weight, weight.new_zeros(weight.shape[0], extra)], dim=1)
    for name, fill in (('mean', 0.0), ('std', 1.0)):
        key = f'edge_norm.boid.{name}'
        state[key] = torch.cat([state[key], state[key].new_full((extra,), fill)])
    out.load_state_dict(state)
    return out
