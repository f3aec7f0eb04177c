"""Safety shield: a last check of a controller's velocity command against what it perceives.

Beyond the thesis. Under heavy perception noise a learned (or Boids) policy reacts to where it
*believes* its neighbours are; with sigma 0.8 the filtered estimate is still about 0.35 m off
(``swarm_sim.core.perception``), as far as the drones are apart in a settled swarm. The shield
keeps a margin that grows with that uncertainty. For every other drone j at estimated distance d in
direction n (unit vector from the drone to j), and every obstacle of radius R at centre distance
d, the commanded horizontal velocity v must satisfy

    v . n <= max(0, gain * (d - (distance + sigmas * std_j))) + away_j   (other drone)
    v . n <= gain * (d - R - (obstacle_distance + sigmas * std_k))       (obstacle)

so a drone may not close in on a neighbour inside the margin (it is never pushed away from one:
the policy's own separation does that, and pushing on phantom neighbours spreads the swarm),
and it backs off an obstacle it is too close to. ``away_j = max(0, u_j . n - sigmas *
vstd_j)`` is the speed at which j is perceived to move away (u_j its perceived velocity,
vstd_j that velocity's uncertainty; ``credit_scale`` scales that cut, 1 as shipped): the bound
is on the *closing* speed, so a drone may follow a neighbour that flies ahead of it. Without
that credit (the shield before 2026-12-18) every drone behind another in a flock at 0.4 m had
to slow to 0.3 m/s: on the deployment scenario the shielded swarm reached the goal 2 s later
(last drone at 10.2 s instead of 8.2 s).

Unfiltered, the shield knows of no uncertainty (both stds are 0): the perceived velocities are
taken as they come, noise included.

The command is projected onto these half planes one after the other, at most ``SWEEPS`` times
(alternating projections; the last sweep's residual is small for the few constraints that are
active at once). A command that lost speed that way is then scaled back to the policy's speed
and projected again: the drone slides along the margin instead of stalling in front of it
(measured at sigma 0.8, 80 trials: the swarm's final centroid 0.54 m from the goal instead of
0.82 m; 5 trials with a contact instead of 4).

The gain is 1.5 s^-1 (2 s^-1 before 2026-12-18). Each of two drones closing in on each other
takes that allowance, the controller commands at 5 Hz and the PID needs a tick to follow: at 2
s^-1 a pair could close 0.2 m in a tick and touch (0.13 m) from outside the margin. Measured
with gnn_general_fast on 800 tune episodes (seeds 2,000,000-2,000,799): 0 episodes with a
contact instead of 21 (7 and 14 in the two blocks of 400), the last drone at the goal as early
(median 4.38 s either way); on the first 400, a 0.3 m margin instead helped less (1 episode)
and cutting the follow credit hurt (11 and 12 at half and no credit).

Near the goal the margins hand over (``handover_radius``, ``handover_sigmas``): within that
distance of the drone's perceived goal the drone margins add ``handover_sigmas`` standard
deviations instead of ``sigmas``, back to ``sigmas`` linearly by twice the distance. Far out,
where the swarm flies fast and the filter's estimates are young, the full margin holds; at the
goal, where a swarm packs slowly, a margin of 0.25 m + 2 x 0.35 m at sigma 0.8 is wider than
five drones can keep inside the 0.75 m goal tolerance, so the swarm would stay safe by never
arriving (issue 18). Without noise the stds are 0 and the hand-over changes nothing.

With ``epsilon`` > 0 (opt-in, issue 29) the drone margins are a chance constraint instead of a
count of standard deviations, and the hand-over is not used. The drone
knows its own position; neighbour j's is Gaussian about its estimate, with the filter's std
s_j grown over one controller period (``horizon_s``, the time the command holds):
s^2 = s_pos^2 + (horizon_s * s_vel)^2 (the position-velocity cross term is left out). Two
drones touch when their centres come within ``contact_distance``. The margin is the smallest
distance d at which the probability that j's true centre lies within ``contact_distance`` of
the drone is at most ``epsilon``,

    P(|X| < contact_distance) <= epsilon,   X ~ N(d e, s^2 I_2)

(a Rice distribution: :func:`contact_probability`), and never less than ``distance``. So at
epsilon 0.005 a neighbour that hovers, known to 0.17 m, is kept 0.50 m off, one in flight,
known to 0.33 m, 0.76 m (the sigma rule: 0.59 and 0.91 m, 0.42 and 0.58 m within the
hand-over). The margin is made to grow with s (its running maximum over s): the chance
constraint alone would let a drone close in on a neighbour it knows almost nothing of (beyond
about s = 0.7 m at epsilon 0.005), since a point that could be anywhere is unlikely to be at
any one place. The follow credit is the mean perceived speed away (the velocity's doubt is in
s). epsilon bounds the contact probability of one pair at one tick, given the estimates; the
estimates' errors last for seconds, so it is not the chance of a contact in an episode: that is
measured (``benchmarks/bench_noise_variants.py``, docs/noise.md). Measured there, it does not
beat the sigma rule: at sigma 0.8 it lets more drones arrive for more contacts, at every
epsilon tried (the trade-off curve in docs/noise.md), so the sigma rule stays the default.

A controller-side check, like a drone's runtime assurance: it needs nothing but the drone's own
state and its (filtered) observations, so it runs on every drone with any policy.
"""

from dataclasses import dataclass
from functools import lru_cache

import numpy as np


SWEEPS = 10   # projection sweeps over the constraints
STD_GRID = np.linspace(0.0, 3.0, 601)   # [m] the stds at which the chance margins are tabled


@dataclass(frozen=True)
class SafetyParams:
    """Parameters of the shield; ``distance = 0`` turns it off."""

    distance: float = 0.25           # [m] margin kept from other drones' estimated centres
    sigmas: float = 2.0              # [-] position standard deviations added to the margins
    gain: float = 1.5                # [1/s] closing speed allowed per metre outside a margin
    obstacle_distance: float = 0.3   # [m] margin kept from obstacle surfaces
    handover_radius: float = 0.75    # [m] near the goal the margins hand over (0: never)
    handover_sigmas: float = 1.0     # [-] the sigmas within handover_radius of the goal
    epsilon: float = 0.0             # [-] chance constraint per pair and tick (0: sigma rule)
    contact_distance: float = 0.12   # [m] centre distance at which two drones touch
    horizon_s: float = 0.2           # [s] the estimate's doubt is grown over this time
    credit_scale: float = 1.0        # [-] the follow credit is cut by this x sigmas velocity stds

    def __post_init__(self):
        for name in ('distance', 'sigmas', 'obstacle_distance', 'handover_radius',
                     'handover_sigmas', 'contact_distance', 'horizon_s', 'credit_scale'):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f'safety {name} must be a finite number >= 0, got {value}')
        if not np.isfinite(self.gain) or self.gain <= 0:
            raise ValueError(f'safety gain must be a finite number > 0, got {self.gain}')
        if not 0.0 <= self.epsilon < 1.0:
            raise ValueError(f'safety epsilon must be a probability in [0, 1), got '
                             f'{self.epsilon}')
        if self.epsilon > 0 and self.contact_distance <= 0:
            raise ValueError('safety contact_distance must be > 0 with a chance constraint '
                             f'(epsilon {self.epsilon}), got {self.contact_distance}')

    @property
    def enabled(self):
        """Whether the shield changes anything (``distance`` > 0)."""
        return self.distance > 0.0

    def sigmas_at(self, goal_distance):
        """Return the sigmas of a drone at ``goal_distance`` [m] from its (estimated) goal.

        ``handover_sigmas`` within ``handover_radius``, back to ``sigmas`` linearly by twice
        that distance; ``sigmas`` everywhere when ``handover_radius`` is 0 or the goal unknown.
        """
        if self.handover_radius <= 0.0 or goal_distance is None:
            return self.sigmas
        w = min(max(goal_distance / self.handover_radius - 1.0, 0.0), 1.0)
        return self.handover_sigmas + w * (self.sigmas - self.handover_sigmas)

    def drone_margins(self, position_std, velocity_std=None, goal_distance=None):
        """Return the margins [m] kept from other drones' estimated centres (K,).

        ``position_std`` and ``velocity_std`` (K,) the estimates' doubt [m, m/s] (None: none of
        the velocity); ``goal_distance`` the drone's distance to its estimated goal [m], for
        the sigma rule's hand-over (None: no hand-over).
        """
        position_std = np.asarray(position_std, dtype=float)
        if self.epsilon == 0.0:
            return self.distance + self.sigmas_at(goal_distance) * position_std
        velocity_std = (np.zeros_like(position_std) if velocity_std is None
                        else np.asarray(velocity_std, dtype=float))
        std = np.hypot(position_std, self.horizon_s * velocity_std)
        chance = np.interp(std, STD_GRID, chance_margins(self.epsilon, self.contact_distance))
        return np.maximum(self.distance, chance)


    def obstacle_margins(self, radii, std):
        """Return the margins [m] kept from obstacle centres (M,), one per obstacle.

        ``radius + obstacle_distance + sigmas * std``; ``radii`` and ``std`` (M,) [m].
        """
        return (np.asarray(radii, dtype=float) + self.obstacle_distance
                + self.sigmas * np.asarray(std, dtype=float))


def contact_probability(distance, std, contact_distance):
    """Return P(|X| < contact_distance) for X ~ N(distance * e, std^2 I_2) (broadcast).

    The chance that a neighbour estimated at ``distance`` [m] with a position std ``std``
    [m] per axis truly lies within ``contact_distance`` [m]: the Rice distribution's CDF,
    integrated numerically (midpoint rule, 64 points; exact to 1e-4 at the margins used).
    """
    d = np.asarray(distance, dtype=float)[..., None]
    s = np.maximum(np.asarray(std, dtype=float), 1e-9)[..., None]
    step = contact_distance / 64
    rho = (np.arange(64) + 0.5) * step
    x = rho * d / s ** 2
    # I0(x) exp(-x), scaled so that it does not overflow: exact below 50, asymptotic above.
    small = np.minimum(x, 50.0)
    scaled = np.where(x < 50.0, np.i0(small) * np.exp(-small),
                      (1 + 1 / (8 * np.maximum(x, 1.0))) / np.sqrt(2 * np.pi * np.maximum(x, 1.0)))
    density = rho / s ** 2 * np.exp(-(rho - d) ** 2 / (2 * s ** 2)) * scaled
    return density.sum(axis=-1) * step


@lru_cache(maxsize=16)
def chance_margins(epsilon, contact_distance):
    """Return the chance-constraint margins [m] at the stds of ``STD_GRID``, read-only.

    Per std, the smallest distance at which :func:`contact_probability` is at most
    ``epsilon`` (bisection, to 1e-9 m), ``contact_distance`` at std 0; then the running
    maximum over the std, so a doubtful estimate is never kept closer than a surer one.
    """
    std = STD_GRID[1:]
    low, high = np.zeros_like(std), contact_distance + 10.0 * std
    for _ in range(36):
        mid = 0.5 * (low + high)
        unsafe = contact_probability(mid, std, contact_distance) > epsilon
        low, high = np.where(unsafe, mid, low), np.where(unsafe, high, mid)
    margins = np.maximum.accumulate(np.r_[contact_distance, high])
    margins.flags.writeable = False
    return margins


def shield(velocity, drone_id, view, params):
    """Return the horizontal command (2,) [m/s] that keeps ``params``' margins.

    ``velocity`` (2,) the policy's command; ``view`` the drone's
    :class:`~swarm_sim.core.view.DroneView` (its own row, ``drone_id``, is skipped): the
    perceived positions and velocities (None: every neighbour treated as standing still), the
    obstacles, the goal (for the hand-over near it; None: no hand-over) and the stds of the
    filter's estimates (:meth:`~swarm_sim.core.perception.ObservationFilter.position_std`,
    :meth:`~swarm_sim.core.perception.ObservationFilter.velocity_std`).
    """
    v = np.array(velocity, dtype=float)[:2]
    if not params.enabled:
        return v
    here = np.asarray(view.own, dtype=float)[:2]
    position_std, velocity_std, obstacle_std = view.stds()
    others = np.asarray(view.ids) != drone_id
    offsets = [np.asarray(view.position, dtype=float)[others, :2] - here,
               np.asarray(view.obstacle_centres, dtype=float).reshape(-1, 3)[:, :2] - here]
    to_drones, to_obstacles = (np.linalg.norm(o, axis=1) for o in offsets)
    goal_distance = (None if view.goal is None else
                     float(np.linalg.norm(np.asarray(view.goal, dtype=float)[:2] - here)))
    others_vstd = velocity_std[others]
    margin_drones = params.drone_margins(position_std[others], others_vstd, goal_distance)
    margin_obstacles = params.obstacle_margins(view.obstacle_radii, obstacle_std)
    away = np.zeros(len(to_drones))
    if view.velocity is not None and len(away):
        toward = offsets[0] / np.maximum(to_drones, 1e-9)[:, None]
        moving = np.einsum('ij,ij->i', np.asarray(view.velocity, dtype=float)[others, :2],
                           toward)
        if params.epsilon == 0.0:   # the sigma rule's credit
            moving = moving - params.credit_scale * params.sigmas_at(goal_distance) * others_vstd
        away = np.maximum(0.0, moving)
    bound = np.concatenate([
        np.maximum(0.0, params.gain * (to_drones - margin_drones)) + away,
        params.gain * (to_obstacles - margin_obstacles)])
    offset, distance = np.concatenate(offsets), np.concatenate([to_drones, to_obstacles])
    keep = distance > 1e-9   # on top of each other: no direction to keep off
    normal, bound = offset[keep] / distance[keep, None], bound[keep]
    wanted = np.linalg.norm(v)
    v = _project(v, normal, bound)
    speed = np.linalg.norm(v)
    if 1e-9 < speed < wanted:   # slide along the margins at the speed the policy asked for
        v = _project(v * (wanted / speed), normal, bound)
    return v


def _project(v, normal, bound):
    """Alternating projections of ``v`` onto the half planes ``v . normal[k] <= bound[k]``.

    Each sweep visits the half planes in order and projects onto each one ``v`` violates. The
    rows up to the next violated one are checked at once (the same products, written out as
    ``v[0] n[0] + v[1] n[1]``, which is what ``v @ n`` computes for two components), so a
    sweep costs one NumPy pass per projection instead of a Python step per neighbour.
    """
    v = v.copy()
    nx, ny = normal[:, 0], normal[:, 1]
    for _ in range(SWEEPS):
        moved = False
        start = 0
        while start < len(bound):
            excess = v[0] * nx[start:] + v[1] * ny[start:] - bound[start:]
            hits = np.flatnonzero(excess > 1e-12)
            if not len(hits):
                break
            k = start + hits[0]
            v -= excess[hits[0]] * normal[k]
            moved = True
            start = k + 1
        if not moved:
            break
    return v


def shield_batch(velocity, drone_ids, views, params):
    """Return the commands (B, 2) of :func:`shield` for B drones at once, equal to the bit.

    ``velocity`` (B, 2) the policy's commands, ``drone_ids`` (B,) and ``views`` (B
    :class:`~swarm_sim.core.view.DroneView`) as for :func:`shield`, each view holding the
    drone's own row once and as many rows and obstacles as the others (the in-process
    runner's, where every drone sees the swarm); None when they do not (the caller shields one
    drone at a time). The arithmetic is :func:`shield`'s, element by element, in the same order;
    the scalars of each drone (its goal distance, its speeds) are computed as there, one drone
    at a time; ``tests`` check the equality on random views.
    """
    v = np.array(velocity, dtype=float)[:, :2]
    if not params.enabled or not len(views):
        return v
    ids = np.array([np.asarray(view.ids) for view in views])
    if ids.ndim != 2 or len({np.asarray(view.obstacle_radii).shape for view in views}) != 1:
        return None
    others = ids != np.asarray(drone_ids)[:, None]
    if not (others.sum(axis=1) == ids.shape[1] - 1).all():
        return None
    b, k = len(views), ids.shape[1] - 1
    here = np.array([np.asarray(view.own, dtype=float)[:2] for view in views])
    stds = [view.stds() for view in views]
    position_std = np.array([s[0] for s in stds])[others].reshape(b, k)
    velocity_std = np.array([s[1] for s in stds])[others].reshape(b, k)
    obstacle_std = np.array([s[2] for s in stds])
    position = np.array([np.asarray(view.position, dtype=float)[:, :2] for view in views])
    offset_drones = position[others].reshape(b, k, 2) - here[:, None]
    offset_obstacles = np.array([np.asarray(view.obstacle_centres, dtype=float).reshape(-1, 3)
                                 [:, :2] for view in views]) - here[:, None]
    to_drones = np.linalg.norm(offset_drones, axis=2)
    to_obstacles = np.linalg.norm(offset_obstacles, axis=2)
    goal_distance = [None if view.goal is None else
                     float(np.linalg.norm(np.asarray(view.goal, dtype=float)[:2] - here[i]))
                     for i, view in enumerate(views)]
    sigmas = np.array([params.sigmas_at(d) for d in goal_distance])[:, None]
    if params.epsilon == 0.0:
        margin_drones = params.distance + sigmas * position_std
    else:
        margin_drones = params.drone_margins(position_std, velocity_std)
    radii = np.array([np.asarray(view.obstacle_radii, dtype=float) for view in views])
    margin_obstacles = params.obstacle_margins(radii, obstacle_std)
    away = np.zeros((b, k))
    moving_rows = [view.velocity is not None for view in views]
    if k and any(moving_rows):
        rows = np.flatnonzero(moving_rows)
        toward = offset_drones[rows] / np.maximum(to_drones[rows], 1e-9)[..., None]
        perceived = np.array([np.asarray(views[i].velocity, dtype=float)[:, :2]
                              for i in rows])[others[rows]].reshape(len(rows), k, 2)
        moving = np.einsum('bij,bij->bi', perceived, toward)
        if params.epsilon == 0.0:
            moving = moving - params.credit_scale * sigmas[rows] * velocity_std[rows]
        away[rows] = np.maximum(0.0, moving)
    bound = np.concatenate([np.maximum(0.0, params.gain * (to_drones - margin_drones)) + away,
                            params.gain * (to_obstacles - margin_obstacles)], axis=1)
    offset = np.concatenate([offset_drones, offset_obstacles], axis=1)
    distance = np.concatenate([to_drones, to_obstacles], axis=1)
    keep = distance > 1e-9   # on top of each other: a row that never binds
    normal = np.where(keep[..., None], offset / np.where(keep, distance, 1.0)[..., None], 0.0)
    bound = np.where(keep, bound, np.inf)
    wanted = np.array([np.linalg.norm(row) for row in v])
    v = _project_batch(v, normal, bound)
    speed = np.array([np.linalg.norm(row) for row in v])
    slide = np.flatnonzero((speed > 1e-9) & (speed < wanted))
    if len(slide):
        v[slide] = _project_batch(v[slide] * (wanted[slide] / speed[slide])[:, None],
                                  normal[slide], bound[slide])
    return v


def _project_batch(v, normal, bound):
    """:func:`_project` of B commands (B, 2) onto their own half planes (B, K, 2), (B, K).

    Each drone's projections are :func:`_project`'s, in the same order: per sweep, the first
    half plane at or after the last one projected onto that the command violates, until none
    is; the drones that moved in a sweep sweep again.
    """
    v = v.copy()
    b, k = bound.shape
    nx, ny = normal[..., 0], normal[..., 1]
    columns = np.arange(k)
    active = np.arange(b)
    for _ in range(SWEEPS):
        moved = np.zeros(b, dtype=bool)
        start = np.zeros(b, dtype=int)
        scanning = active
        while len(scanning):
            excess = (v[scanning, 0, None] * nx[scanning] + v[scanning, 1, None] * ny[scanning]
                      - bound[scanning])
            hit = (excess > 1e-12) & (columns >= start[scanning, None])
            found = hit.any(axis=1)
            rows, first = scanning[found], hit[found].argmax(axis=1)
            v[rows] -= excess[found, first][:, None] * normal[rows, first]
            moved[rows] = True
            start[rows] = first + 1
            scanning = rows
        active = np.flatnonzero(moved)
        if not len(active):
            break
    return v
