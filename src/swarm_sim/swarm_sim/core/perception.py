"""Kalman filter over one drone's noisy view of the swarm and the world (no ROS).

The relay hands each controller tick a fresh, independently noisy observation (thesis Chapter
4.3: Gaussian sigma on the other drones' positions and velocities, on the goal and on the
obstacles). Filtered over time, white noise averages out: :class:`ObservationFilter` keeps, per
other drone and horizontal axis, a constant-velocity Kalman filter (state: position and
velocity, both measured; white-acceleration process noise ``accel_sigma``), and, for the goal
and each obstacle, a position filter with a small random walk (they do not move). The vertical
axis passes unfiltered: the controllers use x and y only.

The filter assumes the noise it is told (``sigma``: a sensor's calibrated noise); at
``sigma = 0`` it is an exact pass-through. Tracks are kept per drone id, so a drone that drops
out of the view and comes back starts a new track. After each call, :meth:`position_std` tells
how uncertain each estimate still is (what :mod:`swarm_sim.core.safety` keeps as extra margin).
"""

import numpy as np


ACCEL_SIGMA = 3.0    # [m/s^1.5] process noise of a neighbour's velocity (measured best at 0.8)
STATIC_SIGMA = 0.01  # [m/s^0.5] random walk allowed to the goal and the obstacles (static)


class ObservationFilter:
    """Filters one drone's observations, tick after tick.

    Args:
        sigma: standard deviation of the observation noise on positions [m], velocities [m/s],
            goal and obstacle positions [m]; 0 disables the filter.
        accel_sigma: process noise of the other drones' motion [m/s^1.5].

    """

    def __init__(self, sigma, accel_sigma=ACCEL_SIGMA):
        if not np.isfinite(sigma) or sigma < 0:
            raise ValueError(f'filter sigma must be a finite number >= 0, got {sigma}')
        if not np.isfinite(accel_sigma) or accel_sigma <= 0:
            raise ValueError(f'filter accel_sigma must be a finite number > 0, got {accel_sigma}')
        self.sigma = float(sigma)
        self.accel_sigma = float(accel_sigma)
        self.reset()

    def reset(self):
        """Forget every track (a new episode)."""
        self._t = None
        self._rows = (0, 0)           # (drones, obstacles) of the last call
        self._ids = None
        self._x = self._p = None      # others: (K, 2 axes, 2) [p, v], (K, 2, 2, 2)
        self._static = None           # goal + obstacles: ((S, 2) estimate, (S, 2) variance)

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
        ids = np.asarray(ids)
        dt = 0.0 if self._t is None else float(t) - self._t
        if dt < 0:
            self.reset()   # time went back: a new episode
            dt = 0.0
        self._t = float(t)
        z = np.stack([position[:, :2], velocity[:, :2]], axis=-1)   # (N, 2, 2)
        self._track_others(ids, z, dt)
        position[:, :2], velocity[:, :2] = self._x[..., 0], self._x[..., 1]
        static = np.concatenate([goal[None, :2], obstacles[:, :2]])
        static = self._track_static(static, dt)
        goal[:2], obstacles[:, :2] = static[0], static[1:]
        return position, velocity, goal, obstacles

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
            x = x @ f.T                          # predict: (K, A, 2)
            p = f @ p @ f.T + q
            s = p + np.eye(2) * r                # measured: position and velocity (H = I)
            gain = p @ _inverse_2x2(s)
            x = x + np.einsum('kaij,kaj->kai', gain, z - x)
            p = p - gain @ p
        x[new], p[new] = z[new], fresh[new]      # a new track starts at its first observation
        self._ids, self._x, self._p = ids.copy(), x, p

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


def _inverse_2x2(m):
    """Inverse of a stack of 2x2 matrices (..., 2, 2), written out."""
    a, b, c, d = m[..., 0, 0], m[..., 0, 1], m[..., 1, 0], m[..., 1, 1]
    det = a * d - b * c
    out = np.empty_like(m)
    out[..., 0, 0], out[..., 0, 1] = d / det, -b / det
    out[..., 1, 0], out[..., 1, 1] = -c / det, a / det
    return out
