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
vstd_j that velocity's uncertainty): the bound is on the *closing* speed, so a drone may follow
a neighbour that flies ahead of it. Without that credit (the shield before 2026-12-18) every
drone behind another in a flock at 0.4 m had to slow to 0.3 m/s: on the deployment scenario the
shielded swarm reached the goal 2 s later (last drone at 10.2 s instead of 8.2 s).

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

A controller-side check, like a drone's runtime assurance: it needs nothing but the drone's own
state and its (filtered) observations, so it runs on every drone with any policy.
"""

from dataclasses import dataclass

import numpy as np


SWEEPS = 10   # projection sweeps over the constraints


@dataclass(frozen=True)
class SafetyParams:
    """Parameters of the shield; ``distance = 0`` turns it off."""

    distance: float = 0.25           # [m] margin kept from other drones' estimated centres
    sigmas: float = 2.0              # [-] position standard deviations added to the margins
    gain: float = 1.5                # [1/s] closing speed allowed per metre outside a margin
    obstacle_distance: float = 0.3   # [m] margin kept from obstacle surfaces
    handover_radius: float = 0.75    # [m] near the goal the margins hand over (0: never)
    handover_sigmas: float = 1.0     # [-] the sigmas within handover_radius of the goal

    def __post_init__(self):
        for name in ('distance', 'sigmas', 'obstacle_distance', 'handover_radius',
                     'handover_sigmas'):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f'safety {name} must be a finite number >= 0, got {value}')
        if not np.isfinite(self.gain) or self.gain <= 0:
            raise ValueError(f'safety gain must be a finite number > 0, got {self.gain}')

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


def shield(velocity, drone_id, own, ids, position, obstacle_centres, obstacle_radii,
           position_std, params, others_velocity=None, velocity_std=None, goal=None):
    """Return the horizontal command (2,) [m/s] that keeps ``params``' margins.

    ``velocity`` (2,) the policy's command; ``own`` (4,) the drone's x, y, vx, vy (perfect);
    ``ids`` (N,) and ``position`` (N, 3) the perceived swarm (the drone's own row is skipped);
    ``obstacle_centres`` (M, 3), ``obstacle_radii`` (M,); ``position_std`` the
    ``(others (N,), obstacles (M,))`` uncertainty of those positions
    (:meth:`swarm_sim.core.perception.ObservationFilter.position_std`); ``others_velocity`` (N, 3)
    the perceived velocities (None: every neighbour treated as standing still) and
    ``velocity_std`` (N,) their uncertainty
    (:meth:`swarm_sim.core.perception.ObservationFilter.velocity_std`; None: zero); ``goal`` the
    (estimated) goal, for the hand-over near it (None: no hand-over).
    """
    v = np.array(velocity, dtype=float)[:2]
    if not params.enabled:
        return v
    here = np.asarray(own, dtype=float)[:2]
    others_std, obstacle_std = position_std
    others = np.asarray(ids) != drone_id
    offsets = [np.asarray(position, dtype=float)[others, :2] - here,
               np.asarray(obstacle_centres, dtype=float).reshape(-1, 3)[:, :2] - here]
    to_drones, to_obstacles = (np.linalg.norm(o, axis=1) for o in offsets)
    goal_distance = (None if goal is None else
                     float(np.linalg.norm(np.asarray(goal, dtype=float)[:2] - here)))
    sigmas = params.sigmas_at(goal_distance)
    margin_drones = params.distance + sigmas * np.asarray(others_std)[others]
    margin_obstacles = (np.asarray(obstacle_radii, dtype=float) + params.obstacle_distance
                        + params.sigmas * np.asarray(obstacle_std))
    away = np.zeros(len(to_drones))
    if others_velocity is not None and len(away):
        toward = offsets[0] / np.maximum(to_drones, 1e-9)[:, None]
        moving = np.einsum('ij,ij->i', np.asarray(others_velocity, dtype=float)[others, :2],
                           toward)
        if velocity_std is not None:
            moving = moving - sigmas * np.asarray(velocity_std, dtype=float)[others]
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
    """Alternating projections of ``v`` onto the half planes ``v . normal[k] <= bound[k]``."""
    v = v.copy()
    for _ in range(SWEEPS):
        moved = False
        for n, b in zip(normal, bound, strict=True):
            excess = v @ n - b
            if excess > 1e-12:
                v -= excess * n
                moved = True
        if not moved:
            break
    return v
