"""
Boids flocking model (Reynolds 1987, thesis Chapter 2.2), vectorised over batches of swarms.

Plain NumPy, no ROS. Every function takes arbitrary leading batch dimensions ``...`` in front
of the agent axis, so the same code steps one swarm for the baseline controller or thousands of
swarms for the demonstration generator.

Shapes: ``pos``/``vel`` (..., N, dim) [m], [m/s]; ``mask`` (..., N) bool, False for padded agents;
``goal`` (..., dim) [m]; ``obstacles`` (..., M, dim) [m]; ``obstacle_radii`` (..., M) [m];
``obstacle_mask`` (..., M) bool (optional). ``dim`` is 2 (the thesis) or 3.

The acceleration of boid i is the sum of five behaviours (the thesis sums them rather than
allocating by priority), clipped to ``max_acceleration``::

    a_i = w_s * (sum_{j: d_ij < size} (p_i - p_j) / d_ij^2 * (1 - tau d_ij / size)
                 + sum_{o: g_io < size} (p_i - q_io) / g_io^2)                      separation
        + w_a * (mean_j v_j - v_i)                                                  alignment
        + w_c * (mean_j p_j - p_i)                                                  cohesion
        + w_g * (v_goal - v_i)                                                      goal seeking
        + w_o * a_avoid                                                             obstacles

where j runs over the neighbours (other present agents closer than ``neighbor_radius``);
``tau = separation_taper`` (0: the thesis's plain 1/d push; 1: a push that fades to 0 at
``size``); ``q_io`` is the point of obstacle o's surface nearest to boid i, ``g_io`` the gap
to it; ``v_goal = (g - p_i) * max_speed / max(|g - p_i|, goal_slowdown_radius)`` (full
speed far away, slowing linearly to rest inside the slow-down radius); and ``a_avoid`` turns
the boid sideways around the obstacle ahead of it (see ``_avoidance_steer``). Integration is
semi-implicit Euler: ``v' = clip(v + a dt, max_speed)``, ``p' = p + v' dt``.

Sums over neighbours and obstacles run sequentially in index order, so a focal agent gets
bit-identical results whether it is stepped with its whole swarm (``step``) or alone with the
others as its neighbours (``BoidsPolicy.command``).
"""

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
import math
from pathlib import Path
from typing import Any, Optional

import numpy as np
import yaml


_TINY = 1e-12


@dataclass(frozen=True)
class BoidsParams:
    """
    Parameters of the Boids model; lengths in [m], time in [s] (or thesis units).

    Attributes:
        size: comfort distance [m]: neighbours and obstacle surfaces closer than this repel.
        neighbor_radius: only agents closer than this count as neighbours [m].
        max_speed: speed limit [m/s].
        max_acceleration: limit on the norm of the summed acceleration [m/s^2].
        dt: integration step [s].
        separation_weight: gain on sum (p_i - p_j) / d^2 [m^2/s^2].
        separation_taper: between boids, 0 keeps the thesis's 1/d push, which drops to 0
            abruptly at ``size``; 1 scales it by (1 - d / size) so it fades out continuously
            and a swarm at the goal comes to rest instead of jittering at the cut-off [-],
            in [0, 1]. Obstacle surfaces always push with the plain 1/gap law.
        alignment_weight: gain on the velocity difference to the neighbours' mean [1/s].
        cohesion_weight: gain on the offset to the neighbours' centroid [1/s^2].
        goal_weight: gain on the difference to the goal-seeking target velocity [1/s].
        goal_slowdown_radius: inside this distance the target speed falls linearly to 0 [m].
        obstacle_weight: gain on the sideways steer around the obstacle ahead [-].
        obstacle_horizon: an obstacle counts as ahead when the boid would enter its comfort
            margin within this time at its current velocity [s].

    """

    size: float
    neighbor_radius: float
    max_speed: float
    max_acceleration: float
    dt: float
    separation_weight: float
    separation_taper: float
    alignment_weight: float
    cohesion_weight: float
    goal_weight: float
    goal_slowdown_radius: float
    obstacle_weight: float
    obstacle_horizon: float

    _STRICTLY_POSITIVE = ('max_speed', 'max_acceleration', 'dt', 'goal_slowdown_radius')

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating,
                                                                 np.integer)):
                raise ValueError(
                    f'boids parameter {f.name!r} must be a number, got {value!r}')
            value = float(value)
            if not math.isfinite(value):
                raise ValueError(f'boids parameter {f.name!r} must be finite, got {value}')
            if value < 0.0:
                raise ValueError(
                    f'boids parameter {f.name!r} must be >= 0, got {value}; use a '
                    'non-negative value')
            if f.name in self._STRICTLY_POSITIVE and value == 0.0:
                raise ValueError(f'boids parameter {f.name!r} must be > 0, got {value}')
            if f.name == 'separation_taper' and value > 1.0:
                raise ValueError(f'boids parameter {f.name!r} must lie in [0, 1], got {value}')
            object.__setattr__(self, f.name, value)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> 'BoidsParams':
        """Build from a mapping; every field is required and unknown keys are refused."""
        return cls(**check_config_keys(data, [f.name for f in fields(cls)], 'boids'))

    @classmethod
    def from_yaml(cls, path, section: str = 'boids') -> 'BoidsParams':
        """Read the ``section`` mapping of a YAML config file (e.g. config/boids_default.yaml)."""
        return cls.from_dict(read_yaml_section(path, section))

    def to_dict(self) -> dict:
        """Plain dict of the parameters (JSON/YAML friendly)."""
        return asdict(self)


def check_config_keys(data, names, what: str) -> dict:
    """Return ``data`` as a dict after checking it has exactly the keys ``names``."""
    if not isinstance(data, Mapping):
        raise ValueError(f'{what} config must be a mapping of parameter names to values, got '
                         f'{type(data).__name__}')
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ValueError(f'unknown {what} parameter(s) {", ".join(map(repr, unknown))}; '
                         f'allowed: {", ".join(names)}')
    missing = [n for n in names if n not in data]
    if missing:
        raise ValueError(f'missing {what} parameter(s) {", ".join(map(repr, missing))}; add '
                         'them to the config')
    return dict(data)


def read_yaml(path) -> Mapping[str, Any]:
    """Load a YAML file whose top level is a mapping, with errors that name the file."""
    path = Path(path)
    try:
        with path.open('r', encoding='utf-8') as stream:
            doc = yaml.safe_load(stream)
    except OSError as exc:
        raise ValueError(f'cannot read config {path}: {exc.strerror or exc}') from exc
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        problem = getattr(exc, 'problem', None) or type(exc).__name__
        raise ValueError(f'config {path} is not valid YAML: {problem}{where}') from exc
    if not isinstance(doc, Mapping):
        raise ValueError(f'config {path} must hold a mapping at the top level')
    return doc


def read_yaml_section(path, section: str) -> Mapping[str, Any]:
    """Load one top-level mapping of a YAML file."""
    doc = read_yaml(path)
    if section not in doc:
        raise ValueError(f'config {path} has no top-level {section!r} section')
    return doc[section]


# --------------------------------------------------------------------------- vector helpers

def _dot(a, b):
    """Sum over the last axis, written out so the summation order never changes."""
    out = a[..., 0] * b[..., 0]
    for k in range(1, a.shape[-1]):
        out = out + a[..., k] * b[..., k]
    return out


def _norm(a):
    return np.sqrt(_dot(a, a))


def clip_norm(vec, limit):
    """Scale vectors (..., dim) whose norm exceeds ``limit`` back onto it."""
    norm = _norm(vec)
    scale = np.where(norm > limit, limit / np.maximum(norm, _TINY), 1.0)
    return vec * scale[..., None]


def _left_perpendicular(heading):
    """Return a unit vector perpendicular to ``heading`` (..., dim), to its horizontal left."""
    perp = np.zeros_like(heading)
    perp[..., 0] = -heading[..., 1]
    perp[..., 1] = heading[..., 0]
    if heading.shape[-1] == 3:
        n = _norm(perp)
        flat = n < 1e-6  # heading vertical: any horizontal direction works
        perp = np.where(flat[..., None], np.array([1.0, 0.0, 0.0]),
                        perp / np.maximum(n, _TINY)[..., None])
    return perp


# --------------------------------------------------------------------------- behaviours

def _avoidance_steer(lateral_vec, lateral, s, speed, heading, margin):
    """
    Sideways acceleration that makes the straight path clear a circle of radius ``margin``.

    The obstacle centre lies ``s`` ahead along the heading and ``lateral_vec`` to the side.
    Reaching the point of closest approach takes s / |v|; moving the path sideways by
    ``margin - lateral`` in that time takes 2 (margin - lateral) |v|^2 / s^2, applied away from
    the centre. The caller floors ``s`` so the value stays finite; the clip on the total
    acceleration bounds it anyway.
    """
    on_axis = lateral < 1e-9 * np.maximum(margin, _TINY)
    away = np.where(on_axis[..., None], _left_perpendicular(heading),
                    -lateral_vec / np.maximum(lateral, _TINY)[..., None])
    magnitude = 2.0 * (margin - lateral) * speed ** 2 / s ** 2
    return away * magnitude[..., None]


def _focal_acceleration(p_i, v_i, p_j, v_j, nbr_mask, goal, obstacles, params: BoidsParams):
    """
    Boids acceleration of F focal agents given K candidate neighbours each.

    Args:
        p_i, v_i: (..., F, dim) focal positions [m] and velocities [m/s].
        p_j, v_j: (..., F or 1, K, dim) candidates.
        nbr_mask: (..., F, K) bool, True where candidate k is a present agent other than i.
        goal: (..., dim).
        obstacles: ``(centres, radii, mask)``: (..., M, dim) [m], (..., M) [m] and (..., M)
            bool (True for present obstacles; None: all present).
        params: model parameters.

    Returns:
        (..., F, dim) acceleration [m/s^2] before masking of absent focal agents.

    """
    obstacles, radii, obstacle_mask = obstacles
    dim = p_i.shape[-1]
    r_nbr2 = params.neighbor_radius ** 2
    size = max(params.size, _TINY)
    size2 = params.size ** 2
    shape = np.broadcast_shapes(p_i.shape, v_i.shape, p_j.shape[:-2] + (dim,),
                                nbr_mask.shape[:-1] + (dim,), goal.shape[:-1] + (1, dim),
                                obstacles.shape[:-2] + (1, dim))
    zeros = np.zeros(shape)
    separation = zeros
    pos_sum = zeros
    vel_sum = zeros
    count = np.zeros(shape[:-1])
    for k in range(p_j.shape[-2]):
        pj = p_j[..., k, :]
        rel = p_i - pj  # (..., F, dim) from neighbour to focal agent
        d2 = _dot(rel, rel)
        near = nbr_mask[..., k] & (d2 < r_nbr2)
        close = near & (d2 < size2)
        taper = 1.0 - params.separation_taper * np.sqrt(d2) / size
        separation = separation + np.where(close[..., None],
                                           rel * (taper / np.maximum(d2, _TINY))[..., None], 0.0)
        pos_sum = pos_sum + np.where(near[..., None], pj, 0.0)
        vel_sum = vel_sum + np.where(near[..., None], v_j[..., k, :], 0.0)
        count = count + near
    has_nbr = (count > 0)[..., None]
    inv_count = 1.0 / np.maximum(count, 1.0)[..., None]
    cohesion = np.where(has_nbr, pos_sum * inv_count - p_i, 0.0)
    alignment = np.where(has_nbr, vel_sum * inv_count - v_i, 0.0)

    to_goal = goal[..., None, :] - p_i
    goal_dist = _norm(to_goal)
    target = to_goal * (params.max_speed
                        / np.maximum(goal_dist, params.goal_slowdown_radius))[..., None]
    goal_seek = target - v_i

    speed = _norm(v_i)
    heading = v_i / np.maximum(speed, _TINY)[..., None]
    moving = speed > 1e-9
    reach = speed * params.obstacle_horizon
    s_floor = max(params.size, 1e-6)
    best_entry = np.full(shape[:-1], np.inf)
    avoid = zeros
    for m in range(obstacles.shape[-2]):
        rel = obstacles[..., None, m, :] - p_i  # (..., F, dim) from boid to obstacle centre
        radius = radii[..., None, m]
        present = True if obstacle_mask is None else obstacle_mask[..., None, m]
        dist = _norm(rel)
        gap = dist - radius
        near = present & (gap < params.size)
        # Separation from the nearest point of the surface with the untapered 1/gap law: only
        # boids need the taper to settle next to each other, an obstacle needs the full push.
        push = -rel / (np.maximum(dist, _TINY) * np.maximum(gap, _TINY))[..., None]
        separation = separation + np.where(near[..., None], push, 0.0)
        # Look-ahead: does the straight path enter the comfort margin soon?
        margin = radius + params.size
        s = _dot(rel, heading)
        lateral_vec = rel - s[..., None] * heading
        lateral = _norm(lateral_vec)
        entry = s - np.sqrt(np.maximum(margin ** 2 - lateral ** 2, 0.0))
        ahead = present & moving & (s > 0.0) & (lateral < margin) & (entry < reach)
        nearest = ahead & (entry < best_entry)
        steer = _avoidance_steer(lateral_vec, lateral, np.maximum(s, s_floor), speed, heading,
                                 margin)
        avoid = np.where(nearest[..., None], steer, avoid)
        best_entry = np.where(nearest, entry, best_entry)

    accel = (params.separation_weight * separation
             + params.alignment_weight * alignment
             + params.cohesion_weight * cohesion
             + params.goal_weight * goal_seek
             + params.obstacle_weight * avoid)
    return clip_norm(accel, params.max_acceleration)


def _as_float(*arrays):
    return [np.asarray(a, dtype=np.float64) for a in arrays]


def acceleration(pos, vel, mask, goal, obstacles, obstacle_radii, params: BoidsParams,
                 obstacle_mask=None):
    """
    Boids acceleration of every agent of every swarm.

    Args:
        pos, vel: (..., N, dim) positions [m] and velocities [m/s].
        mask: (..., N) bool, True for present agents (padded agents are ignored and get 0).
        goal: (..., dim) goal position [m].
        obstacles: (..., M, dim) obstacle centres [m]; M may be 0.
        obstacle_radii: (..., M) obstacle radii [m].
        params: model parameters.
        obstacle_mask: optional (..., M) bool, True for present obstacles.

    Returns:
        (..., N, dim) acceleration [m/s^2], norm <= params.max_acceleration.

    """
    pos, vel, goal, obstacles, obstacle_radii = _as_float(pos, vel, goal, obstacles,
                                                          obstacle_radii)
    mask = np.asarray(mask, dtype=bool)
    if obstacle_mask is not None:
        obstacle_mask = np.asarray(obstacle_mask, dtype=bool)
    n = pos.shape[-2]
    not_self = ~np.eye(n, dtype=bool)
    nbr_mask = mask[..., None, :] & not_self  # (..., N, N): j present and j != i
    accel = _focal_acceleration(pos, vel, pos[..., None, :, :], vel[..., None, :, :], nbr_mask,
                                goal, (obstacles, obstacle_radii, obstacle_mask), params)
    return np.where(mask[..., None], accel, 0.0)


def step(pos, vel, mask, goal, obstacles, obstacle_radii, params: BoidsParams,
         obstacle_mask=None):
    """
    Advance every swarm by one ``params.dt`` with semi-implicit Euler.

    Shapes as in ``acceleration``. Returns ``(pos, vel)`` of the next step, (..., N, dim) each,
    with ``|vel| <= max_speed``; padded agents stay at zero.
    """
    pos, vel = _as_float(pos, vel)
    mask = np.asarray(mask, dtype=bool)
    accel = acceleration(pos, vel, mask, goal, obstacles, obstacle_radii, params, obstacle_mask)
    new_vel = clip_norm(vel + accel * params.dt, params.max_speed)
    new_pos = pos + new_vel * params.dt
    keep = mask[..., None]
    return np.where(keep, new_pos, 0.0), np.where(keep, new_vel, 0.0)


def rollout(pos, vel, mask, goal, obstacles, obstacle_radii, params: BoidsParams, steps: int):
    """
    Simulate ``steps`` states, the first being the given one (every obstacle present).

    Returns ``(pos, vel)`` of shape (..., steps, N, dim) [m], [m/s].
    """
    pos, vel = _as_float(pos, vel)
    out_pos = np.empty(pos.shape[:-2] + (steps,) + pos.shape[-2:])
    out_vel = np.empty_like(out_pos)
    for t in range(steps):
        if t:
            pos, vel = step(pos, vel, mask, goal, obstacles, obstacle_radii, params)
        out_pos[..., t, :, :] = np.where(np.asarray(mask, bool)[..., None], pos, 0.0)
        out_vel[..., t, :, :] = np.where(np.asarray(mask, bool)[..., None], vel, 0.0)
    return out_pos, out_vel


class BoidsPolicy:
    """
    Per-agent Boids controller: the velocity setpoint a boid would have one step later.

    This is the policy the Boids baseline controller node calls; the GNN policy offers the same
    ``command`` signature, so the controller nodes are interchangeable.
    """

    #: The Boids rules use no uncertainty (``swarm_sim.core.policy.Policy``).
    uses_uncertainty = False

    def __init__(self, params: BoidsParams):
        self.params = params

    def command(self, own, others, others_mask, goal, obstacles, obstacle_radii,
                obstacle_mask: Optional[np.ndarray] = None, others_std=None):
        """
        Velocity setpoint for B agents, each seeing up to K other agents.

        Args:
            own: (B, 2*dim) own state [x, y, (z,) vx, vy, (vz)] [m], [m/s].
            others: (B, K, 2*dim) observed states of the other agents.
            others_mask: (B, K) bool, True where ``others`` holds a real agent.
            goal: (B, dim) goal position [m].
            obstacles: (B, M, dim) obstacle centres [m].
            obstacle_radii: (B, M) obstacle radii [m].
            obstacle_mask: optional (B, M) bool, True for present obstacles.
            others_std: the estimates' uncertainty the GNN policy may take; the Boids rules
                have no use for it (ignored).

        Returns:
            (B, dim) velocity setpoint v_own + a dt clipped to max_speed [m/s]. Identical to
            the velocity ``step`` gives the agent when ``others`` are the rest of its swarm in
            swarm order.

        """
        own, others, goal, obstacles, obstacle_radii = _as_float(own, others, goal, obstacles,
                                                                 obstacle_radii)
        dim = own.shape[-1] // 2
        if own.shape[-1] != 2 * dim or others.shape[-1] != 2 * dim:
            raise ValueError(f'own and others must have 2*dim state columns, got '
                             f'{own.shape[-1]} and {others.shape[-1]}')
        p_i = own[..., None, :dim]
        v_i = own[..., None, dim:]
        p_j = others[..., None, :, :dim]
        v_j = others[..., None, :, dim:]
        nbr_mask = np.asarray(others_mask, dtype=bool)[..., None, :]
        if obstacle_mask is not None:
            obstacle_mask = np.asarray(obstacle_mask, dtype=bool)
        accel = _focal_acceleration(p_i, v_i, p_j, v_j, nbr_mask, goal,
                                    (obstacles, obstacle_radii, obstacle_mask), self.params)
        return clip_norm(v_i + accel * self.params.dt, self.params.max_speed)[..., 0, :]
