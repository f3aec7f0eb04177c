"""One drone's control pipeline: filter, policy, shield, speed clip (no ROS).

Every place that flies a drone runs this one object: the controller node
(:mod:`swarm_sim.ros.nodes.controller_node`) on each controller tick, the in-process runner
(:func:`swarm_sim.core.episode.fly`) and the reinforcement-learning environment
(``swarm_gnn_controller.training.rl_env``). So the ROS graph, the in-process runs and training
see a drone's inputs and clip its outputs the same way, bit for bit.

Per tick, :meth:`DronePipeline.step` does, for the drone's noisy view of the others and of the
world:

1. :class:`~swarm_sim.core.perception.ObservationFilter` (``filter_sigma`` > 0) smooths the view
   and says how uncertain each estimate is;
2. the policy maps the drone's local inputs (:func:`policy_inputs`) to a velocity setpoint;
3. the safety shield (:func:`swarm_sim.core.safety.shield`) bounds the closing speed to every
   perceived neighbour and obstacle;
4. the horizontal speed is clipped to ``max_speed``.

:meth:`perceive` and :meth:`guard` are steps 1-2's inputs and steps 3-4 on their own, for a
caller that evaluates the policy for many drones in one batch (the RL environment).
:class:`SwarmPipeline` runs B drones' pipelines as one (the batched in-process runner): one
filter pass, one policy call and one shield pass for the swarm, each drone's view its own.
"""

import numpy as np

from swarm_sim.core.guards import clip_speed
from swarm_sim.core.perception import ObservationFilter, SwarmFilter
from swarm_sim.core.policy import uses_uncertainty
from swarm_sim.core.safety import SafetyParams, shield, shield_batch
from swarm_sim.core.view import DroneView


def policy_inputs(drone_id, view, uncertain=False):
    """Return the keyword arguments of ``policy.command`` for one drone (batch of one).

    ``view`` (:class:`~swarm_sim.core.view.DroneView`) is what drone ``drone_id`` knows; its
    own row, if there, is dropped from the others. ``uncertain``: also pass the view's
    uncertainty about each other drone as ``others_std`` (1, K, 2) (a policy that
    :func:`~swarm_sim.core.policy.uses_uncertainty`).
    """
    others = np.asarray(view.ids) != drone_id
    velocity = np.zeros_like(view.position) if view.velocity is None else view.velocity
    obs = np.concatenate([view.position[others, :2], velocity[others, :2]], axis=1)
    inputs = {
        'own': np.asarray(view.own, dtype=float)[None],
        'others': obs[None],
        'others_mask': np.ones((1, len(obs)), dtype=bool),
        'goal': np.asarray(view.goal, dtype=float)[None, :2],
        'obstacles': np.asarray(view.obstacle_centres, dtype=float).reshape(-1, 3)[None, :, :2],
        'obstacle_radii': np.asarray(view.obstacle_radii, dtype=float)[None],
    }
    if uncertain:
        position_std, velocity_std, _ = view.stds()
        inputs['others_std'] = np.stack([position_std[others], velocity_std[others]],
                                        axis=1)[None]
    return inputs


class DronePipeline:
    """The control pipeline of drone ``drone_id``.

    Args:
        drone_id: the drone's id (its row in the ``ids`` it is handed).
        policy: a :class:`~swarm_sim.core.policy.Policy` (handed the filter's uncertainty per
            neighbour if it ``uses_uncertainty``; with ``see_truth``, :meth:`step` hands it the
            inputs built from the true state, given ``truth``); None for a caller that only
            uses :meth:`perceive` and :meth:`guard`.
        filter_sigma: noise sigma the Kalman filter assumes [m, m/s]; 0: no filter.
        filter_motion: the filter's model of the other drones' motion, ``'cv'`` or ``'imm'``
            (:class:`~swarm_sim.core.perception.ObservationFilter`).
        safety: :class:`~swarm_sim.core.safety.SafetyParams`; None: no shield.
        max_speed: clip of the commanded horizontal speed [m/s]; 0: no clip.

    """

    def __init__(self, drone_id, policy=None, filter_sigma=0.0, safety=None, max_speed=1.5,
                 filter_motion='cv'):
        self.drone_id = int(drone_id)
        self.policy = policy
        self.filter = ObservationFilter(filter_sigma, motion=filter_motion)
        self.safety = SafetyParams(distance=0.0) if safety is None else safety
        self.max_speed = float(max_speed)
        self.uncertain = policy is not None and uses_uncertainty(policy)
        self._see_truth = getattr(policy, 'see_truth', None)
        self._view = None

    def reset(self):
        """Forget the previous episode (the filter's tracks)."""
        self.filter.reset()
        self._view = None

    def new_world(self):
        """Estimate the world afresh from the next observation (its goal or obstacles changed)."""
        self.filter.forget_world()

    def perceive(self, t_s, own, ids, observation, obstacle_radii):
        """Filter one observation; return the policy's keyword arguments (a batch of one).

        ``t_s`` the observation's sim time [s]; ``own`` (4,) the drone's own x, y, vx, vy
        (perfect); ``ids`` (N,) the ids of ``observation``'s rows
        (:class:`~swarm_sim.core.noise.Observation`: the relay's noisy swarm and world; the
        drone's own row, if there, is dropped); ``obstacle_radii`` (M,).
        """
        o = observation
        seen = self.filter(t_s, ids, o.position, o.velocity, o.goal, o.obstacle_centres)
        (position_std, obstacle_std), velocity_std = (self.filter.position_std(),
                                                      self.filter.velocity_std())
        self._view = DroneView(
            np.asarray(own, dtype=float), np.asarray(ids), seen[0], seen[3],
            np.asarray(obstacle_radii, dtype=float), velocity=seen[1], goal=seen[2],
            position_std=position_std, velocity_std=velocity_std, obstacle_std=obstacle_std)
        return policy_inputs(self.drone_id, self._view, self.uncertain)

    @property
    def view(self):
        """The :class:`~swarm_sim.core.view.DroneView` of the last :meth:`perceive` (or None)."""
        return self._view

    def guard(self, velocity):
        """Return the command (2,) [m/s]: ``velocity`` shielded against the last view, clipped."""
        view = self._view
        if view is None:
            raise RuntimeError('DronePipeline.guard before perceive: nothing was observed')
        velocity = shield(velocity, self.drone_id, view, self.safety)
        return clip_speed(velocity, self.max_speed)

    def truth_inputs(self, own, ids, truth, obstacle_radii):
        """Return the policy's keyword arguments built from the true state (no filter).

        ``truth`` is an :class:`~swarm_sim.core.noise.Observation` of the true swarm and world;
        every std of the view is zero.
        """
        view = DroneView.exact(own, ids, truth.position, truth.obstacle_centres, obstacle_radii,
                               velocity=truth.velocity, goal=truth.goal)
        return policy_inputs(self.drone_id, view, self.uncertain)

    def step(self, t_s, own, ids, observation, obstacle_radii, truth=None):
        """Return the drone's command (2,) [m/s] for one observation (see :meth:`perceive`).

        ``truth``: the true state as an :class:`~swarm_sim.core.noise.Observation`, handed to
        a policy's ``see_truth`` (privileged labels; the command does not depend on it).
        """
        inputs = self.perceive(t_s, own, ids, observation, obstacle_radii)
        if self._see_truth is not None and truth is not None:
            self._see_truth(**self.truth_inputs(own, ids, truth, obstacle_radii))
        return self.guard(self.policy.command(**inputs)[0])


def stack_inputs(rows):
    """Return one batch of policy inputs from several drones' (each a batch of one).

    Every row must have the same keys and shapes past the batch axis: drones that see the same
    number of others and obstacles (the in-process runner's, where every drone sees the swarm).
    """
    return {key: np.concatenate([row[key] for row in rows]) for key in rows[0]}


class SwarmPipeline:
    """The pipelines of B drones run as one, for the in-process runner (no ROS).

    ``pipelines`` (B :class:`DronePipeline`) share one policy and one filter setting; each drone
    observes the whole swarm at the same instant (the runner's relays), its own row once. Per
    tick, :meth:`step`

    1. filters the B observations as one (:class:`~swarm_sim.core.perception.SwarmFilter`:
       each drone's estimates and stds are its own filter's, to the bit);
    2. calls the policy once for the B views (one forward pass of a network instead of B);
    3. shields and clips the B commands in one pass (:func:`guard_batch`, equal to each
       pipeline's to the bit).

    A batched matrix product sums in another order than B single ones, so a command can differ
    from :meth:`DronePipeline.step`'s in the last bits (the tests bound it); each drone still
    sees only its own view. After a step, each pipeline's :attr:`DronePipeline.view` is its
    drone's.
    """

    def __init__(self, pipelines):
        first = pipelines[0]
        settings = {(id(p.policy), p.filter.sigma, p.filter.accel_sigma, p.filter.motion)
                    for p in pipelines}
        if len(settings) != 1:
            raise ValueError('SwarmPipeline: every pipeline needs the same policy and filter')
        self.pipelines = list(pipelines)
        self.policy = first.policy
        self.filter = SwarmFilter(first.filter.sigma, first.filter.accel_sigma,
                                  first.filter.motion)
        self.drone_ids = np.array([p.drone_id for p in pipelines])

    def reset(self):
        """Forget the previous episode (every filter's tracks)."""
        self.filter.reset()
        for pipeline in self.pipelines:
            pipeline.reset()

    def new_world(self):
        """Estimate the world afresh from the next observations (the goal or obstacles changed)."""
        self.filter.forget_world()

    def perceive(self, t_s, owns, ids, observations, obstacle_radii):
        """Filter the B observations; return the policy's keyword arguments for the B drones.

        Arguments as for :meth:`step`; each pipeline's view is set as its
        :meth:`DronePipeline.perceive` would set it.
        """
        ids, radii = np.asarray(ids), np.asarray(obstacle_radii, dtype=float)
        o = observations
        position, velocity, goal, obstacles = self.filter(
            t_s, ids, [x.position for x in o], [x.velocity for x in o], [x.goal for x in o],
            [np.asarray(x.obstacle_centres, dtype=float).reshape(-1, 3) for x in o])
        (position_std, obstacle_std), velocity_std = (self.filter.position_std(),
                                                      self.filter.velocity_std())
        owns = np.asarray(owns, dtype=float)
        for b, pipeline in enumerate(self.pipelines):
            pipeline._view = DroneView(
                owns[b], ids, position[b], obstacles[b], radii, velocity=velocity[b],
                goal=goal[b], position_std=position_std[b], velocity_std=velocity_std[b],
                obstacle_std=obstacle_std[b])
        others = ids[None] != self.drone_ids[:, None]   # (B, N): every row but the drone's
        b, n = others.shape
        uncertain = self.pipelines[0].uncertain
        if not (others.sum(axis=1) == n - 1).all():   # not each drone's own row once
            return stack_inputs([policy_inputs(p.drone_id, p.view, uncertain)
                                 for p in self.pipelines])
        inputs = {
            'own': owns,
            'others': np.concatenate([position[others].reshape(b, n - 1, 3)[..., :2],
                                      velocity[others].reshape(b, n - 1, 3)[..., :2]], axis=2),
            'others_mask': np.ones((b, n - 1), dtype=bool),
            'goal': goal[:, :2],
            'obstacles': obstacles[..., :2],
            'obstacle_radii': np.broadcast_to(radii, (b, len(radii))).copy(),
        }
        if uncertain:
            inputs['others_std'] = np.stack([position_std[others].reshape(b, n - 1),
                                             velocity_std[others].reshape(b, n - 1)], axis=2)
        return inputs

    def step(self, t_s, owns, ids, observations, obstacle_radii, truth=None):
        """Return the commands (B, 2) [m/s] of the B drones for one tick.

        ``owns`` (B, 4) each drone's own x, y, vx, vy (perfect), ``observations`` (B
        :class:`~swarm_sim.core.noise.Observation`) each drone's relay view of the swarm
        ``ids``, ``obstacle_radii`` (M,); ``truth`` as for :meth:`DronePipeline.step`.
        """
        inputs = self.perceive(t_s, owns, ids, observations, obstacle_radii)
        see_truth = self.pipelines[0]._see_truth
        if see_truth is not None and truth is not None:
            see_truth(**stack_inputs([p.truth_inputs(own, ids, truth, obstacle_radii)
                                      for p, own in zip(self.pipelines, owns, strict=True)]))
        return guard_batch(self.pipelines, self.policy.command(**inputs))


def guard_batch(pipelines, commands):
    """Return :meth:`DronePipeline.guard` of each pipeline's command (B, 2), equal to the bit.

    Pipelines with one shield and one clip, whose views have the same shape, are shielded in
    one vectorised pass (:func:`~swarm_sim.core.safety.shield_batch`); others one at a time.
    """
    first = pipelines[0]
    if all(p.safety == first.safety and p.max_speed == first.max_speed for p in pipelines):
        shielded = shield_batch(commands, [p.drone_id for p in pipelines],
                                [p.view for p in pipelines], first.safety)
        if shielded is not None:
            return np.array([clip_speed(v, first.max_speed) for v in shielded])
    return np.array([p.guard(c) for p, c in zip(pipelines, commands, strict=True)])
