"""Perception/communication channel between the truth and what one drone perceives (no ROS).

Thesis Chapter 4.3: a drone perceives itself perfectly and everything else through a noisy
channel. Per publication the channel applies, to every *other* drone and to the goal and
obstacles:

- additive Gaussian noise, ``x_obs = x + N(0, sigma^2)`` per component (``model='gaussian'``), or
  the thesis code's multiplicative uniform model, ``x_obs = x * (1 + U(-sigma, sigma))``
  (``model='uniform'``);
- dropout: with probability ``dropout`` a drone's observation is not refreshed and keeps its last
  observed value, as a real radio would leave it;
- delay: the view handed out is the one observed ``delay_steps`` publications earlier.

With every sigma, the dropout and the delay at zero the channel is an exact pass-through.
"""

from collections import deque
from dataclasses import dataclass, replace

import numpy as np


MODELS = ('gaussian', 'uniform')


@dataclass(frozen=True)
class NoiseParams:
    """Parameters of one drone's channel (all may change while flying)."""

    position_sigma: float = 0.0   # [m] other drones' positions
    velocity_sigma: float = 0.0   # [m/s] other drones' velocities
    goal_sigma: float = 0.0       # [m] goal position
    obstacle_sigma: float = 0.0   # [m] obstacle centres
    model: str = 'gaussian'       # 'gaussian' (additive) or 'uniform' (multiplicative)
    dropout: float = 0.0          # probability that a drone's observation is not refreshed
    delay_steps: int = 0          # publications between observation and delivery

    def __post_init__(self):
        for name in ('position_sigma', 'velocity_sigma', 'goal_sigma', 'obstacle_sigma'):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f'{name} must be a finite number >= 0, got {value}')
        if self.model not in MODELS:
            raise ValueError(f'model must be one of {", ".join(MODELS)}, got {self.model!r}')
        if not 0.0 <= self.dropout <= 1.0:
            raise ValueError(f'dropout must be a probability in [0, 1], got {self.dropout}')
        if int(self.delay_steps) != self.delay_steps or self.delay_steps < 0:
            raise ValueError(f'delay_steps must be an integer >= 0, got {self.delay_steps}')

    @classmethod
    def uniform_sigma(cls, sigma, **kwargs):
        """Return parameters with the same sigma on positions, velocities, goal and obstacles."""
        return cls(position_sigma=sigma, velocity_sigma=sigma, goal_sigma=sigma,
                   obstacle_sigma=sigma, **kwargs)


@dataclass(frozen=True)
class Observation:
    """What one drone perceives at one publication."""

    position: np.ndarray          # (N, 3) [m], own row exact
    velocity: np.ndarray          # (N, 3) [m/s], own row exact
    goal: np.ndarray              # (3,) [m]
    obstacle_centres: np.ndarray  # (M, 3) [m]


class NoiseChannel:
    """The channel of one receiving drone. Deterministic for a given (seed, drone id)."""

    def __init__(self, params, seed, receiver_id):
        self.params = params
        self.receiver_id = int(receiver_id)
        self._seed = int(seed)
        self.reset()

    def reset(self, seed=None):
        """Forget held and delayed observations; reseed when ``seed`` is given."""
        if seed is not None:
            self._seed = int(seed)
        self._rng = np.random.default_rng([self._seed, self.receiver_id, 0x5EED])
        self._held = None
        self._queue = deque()

    def update(self, **changes):
        """Change parameters (validated); a change of delay drops the queued observations."""
        params = replace(self.params, **changes)
        if params.delay_steps != self.params.delay_steps:
            self._queue.clear()
        self.params = params

    def _perturb(self, values, sigma):
        if sigma == 0.0:
            return values.copy()
        if self.params.model == 'gaussian':
            return values + self._rng.normal(0.0, sigma, size=values.shape)
        return values * (1.0 + self._rng.uniform(-sigma, sigma, size=values.shape))

    def observe(self, ids, position, velocity, goal, obstacle_centres):
        """Return the :class:`Observation` the receiver gets for this true state.

        ``ids`` (N,) drone ids, ``position``/``velocity`` (N, 3), ``goal`` (3,),
        ``obstacle_centres`` (M, 3). The receiver's own row is passed through exactly.
        """
        p = self.params
        own = np.asarray(ids) == self.receiver_id
        obs_pos = self._perturb(position, p.position_sigma)
        obs_vel = self._perturb(velocity, p.velocity_sigma)
        obs_pos[own], obs_vel[own] = position[own], velocity[own]
        if p.dropout > 0.0 and self._held is not None and len(self._held[0]) == len(ids):
            dropped = (self._rng.random(len(ids)) < p.dropout) & ~own
            obs_pos[dropped] = self._held[0][dropped]
            obs_vel[dropped] = self._held[1][dropped]
        self._held = (obs_pos, obs_vel)
        observation = Observation(
            position=obs_pos, velocity=obs_vel, goal=self._perturb(goal, p.goal_sigma),
            obstacle_centres=self._perturb(obstacle_centres, p.obstacle_sigma))
        if p.delay_steps == 0:
            return observation
        self._queue.append(observation)
        if len(self._queue) > p.delay_steps:
            return self._queue.popleft()
        return self._queue[0]
