"""Kalman filter over one drone's noisy view of the swarm and the world (no ROS).

The relay hands each controller tick a fresh, independently noisy observation (thesis Chapter
4.3: Gaussian sigma on the other drones' positions and velocities, on the goal and on the
obstacles). Filtered over time, white noise averages out: :class:`ObservationFilter` keeps, per
other drone and horizontal axis, a constant-velocity Kalman filter (state: position and
velocity, both measured; white-acceleration process noise ``accel_sigma``), and, for the goal
and each obstacle, a position filter with a small random walk (they do not move). The vertical
axis passes unfiltered: the controllers use x and y only.

Two motion models for the other drones (``motion``):

- ``'cv'``: one constant-velocity filter, white-acceleration noise ``accel_sigma``. Its
  uncertainty settles where the process noise and the measurements balance (about 0.35 m at
  sigma 0.8 and 5 Hz), whether the neighbour moves or hovers.
- ``'imm'``: an interacting multiple model filter (Blom and Bar-Shalom's IMM) of three models
  per neighbour (``MODEL_NAMES``): manoeuvring (that constant-velocity model), steady flight
  (constant velocity, little process noise, ``STEADY_SIGMA``) and hovering (velocity about
  zero, ``HOVER_SPEED_SIGMA``). Each tick mixes the models' estimates by the Markov switching
  probabilities (``SWITCH_RATE``), runs the three filters, and weighs them by how well each
  predicted the observation, both axes together (the mode is the drone's). A neighbour that
  hovers is known to what its observations average to (0.17 m after 5 s at sigma 0.8, against
  0.35 m), one that moves about as well as the constant-velocity filter knows it; the
  covariance reported is the mixture's, the spread of the models' means included.
  ``benchmarks/bench_tracker.py`` measures both on synthetic tracks.

The filter assumes the noise it is told (``sigma``: a sensor's calibrated noise); at
``sigma = 0`` it is an exact pass-through. Tracks are kept per drone id, so a drone that drops
out of the view and comes back starts a new track. After each call, :meth:`position_std` tells
how uncertain each estimate still is (what :mod:`swarm_sim.core.safety` keeps as extra margin).
"""

import numpy as np


ACCEL_SIGMA = 3.0    # [m/s^1.5] process noise of a neighbour's velocity (measured best at 0.8)
STATIC_SIGMA = 0.01  # [m/s^0.5] random walk allowed to the goal and the obstacles (static)
STEADY_SIGMA = 0.5        # [m/s^1.5] process noise of a neighbour in steady flight ('imm')
HOVER_SPEED_SIGMA = 0.05  # [m/s] speed of a hovering neighbour, about zero ('imm')
SWITCH_RATE = 0.02        # [1/s] rate of switching between moving and hovering ('imm')
MOTIONS = ('cv', 'imm')
MODEL_NAMES = ('manoeuvring', 'steady', 'hovering')   # the 'imm' filter's models, in order


class ObservationFilter:
    """Filters one drone's observations, tick after tick.

    Args:
        sigma: standard deviation of the observation noise on positions [m], velocities [m/s],
            goal and obstacle positions [m]; 0 disables the filter.
        accel_sigma: process noise of the other drones' motion [m/s^1.5] ('imm': of its
            manoeuvring model); None: the module's ``ACCEL_SIGMA`` when the filter is made.
        motion: ``'cv'`` (constant velocity) or ``'imm'`` (manoeuvring, steady flight or
            hovering: an interacting multiple model filter).

    """

    def __init__(self, sigma, accel_sigma=None, motion='cv'):
        if not np.isfinite(sigma) or sigma < 0:
            raise ValueError(f'filter sigma must be a finite number >= 0, got {sigma}')
        accel_sigma = ACCEL_SIGMA if accel_sigma is None else accel_sigma
        if not np.isfinite(accel_sigma) or accel_sigma <= 0:
            raise ValueError(f'filter accel_sigma must be a finite number > 0, got {accel_sigma}')
        if motion not in MOTIONS:
            raise ValueError(f"filter motion must be one of {', '.join(MOTIONS)}, got {motion!r}")
        self.sigma = float(sigma)
        self.accel_sigma = float(accel_sigma)
        self.motion = motion
        self.reset()

    def reset(self):
        """Forget every track (a new episode)."""
        self._t = None
        self._rows = (0, 0)           # (drones, obstacles) of the last call
        self._ids = None
        self._x = self._p = None      # others: (K, 2 axes, 2) [p, v], (K, 2, 2, 2)
        self._models = None           # 'imm': x (M models, K, 2, 2), p (M, K, 2, 2, 2), w (M, K)
        self._static = None           # goal + obstacles: ((S, 2) estimate, (S, 2) variance)

    def forget_world(self):
        """Forget the goal's and the obstacles' estimates; the other drones' tracks stay.

        For a world that changed: a new goal, an obstacle added or removed.
        """
        self._static = None

    def position_std(self):
        """Return the standard deviation [m] of the last estimates' horizontal positions.

        ``(others (N,), obstacles (M,))``, in the order of the last call's rows; per row the
        larger of the two axes' (they are filtered alike). All zero at ``sigma = 0`` (nothing
        is uncertain that the filter knows of) and before the first call.
        """
        if self.sigma == 0.0 or self._p is None:
            return np.zeros(self._rows[0]), np.zeros(self._rows[1])
        others = np.sqrt(self._p[:, :, 0, 0].max(axis=1))
        obstacles = np.sqrt(self._static[1][1:].max(axis=1))
        return others, obstacles

    def velocity_std(self):
        """Return the standard deviation [m/s] of the last estimates' horizontal velocities.

        ``(others (N,))``, per row the larger of the two axes'; all zero at ``sigma = 0`` and
        before the first call, as :meth:`position_std`.
        """
        if self.sigma == 0.0 or self._p is None:
            return np.zeros(self._rows[0])
        return np.sqrt(self._p[:, :, 1, 1].max(axis=1))

    def covariance(self):
        """Return the last estimates' covariances (N, 2 axes, 2, 2).

        Per axis over (position, velocity) [m^2, m^2/s, m^2/s^2]; the axes are filtered apart,
        so the (x, y, vx, vy) covariance is block diagonal. Zero at ``sigma = 0`` and before
        the first call.
        """
        if self.sigma == 0.0 or self._p is None:
            return np.zeros((self._rows[0], 2, 2, 2))
        return self._p.copy()

    def hover_probability(self):
        """Return, per row of the last call (N,), the probability that the drone hovers.

        The 'imm' filter's weight of its hovering model; zero for 'cv', at ``sigma = 0`` and
        before the first call.
        """
        if self.sigma == 0.0 or self._models is None:
            return np.zeros(self._rows[0])
        return self._models[2][MODEL_NAMES.index('hovering')].copy()

    def __call__(self, t, ids, position, velocity, goal, obstacle_centres):
        """Return the filtered (position, velocity, goal, obstacle_centres) at time ``t`` [s].

        ``ids`` (N,), ``position`` and ``velocity`` (N, 3) the observed swarm, ``goal`` (3,),
        ``obstacle_centres`` (M, 3); the inputs are not modified.
        """
        position = np.array(position, dtype=float)
        velocity = np.array(velocity, dtype=float)
        goal = np.array(goal, dtype=float)
        obstacles = np.array(obstacle_centres, dtype=float).reshape(-1, 3)
        self._rows = (len(position), len(obstacles))
        if self.sigma == 0.0:
            return position, velocity, goal, obstacles
        static = np.concatenate([goal[None, :2], obstacles[:, :2]])
        static = self._track_rows(t, ids, position, velocity, static)
        goal[:2], obstacles[:, :2] = static[0], static[1:]
        return position, velocity, goal, obstacles

    def _track_rows(self, t, ids, position, velocity, static):
        """Filter the others' rows and the static rows; return the static estimates (S, 2).

        ``position`` and ``velocity`` (K, 3) are filtered in place (their horizontal part),
        ``static`` (S, 2) is the goal and the obstacles. Every row is its own track (the
        others' keyed by ``ids``): :class:`SwarmFilter` hands the rows of many drones at once.
        """
        ids = np.asarray(ids)
        dt = 0.0 if self._t is None else float(t) - self._t
        if dt < 0:
            self.reset()   # time went back: a new episode
            dt = 0.0
        self._t = float(t)
        z = np.stack([position[:, :2], velocity[:, :2]], axis=-1)   # (K, 2, 2)
        if self.motion == 'imm':
            self._track_others_imm(ids, z, dt)
        else:
            self._track_others(ids, z, dt)
        position[:, :2], velocity[:, :2] = self._x[..., 0], self._x[..., 1]
        return self._track_static(static, dt)

    def _track_others(self, ids, z, dt):
        r = self.sigma ** 2
        fresh = np.broadcast_to(np.eye(2) * r, z.shape[:2] + (2, 2)).copy()
        new = np.ones(len(ids), dtype=bool)
        if self._ids is not None and np.array_equal(ids, self._ids):
            x, p = self._x, self._p
            new[:] = False
        else:   # the view changed: keep the tracks of the drones still in it
            x, p = z.copy(), fresh.copy()
            row = {} if self._ids is None else {int(i): k for k, i in enumerate(self._ids)}
            for k, i in enumerate(ids):
                if int(i) in row:
                    x[k], p[k], new[k] = self._x[row[int(i)]], self._p[row[int(i)]], False
        if dt > 0:
            f = np.array([[1.0, dt], [0.0, 1.0]])
            q = self.accel_sigma ** 2 * np.array([[dt ** 3 / 3, dt ** 2 / 2],
                                                  [dt ** 2 / 2, dt]])
            x, p, _ = _kalman_step(x, p, z, f, q, r)
        x[new], p[new] = z[new], fresh[new]      # a new track starts at its first observation
        self._ids, self._x, self._p = ids.copy(), x, p

    def _motion_models(self, dt):
        """Return (F, Q) of the 'imm' filter's models (MODEL_NAMES), (M, 2, 2) each."""
        cv = np.array([[1.0, dt], [0.0, 1.0]])
        white = np.array([[dt ** 3 / 3, dt ** 2 / 2], [dt ** 2 / 2, dt]])
        models = {'manoeuvring': (cv, self.accel_sigma ** 2 * white),
                  'steady': (cv, STEADY_SIGMA ** 2 * white),
                  'hovering': (np.array([[1.0, dt], [0.0, 0.0]]),
                               np.diag([0.0, HOVER_SPEED_SIGMA ** 2]))}
        f, q = zip(*(models[name] for name in MODEL_NAMES), strict=True)
        return np.array(f), np.array(q)

    def _track_others_imm(self, ids, z, dt):
        r = self.sigma ** 2
        k_rows = len(ids)
        models = len(MODEL_NAMES)
        fresh_p = np.broadcast_to(np.eye(2) * r, (models, k_rows, 2, 2, 2)).copy()
        fresh_w = np.full((models, k_rows), 1.0 / models)
        new = np.ones(k_rows, dtype=bool)
        if self._ids is not None and np.array_equal(ids, self._ids):
            x, p, w = self._models
            new[:] = False
        else:   # the view changed: keep the tracks of the drones still in it
            x, p, w = np.stack([z] * models), fresh_p.copy(), fresh_w.copy()
            row = {} if self._ids is None else {int(i): k for k, i in enumerate(self._ids)}
            for k, i in enumerate(ids):
                if int(i) in row:
                    old = row[int(i)]
                    x[:, k], p[:, k], w[:, k] = (m[:, old] for m in self._models)
                    new[k] = False
        if dt > 0:
            # Mixing: each model starts from the estimates weighed by the chance the drone was
            # in each model a tick ago and switched (or stayed). The mode is the drone's, one
            # for both axes.
            switch = (1.0 - np.exp(-SWITCH_RATE * dt)) / (models - 1)
            stay = np.full((models, models), switch)                       # [from, to]
            np.fill_diagonal(stay, 1.0 - switch * (models - 1))
            c = stay.T @ w                                                 # (M, K)
            mix = stay[:, :, None] * w[:, None] / np.maximum(c[None], 1e-300)  # [i, j, K]
            x0 = np.einsum('ijk,ikad->jkad', mix, x)
            spread = x[:, None] - x0[None]                                 # (i, j, K, A, 2)
            p0 = np.einsum('ijk,ijkade->jkade', mix,
                           p[:, None] + spread[..., :, None] * spread[..., None, :])
            f, q = self._motion_models(dt)
            log_likelihood = np.empty_like(c)
            for j in range(models):
                x[j], p[j], log_likelihood[j] = _kalman_step(x0[j], p0[j], z, f[j], q[j], r)
            log_w = np.log(np.maximum(c, 1e-300)) + log_likelihood
            w = np.exp(log_w - log_w.max(axis=0))
            w /= w.sum(axis=0)
        x[:, new], p[:, new], w[:, new] = z[new], fresh_p[:, new], fresh_w[:, new]
        self._models = (x, p, w)
        mean = np.einsum('jk,jkad->kad', w, x)
        spread = x - mean[None]
        self._x = mean
        self._p = np.einsum('jk,jkade->kade', w,
                            p + spread[..., :, None] * spread[..., None, :])
        self._ids = ids.copy()

    def _track_static(self, z, dt):
        r = self.sigma ** 2
        if self._static is None or self._static[0].shape != z.shape:
            self._static = (z.copy(), np.full(z.shape, r))
            return z.copy()
        x, p = self._static
        if dt == 0:
            return x.copy()   # the same instant again (a re-sent observation)
        p = p + STATIC_SIGMA ** 2 * dt
        gain = p / (p + r)
        x = x + gain * (z - x)
        self._static = (x, (1.0 - gain) * p)
        return x.copy()


class SwarmFilter:
    """The :class:`ObservationFilter` of each of B drones, run as one (no ROS).

    For the in-process runner, where every drone observes the whole swarm at the same instant:
    each drone's rows (the others, its goal and obstacles) are tracks of their own, so the B
    filters' rows are filtered together as one filter's, row by row the same arithmetic. The
    estimates and stds equal B :class:`ObservationFilter` s' to the bit (tested). Arguments as
    for :class:`ObservationFilter`.
    """

    def __init__(self, sigma, accel_sigma=None, motion='cv'):
        self._rows = ObservationFilter(sigma, accel_sigma, motion)
        self.sigma = self._rows.sigma
        self._shape = (0, 0, 0)   # (drones, others, obstacles) of the last call

    def reset(self):
        """Forget every track (a new episode)."""
        self._rows.reset()

    def forget_world(self):
        """Forget every drone's goal and obstacle estimates (the world changed)."""
        self._rows.forget_world()

    def __call__(self, t, ids, position, velocity, goal, obstacle_centres):
        """Return the filtered (position, velocity, goal, obstacle_centres) of B drones at ``t``.

        ``ids`` (N,) the rows every drone observes, ``position`` and ``velocity`` (B, N, 3),
        ``goal`` (B, 3), ``obstacle_centres`` (B, M, 3): drone b's observation in row b.
        """
        position = np.array(position, dtype=float)
        velocity = np.array(velocity, dtype=float)
        goal = np.array(goal, dtype=float)
        obstacles = np.array(obstacle_centres, dtype=float)
        b, n, _ = position.shape
        obstacles = obstacles.reshape(b, -1, 3)
        self._shape = (b, n, obstacles.shape[1])
        if self.sigma == 0.0:
            return position, velocity, goal, obstacles
        ids = np.asarray(ids)
        # One track per (drone, row): drone b's row of id i is track b * span + i.
        span = int(ids.max(initial=0)) + 1
        tracks = (np.arange(b)[:, None] * span + ids[None]).reshape(-1)
        rows_p, rows_v = position.reshape(b * n, 3), velocity.reshape(b * n, 3)
        static = np.concatenate([goal[:, None, :2], obstacles[..., :2]], axis=1)
        static = self._rows._track_rows(t, tracks, rows_p, rows_v, static.reshape(-1, 2))
        static = static.reshape(b, -1, 2)
        goal[:, :2], obstacles[..., :2] = static[:, 0], static[:, 1:]
        return rows_p.reshape(b, n, 3), rows_v.reshape(b, n, 3), goal, obstacles

    def position_std(self):
        """Return ``(others (B, N), obstacles (B, M))``: :meth:`ObservationFilter.position_std`."""
        b, n, m = self._shape
        f = self._rows
        if self.sigma == 0.0 or f._p is None:
            return np.zeros((b, n)), np.zeros((b, m))
        others = np.sqrt(f._p[:, :, 0, 0].max(axis=1)).reshape(b, n)
        obstacles = np.sqrt(f._static[1].reshape(b, m + 1, 2)[:, 1:].max(axis=2))
        return others, obstacles

    def velocity_std(self):
        """Return ``(others (B, N))``, as :meth:`ObservationFilter.velocity_std`."""
        b, n, _ = self._shape
        f = self._rows
        if self.sigma == 0.0 or f._p is None:
            return np.zeros((b, n))
        return np.sqrt(f._p[:, :, 1, 1].max(axis=1)).reshape(b, n)


def _kalman_step(x, p, z, f, q, r):
    """One predict and update of per-axis filters whose state is all measured (H = I).

    ``x`` (K, A, 2) and ``p`` (K, A, 2, 2) the estimates, ``z`` (K, A, 2) the observations,
    ``f`` and ``q`` (2, 2) the motion model, ``r`` the measurement variance. Returns the new
    ``(x, p)`` and each row's log-likelihood of its observation (K,), both axes together, up
    to a constant.
    """
    xp = x @ f.T
    pp = f @ p @ f.T + q
    s = pp + np.eye(2) * r
    s_inv = _inverse_2x2(s)
    innovation = z - xp
    gain = pp @ s_inv
    det = s[..., 0, 0] * s[..., 1, 1] - s[..., 0, 1] * s[..., 1, 0]
    nis = np.einsum('kai,kaij,kaj->ka', innovation, s_inv, innovation)
    return (xp + np.einsum('kaij,kaj->kai', gain, innovation), pp - gain @ pp,
            -0.5 * (nis + np.log(det)).sum(axis=1))


def _inverse_2x2(m):
    """Inverse of a stack of 2x2 matrices (..., 2, 2), written out."""
    a, b, c, d = m[..., 0, 0], m[..., 0, 1], m[..., 1, 0], m[..., 1, 1]
    det = a * d - b * c
    out = np.empty_like(m)
    out[..., 0, 0], out[..., 0, 1] = d / det, -b / det
    out[..., 1, 0], out[..., 1, 1] = -c / det, a / det
    return out
