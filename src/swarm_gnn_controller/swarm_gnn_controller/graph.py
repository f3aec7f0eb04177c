"""Graph and feature construction for the swarm GNN (no ROS, no learning).

The swarm is described by padded arrays; the graph is dense and typed:

* receivers are boids (the only dynamic entities), ``N`` per swarm;
* each receiver has three sender sets, one per edge kind (thesis Chapter 2.2):
  ``goal -> boid`` (always present: every drone knows the goal),
  ``obstacle -> boid`` (always present: obstacles come from the latched world description),
  ``boid -> boid`` (only other boids within ``sensing_radius``: what a drone perceives).

Every feature is receiver-relative (sender minus receiver) except the receiver's own velocity,
so predictions are invariant to translations of the whole scene. With ``frame='goal'`` every
vector (offsets, unit vectors, velocities) is also expressed in the receiver's goal frame, whose
x axis points from the receiver to the goal it perceives, and the prediction is turned back
into the world frame (``Graph.frame``): the policy is then equivariant to rotations of the
whole scene in the plane, exactly, whatever its weights. Distances to the goal and to
obstacles are clipped at ``far_clip`` so that a goal far outside the training distribution
still gives a bounded, meaningful input ("the goal is far, in this direction").

With ``uncertainty`` each boid edge also carries how uncertain the receiver is about that
sender: the standard deviations of its position [m] and velocity [m/s] estimates (the
observation filter's, ``swarm_sim.core.perception``; 0 for a perfect view). Sender rows then have
``2d + 2`` columns, ``[position, velocity, position std, velocity std]``.

Shapes: ``B`` swarms (or drones, for local views), ``N`` receivers, ``K`` senders of one kind,
``d`` spatial dimension, states are ``[position (d), velocity (d)]`` in [m] and [m/s].
"""

from dataclasses import asdict, dataclass
from typing import NamedTuple, Optional

import torch


FEATURE_SCHEMA_VERSION = 1
EDGE_KINDS = ('goal', 'obstacle', 'boid')
FRAMES = ('world', 'goal')
_EPS = 1e-6
_MIN_SPEED = 0.05  # [m/s] below this the heading-frame features fade out
STD_COLUMNS = 2    # [position std, velocity std] of a sender, with ``uncertainty``


@dataclass(frozen=True)
class FeatureConfig:
    """How states become graph features.

    Attributes:
        dim: spatial dimension d (2 for the planar swarm).
        sensing_radius: boid -> boid edges exist only below this distance [m].
        far_clip: goal and obstacle distances are clipped to this value [m].
        output: what the network predicts per boid: ``'delta_state'`` (the change of
            [p, v] over one step, the thesis's choice) or ``'delta_velocity'`` (the change of
            v only; the position follows by semi-implicit Euler, p' = p + dt v').
        dt: time step of one prediction [s].
        heading_frame: also give goal and obstacle edges the (clipped) offset in the receiver's
            heading frame, [along, left of] the velocity direction (Boids' obstacle look-ahead
            works in that frame); the heading fades to 0 below 0.05 m/s.
        frame: ``'world'`` (vectors as they are) or ``'goal'`` (every vector rotated into the
            receiver's goal frame, x towards the goal; needs dim 2; the goal direction of a
            receiver on the goal itself is +x of the world).
        uncertainty: also give boid edges the receiver's uncertainty about the sender
            (standard deviations of its position and velocity estimates).

    """

    dim: int = 2
    sensing_radius: float = 2.0
    far_clip: float = 4.0
    output: str = 'delta_state'
    dt: float = 0.2
    heading_frame: bool = False
    frame: str = 'world'
    uncertainty: bool = False

    def __post_init__(self):
        """Refuse unknown output kinds and frames and non-positive sizes."""
        if self.output not in ('delta_state', 'delta_velocity'):
            raise ValueError(f"output must be 'delta_state' or 'delta_velocity', "
                             f'got {self.output!r}')
        if self.frame not in FRAMES:
            raise ValueError(f"frame must be 'world' or 'goal', got {self.frame!r}")
        if self.frame == 'goal' and self.dim != 2:
            raise ValueError(f"frame 'goal' needs dim 2 (rotations in the plane), got {self.dim}")
        if self.sensing_radius <= 0 or self.far_clip <= 0 or self.dt <= 0:
            raise ValueError('sensing_radius, far_clip and dt must be > 0')

    def out_size(self) -> int:
        """Return the size of the network output per boid."""
        return 2 * self.dim if self.output == 'delta_state' else self.dim

    def node_size(self) -> int:
        """Return the size of the receiver feature vector."""
        return self.dim

    def edge_sizes(self) -> dict:
        """Return the size of the edge feature vector of each edge kind."""
        d = self.dim
        h = 2 if self.heading_frame else 0
        u = STD_COLUMNS if self.uncertainty else 0
        return {'goal': 2 * d + 1 + h, 'obstacle': 2 * d + 2 + h, 'boid': 3 * d + 1 + u}

    def sender_columns(self, others: torch.Tensor, std: Optional[torch.Tensor] = None):
        """Return sender rows (..., K, 2d) with the columns these features need.

        With ``uncertainty``: ``std`` (..., K, 2) appended, zeros where it is None (a perfect
        view), rows that already carry it kept; without: the state columns only.
        """
        width = 2 * self.dim
        if not self.uncertainty:
            return others[..., :width]
        if others.shape[-1] == width + STD_COLUMNS:
            return others
        if std is None:
            std = others.new_zeros(others.shape[:-1] + (STD_COLUMNS,))
        return torch.cat([others[..., :width], std.to(others.dtype)], dim=-1)

    def to_dict(self) -> dict:
        """Return a plain dict (for checkpoints)."""
        return asdict(self)


class World(NamedTuple):
    """Static entities of each swarm.

    Attributes:
        goal: (B, d) goal position [m].
        obstacles: (B, M, d) obstacle centres [m].
        obstacle_radii: (B, M) obstacle radii [m].
        obstacle_mask: (B, M) bool, True where an obstacle exists.

    """

    goal: torch.Tensor
    obstacles: torch.Tensor
    obstacle_radii: torch.Tensor
    obstacle_mask: torch.Tensor


class EdgeSet(NamedTuple):
    """Dense edges of one kind: ``features`` (B, N, K, F) and ``mask`` (B, N, K) bool."""

    features: torch.Tensor
    mask: torch.Tensor


class Graph(NamedTuple):
    """Receiver states (B, N, 2d), features (B, N, F_node), mask (B, N), one EdgeSet per kind.

    ``frame`` (B, N, 2, 2) is each receiver's goal frame when the features are in it
    (:func:`goal_frame`, :func:`to_frame`, :func:`from_frame`), else None.
    """

    states: torch.Tensor
    nodes: torch.Tensor
    node_mask: torch.Tensor
    edges: dict
    frame: Optional[torch.Tensor] = None


def to_frame(vec: torch.Tensor, frame: torch.Tensor) -> torch.Tensor:
    """Rotate planar vectors (B, N, K, 2) into each receiver's frame (B, N, 2, 2)."""
    return torch.matmul(vec, frame)


def from_frame(vec: torch.Tensor, frame: torch.Tensor) -> torch.Tensor:
    """Rotate planar vectors (B, N, K, 2) given in each receiver's frame back into the world."""
    return torch.matmul(vec, frame.transpose(-1, -2))


def goal_frame(recv_pos: torch.Tensor, goal_pos: torch.Tensor) -> torch.Tensor:
    """Return the frames (B, N, 2, 2) of receivers (B, N, 2) seeing the goal at (B, N or 1, 2).

    A frame's x axis points from the receiver to the goal (the world's +x where the two
    coincide); row vectors times the frame are in it (:func:`to_frame`).
    """
    rel = goal_pos - recv_pos
    dist = torch.linalg.vector_norm(rel, dim=-1, keepdim=True)
    x_axis = torch.zeros_like(rel)
    x_axis[..., 0] = 1.0
    unit = torch.where(dist > _EPS, rel / dist.clamp_min(_EPS), x_axis)
    c, s = unit[..., 0], unit[..., 1]
    return torch.stack([torch.stack([c, -s], -1), torch.stack([s, c], -1)], -2)


def _relative(recv_pos: torch.Tensor, send_pos: torch.Tensor):
    """Return rel = send - recv, distance |rel| (..., 1) and unit vector (safe at 0)."""
    rel = send_pos - recv_pos
    dist = torch.linalg.vector_norm(rel, dim=-1, keepdim=True)
    unit = rel / dist.clamp_min(_EPS)
    return rel, dist, unit


def _edge_sets(
    cfg: FeatureConfig,
    recv: torch.Tensor,
    recv_mask: torch.Tensor,
    boid_senders: torch.Tensor,
    boid_sender_mask: torch.Tensor,
    world: World,
    goal_pos: torch.Tensor,
    obstacle_pos: torch.Tensor,
    frame: Optional[torch.Tensor] = None,
) -> dict:
    """Build the three edge sets.

    Args:
        cfg: feature configuration.
        recv: (B, N, 2d) receiver states.
        recv_mask: (B, N) receivers present.
        boid_senders: (B, N or 1, K, 2d) sender boid states as seen by each receiver
            (2d + 2 columns with ``cfg.uncertainty``: the stds follow the state).
        boid_sender_mask: (B, N, K) sender present and not the receiver itself.
        world: static entities (radii and masks are used from here).
        goal_pos: (B, N or 1, 1, d) goal position as seen by each receiver.
        obstacle_pos: (B, N or 1, M, d) obstacle centres as seen by each receiver.
        frame: (B, N, 2, 2) each receiver's goal frame, or None for world-frame features.

    """
    d = cfg.dim
    rp = recv[..., None, :d]  # (B, N, 1, d)
    rv = recv[..., None, d:]
    rmask = recv_mask[:, :, None]
    boid_std = boid_senders[..., 2 * d:]    # empty without cfg.uncertainty
    boid_senders = boid_senders[..., :2 * d]
    if frame is not None:   # every vector in the receiver's goal frame (B, N, 2, 2)
        rp, rv = torch.zeros_like(rp), to_frame(rv, frame)
        goal_pos = to_frame(goal_pos - recv[..., None, :d], frame)
        obstacle_pos = to_frame(obstacle_pos - recv[..., None, :d], frame)
        boid_senders = torch.cat([to_frame(boid_senders[..., :d] - recv[..., None, :d], frame),
                                  to_frame(boid_senders[..., d:], frame)], dim=-1)

    def in_heading_frame(vec):  # (..., d) -> [(..., 1), (..., 1)]: along, left of the heading
        if not cfg.heading_frame:
            return []
        heading = rv / torch.linalg.vector_norm(rv, dim=-1, keepdim=True).clamp_min(_MIN_SPEED)
        along = (vec * heading).sum(-1, keepdim=True)
        left = heading[..., :1] * vec[..., 1:2] - heading[..., 1:2] * vec[..., :1]
        return [along, left]

    rel, dist, unit = _relative(rp, goal_pos)
    dist_c = dist.clamp_max(cfg.far_clip)
    goal_f = torch.cat([unit * dist_c, unit, dist_c, *in_heading_frame(unit * dist_c)], dim=-1)
    goal_m = rmask

    rel, dist, unit = _relative(rp, obstacle_pos)
    radii = world.obstacle_radii[:, None, :, None].expand_as(dist)
    dist_c = dist.clamp_max(cfg.far_clip)
    surface = (dist - radii).clamp_max(cfg.far_clip)
    obst_f = torch.cat([unit * dist_c, unit, surface, radii, *in_heading_frame(unit * dist_c)],
                       dim=-1)
    obst_m = rmask & world.obstacle_mask[:, None, :]

    rel, dist, unit = _relative(rp, boid_senders[..., :d])
    relvel = boid_senders[..., d:] - rv
    boid_f = torch.cat([rel, unit, dist, relvel,
                        boid_std.expand(*rel.shape[:-1], boid_std.shape[-1])], dim=-1)
    boid_m = rmask & boid_sender_mask & (dist[..., 0] < cfg.sensing_radius)

    return {
        'goal': EdgeSet(goal_f, goal_m),
        'obstacle': EdgeSet(obst_f, obst_m),
        'boid': EdgeSet(boid_f, boid_m),
    }


def _perceive(x: torch.Tensor, sigma: float, generator: Optional[torch.Generator]):
    """Return x plus Gaussian noise of std sigma (x unchanged when sigma is 0)."""
    if sigma <= 0.0:
        return x
    noise = torch.randn(x.shape, generator=generator, device=x.device, dtype=x.dtype)
    return x + sigma * noise


def build_swarm_graph(
    cfg: FeatureConfig,
    boids: torch.Tensor,
    boid_mask: torch.Tensor,
    world: World,
    noise_sigma: float = 0.0,
    generator: Optional[torch.Generator] = None,
) -> Graph:
    """Build the graph of whole swarms (every boid is a receiver).

    Args:
        cfg: feature configuration.
        boids: (B, N, 2d) boid states [m, m/s]; padded rows are ignored.
        boid_mask: (B, N) bool, True for real boids.
        world: goal and obstacles.
        noise_sigma: std of perception noise [m, m/s]: each receiver sees every other entity
            through its own independent Gaussian channel and itself perfectly (Chapter 4.3).
        generator: random generator for the noise.

    Returns:
        Graph with N receivers and senders goal (1), obstacles (M), boids (N, self excluded).

    """
    b, n, _ = boids.shape
    m = world.obstacles.shape[1]
    d = cfg.dim
    eye = torch.eye(n, dtype=torch.bool, device=boids.device)
    sender_mask = boid_mask[:, None, :] & ~eye  # (B, N, N)
    if noise_sigma > 0.0:
        senders = _perceive(boids[:, None].expand(b, n, n, 2 * d), noise_sigma, generator)
        if cfg.uncertainty:   # raw noise, unfiltered: the stds are the noise's
            senders = cfg.sender_columns(senders, torch.full(
                senders.shape[:-1] + (STD_COLUMNS,), noise_sigma, dtype=senders.dtype,
                device=senders.device))
        goal = _perceive(world.goal[:, None, None].expand(b, n, 1, d), noise_sigma, generator)
        obst = _perceive(world.obstacles[:, None].expand(b, n, m, d), noise_sigma, generator)
    else:
        senders = cfg.sender_columns(boids[:, None])
        goal = world.goal[:, None, None]
        obst = world.obstacles[:, None]
    return _graph(cfg, boids, boid_mask, senders, sender_mask, world, goal, obst)


def build_local_graph(
    cfg: FeatureConfig,
    own: torch.Tensor,
    others: torch.Tensor,
    others_mask: torch.Tensor,
    world: World,
) -> Graph:
    """Build the graph a single drone sees: itself as the only receiver.

    Args:
        cfg: feature configuration.
        own: (B, 2d) the drone's own state [m, m/s].
        others: (B, K, 2d) perceived states of the other drones (2d + 2 columns: with the
            stds of those estimates; see :meth:`FeatureConfig.sender_columns`).
        others_mask: (B, K) bool, True for valid rows.
        world: goal and obstacles as perceived by the drone.

    Returns:
        Graph with N = 1 receiver; its prediction equals the one of the same drone in
        :func:`build_swarm_graph` for the same perceived states.

    """
    recv = own[:, None]
    recv_mask = torch.ones(own.shape[0], 1, dtype=torch.bool, device=own.device)
    return _graph(cfg, recv, recv_mask, cfg.sender_columns(others)[:, None],
                  others_mask[:, None], world,
                  world.goal[:, None, None], world.obstacles[:, None])


def _graph(cfg: FeatureConfig, recv: torch.Tensor, recv_mask: torch.Tensor,
           boid_senders: torch.Tensor, boid_sender_mask: torch.Tensor, world: World,
           goal_pos: torch.Tensor, obstacle_pos: torch.Tensor) -> Graph:
    """Return the Graph of receivers ``recv`` (B, N, 2d); arguments as for :func:`_edge_sets`."""
    d = cfg.dim
    frame = goal_frame(recv[..., :d], goal_pos[:, :, 0]) if cfg.frame == 'goal' else None
    edges = _edge_sets(cfg, recv, recv_mask, boid_senders, boid_sender_mask, world, goal_pos,
                       obstacle_pos, frame)
    if frame is None:
        return Graph(recv, recv[..., d:], recv_mask, edges)
    nodes = to_frame(recv[..., None, d:], frame)[..., 0, :]
    return Graph(recv, nodes, recv_mask, edges, frame)
