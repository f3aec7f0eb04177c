"""Task reward of thesis Eq. 4.1 / 4.2 and the per-episode metrics built on it (no ROS)."""

from dataclasses import asdict, dataclass, fields
import math
from pathlib import Path

import numpy as np
import yaml


@dataclass(frozen=True)
class RewardParams:
    """Constants of Eq. 4.1 (see config/reward.yaml for their meaning and units)."""

    gamma: float = 1.0
    alpha: float = 0.5
    beta: float = -0.16
    rho: float = 0.01
    collision_cost: float = 10.0
    drone_collision_distance: float = 0.1294
    obstacle_margin: float = 0.0897
    reward_hz: float = 5.0

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value):
                raise ValueError(f'reward.{f.name} must be finite, got {value}')
        for name in ('gamma', 'alpha', 'rho', 'collision_cost', 'drone_collision_distance',
                     'obstacle_margin', 'reward_hz'):
            if getattr(self, name) < 0 or (name in ('alpha', 'reward_hz')
                                          and getattr(self, name) == 0):
                raise ValueError(f'reward.{name} must be positive, got {getattr(self, name)}')

    @classmethod
    def from_yaml(cls, path):
        """Load the ``reward:`` section of a YAML file; unknown keys are an error."""
        data = yaml.safe_load(Path(path).read_text()) or {}
        section = data.get('reward', {})
        unknown = set(section) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f'{path}: unknown reward keys {sorted(unknown)}')
        return cls(**{k: float(v) for k, v in section.items()})


def pairwise_distances(position):
    """Return the (N, N) matrix of 3D distances between drones, ``inf`` on the diagonal."""
    diff = position[:, None, :] - position[None, :, :]
    dist = np.sqrt(np.einsum('ijk,ijk->ij', diff, diff))
    np.fill_diagonal(dist, np.inf)
    return dist


def obstacle_distances(position, obstacle_centres):
    """Return the (N, M) planar distances from drones to obstacle centres [m]."""
    diff = position[:, None, :2] - obstacle_centres[None, :, :2]
    return np.sqrt(np.einsum('ijk,ijk->ij', diff, diff))


def step_reward(params, position, goal, obstacle_centres, obstacle_radii, alive=None):
    """Return r_i of Eq. 4.2 for every drone, shape (N,).

    ``position`` (N, 3) [m], ``goal`` (3,) or (2,) [m], ``obstacle_centres`` (M, 3) [m],
    ``obstacle_radii`` (M,) [m]; ``alive`` (N,) bool excludes drones from the pair terms.
    """
    n = len(position)
    alive = np.ones(n, bool) if alive is None else np.asarray(alive, bool)
    d_goal = np.linalg.norm(position[:, :2] - np.asarray(goal)[:2], axis=1)
    r_goal = params.gamma / (d_goal + params.alpha) + params.beta
    d_pair = pairwise_distances(position)
    d_pair[~alive, :] = np.inf
    d_pair[:, ~alive] = np.inf
    with np.errstate(invalid='ignore'):
        r_pair = np.where(d_pair < params.drone_collision_distance, -params.collision_cost,
                          -params.rho * d_pair)
    r_pair[~np.isfinite(d_pair)] = 0.0
    r_obstacle = np.zeros(n)
    if len(obstacle_radii):
        inside = obstacle_distances(position, obstacle_centres) < (
            np.asarray(obstacle_radii)[None, :] + params.obstacle_margin)
        r_obstacle = -params.collision_cost * inside.any(axis=1)
    return r_obstacle + r_goal + r_pair.sum(axis=1)


@dataclass
class DroneRecord:
    """Per-drone episode record."""

    id: int
    reached_goal: bool = False
    time_to_goal_s: float | None = None
    collisions: int = 0
    reward: float = 0.0


class EpisodeMetrics:
    """Accumulates the metrics of one episode from states and collision events.

    Call :meth:`add_state` for every state (or every state on a reward tick) and
    :meth:`add_collision` for every contact the simulator reports; :meth:`summary` returns the
    metric keys of the run folder's ``summary.json``.
    """

    def __init__(self, params, ids, goal, goal_tolerance, obstacle_centres, obstacle_radii):
        self.params = params
        self.ids = [int(i) for i in ids]
        self.goal = np.asarray(goal, float)
        self.goal_tolerance = float(goal_tolerance)
        self.obstacle_centres = np.asarray(obstacle_centres, float).reshape(-1, 3)
        self.obstacle_radii = np.asarray(obstacle_radii, float).reshape(-1)
        self.drones = {i: DroneRecord(id=i) for i in self.ids}
        self.collisions = 0
        self.first_collision_time_s = None
        self.contacts = []   # [time_s, [drone ids]] of every collision counted
        self.min_pair_distance = math.inf
        self.min_obstacle_clearance = math.inf
        self.episode_reward = 0.0
        self.last_reward = np.zeros(len(self.ids))
        self.goal_distance = np.full(len(self.ids), math.inf)
        self.time_s = 0.0

    def retarget(self, world):
        """Take a changed world (a new goal, tolerance or obstacles) from now on.

        ``world`` is a :class:`~swarm_sim.core.arrays.WorldArrays`. A drone that reached an
        earlier goal keeps its record (``time_to_goal_s`` is the first arrival).
        """
        self.goal = np.asarray(world.goal, float)
        self.goal_tolerance = float(world.goal_tolerance)
        self.obstacle_centres = np.asarray(world.obstacle_centres, float).reshape(-1, 3)
        self.obstacle_radii = np.asarray(world.obstacle_radii, float).reshape(-1)

    def add_state(self, time_s, position, score=True):
        """Update with the state (N, 3) at ``time_s``; add its reward when ``score``."""
        self.time_s = float(time_s)
        self.goal_distance = np.linalg.norm(position[:, :2] - self.goal[:2], axis=1)
        if len(position) > 1:
            self.min_pair_distance = min(self.min_pair_distance,
                                         float(pairwise_distances(position).min()))
        if len(self.obstacle_radii):
            clearance = obstacle_distances(position, self.obstacle_centres) - self.obstacle_radii
            self.min_obstacle_clearance = min(self.min_obstacle_clearance,
                                              float(clearance.min()))
        for drone_id, distance in zip(self.ids, self.goal_distance, strict=True):
            record = self.drones[drone_id]
            if not record.reached_goal and distance <= self.goal_tolerance:
                record.reached_goal, record.time_to_goal_s = True, self.time_s
        if score:
            self.last_reward = step_reward(self.params, position, self.goal,
                                           self.obstacle_centres, self.obstacle_radii)
            for drone_id, reward in zip(self.ids, self.last_reward, strict=True):
                self.drones[drone_id].reward += float(reward)
            self.episode_reward += float(self.last_reward.sum()) / len(self.ids)

    def add_collision(self, time_s, drone_id, other_drone_id=None):
        """Count one contact of ``drone_id`` (drone-drone contacts are one collision).

        Returns False, counting nothing, when a drone id is not one of the episode's.
        """
        involved = [int(i) for i in (drone_id, other_drone_id) if i is not None]
        if any(i not in self.drones for i in involved):
            return False
        self.collisions += 1
        self.contacts.append([float(time_s), involved])
        if self.first_collision_time_s is None:
            self.first_collision_time_s = float(time_s)
        for i in involved:
            self.drones[i].collisions += 1
        return True

    def drones_at_goal(self):
        """Return the number of drones within the goal tolerance now."""
        return int((self.goal_distance <= self.goal_tolerance).sum())

    def summary(self):
        """Return the metric keys of ``summary.json`` (plain JSON types)."""
        def finite_or_none(value):
            return None if not math.isfinite(value) else float(value)

        return {
            'drones_at_goal': self.drones_at_goal(),
            'collisions': self.collisions,
            'first_collision_time_s': self.first_collision_time_s,
            'episode_reward': float(self.episode_reward),
            'final_goal_distance_m': [float(d) for d in self.goal_distance],
            'min_pair_distance_m': finite_or_none(self.min_pair_distance),
            'min_obstacle_clearance_m': finite_or_none(self.min_obstacle_clearance),
            'per_drone': [asdict(self.drones[i]) for i in self.ids],
        }
