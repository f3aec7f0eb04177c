"""Vectorised reinforcement-learning environment over the in-process runner's cores (no ROS).

``E`` episodes of one scenario fly side by side, each in its own PyBullet world
(``swarm_sim.core.physics.SwarmPhysics``), with the loop of ``swarm_sim.core.episode.fly``
restated step by step: on a controller tick every drone's
:class:`~swarm_sim.core.noise.NoiseChannel` observes the truth (own state perfect, everything else
noisy) and the drone gets its local view (``swarm_sim.core.pipeline.DronePipeline``, the controller
node's pipeline without filter and shield); the action is its velocity setpoint [m/s], clipped by
that pipeline and by the PID's guard, as in flight; then ``pid_steps_per_ctrl`` PID steps
(``swarm_sim.core.pid.VelocityPid``, one row per drone) of ``physics_steps_per_pid`` physics steps
each. The reward of a tick is Eq. 4.2 per drone (``swarm_sim.core.reward.step_reward``) on the
state the tick ends in, which is the state the metrics score at the reward rate (5 Hz, one reward
per decision). An episode ends on its first physical contact (drone-drone, drone-obstacle, ground)
or after ``duration_s``; a finished episode stands still until the next ``reset``.

With the same policy, seed and noise, and no contact, the sum of the rewards plus the reward of
the initial state is ``fly``'s ``episode_reward`` times N (the tests check it).
"""

from dataclasses import dataclass
from typing import NamedTuple, Optional

import numpy as np

from swarm_sim.core.episode import LoopParams
from swarm_sim.core.noise import NoiseChannel, NoiseParams, Observation
from swarm_sim.core.physics import SwarmPhysics
from swarm_sim.core.pid import VelocityPid
from swarm_sim.core.pipeline import DronePipeline
from swarm_sim.core.reward import RewardParams, step_reward
from swarm_sim.core.world import world_arrays


class Views(NamedTuple):
    """Local views of ``B = E * N`` drones (row ``e * N + i``), the arguments of ``command``.

    Attributes:
        own: (B, 4) own x, y, vx, vy [m, m/s] (perfect).
        others: (B, N - 1, 4) the other drones as perceived.
        others_mask: (B, N - 1) bool.
        goal: (B, 2) perceived goal [m].
        obstacles: (B, M, 2) perceived obstacle centres [m].
        obstacle_radii: (B, M) [m].

    """

    own: np.ndarray
    others: np.ndarray
    others_mask: np.ndarray
    goal: np.ndarray
    obstacles: np.ndarray
    obstacle_radii: np.ndarray

    def kwargs(self) -> dict:
        """Return the views as keyword arguments of ``policy.command``."""
        return self._asdict()


@dataclass
class StepResult:
    """What one controller tick returns.

    Attributes:
        obs: noisy views for the next decision (meaningless rows for finished episodes).
        truth: the same views without noise (for a critic or an expert).
        reward: (E, N) Eq. 4.2 of the state the tick ended in (0 for episodes already over).
        done: (E,) the episode ended in this tick (contact or timeout).
        collided: (E,) the episode ended on a contact in this tick.
        active: (E,) the episode was running during this tick.

    """

    obs: Views
    truth: Views
    reward: np.ndarray
    done: np.ndarray
    collided: np.ndarray
    active: np.ndarray


class _Stacked:
    """Rows of E swarm states as one state of E * N drones (what ``VelocityPid`` reads)."""

    __slots__ = ('position', 'quaternion', 'velocity')

    def __init__(self, states):
        self.position = np.concatenate([s.position for s in states])
        self.quaternion = np.concatenate([s.quaternion for s in states])
        self.velocity = np.concatenate([s.velocity for s in states])


def clip_speeds(velocity: np.ndarray, max_speed: float) -> np.ndarray:
    """Row-wise ``swarm_sim.core.guards.clip_speed`` of velocities (B, 2) [m/s]."""
    velocity = np.array(velocity, dtype=float)
    bad = ~np.all(np.isfinite(velocity), axis=1)
    velocity[bad] = 0.0
    if max_speed > 0:
        speed = np.hypot(velocity[:, 0], velocity[:, 1])
        over = speed > max_speed
        velocity[over] *= (max_speed / speed[over])[:, None]
    return velocity


class SwarmEnv:
    """``n_envs`` episodes of ``scenario`` stepped together, one call per controller tick.

    ``noise`` is every drone's channel, ``reward`` the constants of Eq. 4.1, ``loop`` the
    speed clips of the controller and PID nodes; ``end_on_collision`` ends an episode on its
    first contact (else it flies to the timeout, as the experiments do).
    """

    def __init__(self, scenario, n_envs: int, noise: Optional[NoiseParams] = None,
                 reward: Optional[RewardParams] = None, loop: Optional[LoopParams] = None,
                 end_on_collision: bool = True):
        if n_envs < 1:
            raise ValueError(f'n_envs must be >= 1, got {n_envs}')
        self.scenario = sc = scenario
        self.n_envs = int(n_envs)
        self.n_drones = sc.n_drones
        self.noise = NoiseParams() if noise is None else noise
        self.reward_params = RewardParams() if reward is None else reward
        self.loop = LoopParams() if loop is None else loop
        self.end_on_collision = bool(end_on_collision)
        self.world = world_arrays(sc)
        self.ids = np.arange(self.n_drones)
        self.ctrl_every = sc.pid_steps_per_ctrl
        self.horizon = round(sc.duration_s * sc.pid_hz) // self.ctrl_every  # ticks per episode
        self._period_ns = 1_000_000_000 // sc.pid_hz
        self._physics = [SwarmPhysics.from_scenario(sc) for _ in range(self.n_envs)]
        self._channels = [[NoiseChannel(self.noise, sc.seed, i) for i in self.ids]
                          for _ in range(self.n_envs)]
        # Each drone's control pipeline, as the controller node runs it (no filter, no shield:
        # the policy learns on the relay's raw view); it builds the views and clips the actions.
        self._pipelines = [DronePipeline(i, max_speed=self.loop.ctrl_max_speed)
                           for _ in range(self.n_envs) for i in self.ids]
        self.tick = 0
        self.active = np.zeros(self.n_envs, bool)

    # -- episode ---------------------------------------------------------------------------

    def reset(self, seeds) -> tuple:
        """Start one episode per env with the relays seeded by ``seeds`` (E,); return views.

        Returns ``(obs, truth, initial_reward (E, N))``: the views of the first decision and
        Eq. 4.2 of the start state (the metrics score it too; no action changes it).
        """
        seeds = np.asarray(seeds, dtype=int).reshape(-1)
        if len(seeds) != self.n_envs:
            raise ValueError(f'reset: {len(seeds)} seeds for {self.n_envs} envs')
        for physics, channels, seed in zip(self._physics, self._channels, seeds, strict=True):
            physics.reset()
            for ch in channels:
                ch.reset(int(seed))
        for pipeline in self._pipelines:
            pipeline.reset()
        self._pid = VelocityPid(self.n_envs * self.n_drones, pid_hz=self.scenario.pid_hz)
        self.tick = 0
        self.active = np.ones(self.n_envs, bool)
        states = [ph.state() for ph in self._physics]
        obs, truth = self._views(states)
        return obs, truth, self._rewards(states)

    def time_fraction(self) -> float:
        """Return the elapsed fraction of the episode at the current tick, in [0, 1]."""
        return self.tick / self.horizon

    def step(self, action) -> StepResult:
        """Fly every running episode one controller tick with setpoints ``action`` (E, N, 2)."""
        sc, n, e_count = self.scenario, self.n_drones, self.n_envs
        action = np.asarray(action, dtype=float).reshape(e_count * n, 2)
        guarded = [pipeline.guard(a) for pipeline, a in zip(self._pipelines, action,
                                                              strict=True)]
        target = clip_speeds(np.array(guarded), self.loop.pid_max_speed)
        running = self.active.copy()
        contact = np.zeros(e_count, bool)
        altitude = sc.altitude
        for _ in range(self.ctrl_every):
            states = [ph.state() for ph in self._physics]
            rpm = self._pid.compute(_Stacked(states), target, altitude)
            for e in np.flatnonzero(running):
                events = self._physics[e].step(rpm[e * n:(e + 1) * n], sc.physics_steps_per_pid)
                contact[e] |= bool(events)
        self.tick += 1
        states = [ph.state() for ph in self._physics]
        reward = self._rewards(states) * running[:, None]
        timeout = self.tick >= self.horizon
        collided = running & contact
        done = running & (timeout | (collided if self.end_on_collision else False))
        self.active = running & ~done
        obs, truth = self._views(states, observe=self.active)
        return StepResult(obs=obs, truth=truth, reward=reward, done=done, collided=collided,
                          active=running)

    def close(self) -> None:
        """Release the PyBullet worlds."""
        for physics in self._physics:
            physics.close()
        self._physics = []

    def __enter__(self) -> 'SwarmEnv':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- helpers ---------------------------------------------------------------------------

    def _rewards(self, states) -> np.ndarray:
        w = self.world
        return np.stack([step_reward(self.reward_params, s.position, w.goal, w.obstacle_centres,
                                     w.obstacle_radii) for s in states])

    def _views(self, states, observe=None) -> tuple:
        """Return (noisy, true) views of every drone; channels observe only where ``observe``."""
        w, ids, n = self.world, self.ids, self.n_drones
        t_s = self.tick / self.scenario.ctrl_hz
        noisy, true = [], []
        for e, state in enumerate(states):
            pos, vel = state.position, state.velocity
            for i in ids:
                pipeline = self._pipelines[e * n + i]
                own = np.array([pos[i, 0], pos[i, 1], vel[i, 0], vel[i, 1]])
                truth = Observation(pos, vel, w.goal, w.obstacle_centres)
                true.append(pipeline.truth_inputs(own, ids, truth, w.obstacle_radii))
                if observe is None or observe[e]:
                    o = self._channels[e][i].observe(ids, pos, vel, w.goal, w.obstacle_centres)
                    noisy.append(pipeline.perceive(t_s, own, ids, o, w.obstacle_radii))
                else:
                    noisy.append(true[-1])
        return _stack(noisy), _stack(true)


def _stack(rows) -> Views:
    return Views(**{k: np.concatenate([r[k] for r in rows]) for k in Views._fields})
