"""Synthetic neighbour tracks and how well a filter follows them (no ROS).

What a drone's view of one neighbour looks like, without the rest of the flight: the
neighbour's true horizontal position and velocity over time, and what an observer sees of them
through Gaussian noise (the relay's model, thesis Chapter 4.3). :func:`score_filter` runs an
:class:`~swarm_sim.core.perception.ObservationFilter` over many noisy copies of a track and
reports its error, the std it claims, and whether the two agree (the normalised estimation
error squared, NEES). ``tests`` and ``benchmarks/bench_tracker.py`` share it.
"""

import numpy as np

from swarm_sim.core.perception import ObservationFilter


KINDS = ('hovering', 'constant_velocity', 'turning', 'stopping')
RATE_HZ = 5.0     # the controllers' observation rate
DURATION_S = 10.0


def true_track(kind, t):
    """Return a neighbour's true (position, velocity), (T, 2) each, at times ``t`` (T,) [s].

    ``hovering`` stays at (1, 0.5); ``constant_velocity`` flies at 0.6 m/s; ``turning`` circles
    1.5 m round the origin at 0.8 m/s; ``stopping`` flies at 0.8 m/s for 4 s, brakes at
    0.8 m/s^2 and then hovers.
    """
    t = np.asarray(t, dtype=float)
    one = np.ones_like(t)
    if kind == 'hovering':
        return np.stack([one, 0.5 * one], -1), np.zeros((len(t), 2))
    if kind == 'constant_velocity':
        v = np.array([0.5, 0.33])
        return v * t[:, None], np.broadcast_to(v, (len(t), 2)).copy()
    if kind == 'turning':
        w = 0.8 / 1.5
        pos = 1.5 * np.stack([np.cos(w * t), np.sin(w * t)], -1)
        vel = 0.8 * np.stack([-np.sin(w * t), np.cos(w * t)], -1)
        return pos, vel
    if kind == 'stopping':
        brake = np.clip(t - 4.0, 0.0, 1.0)                 # seconds spent braking
        speed = 0.8 - 0.8 * brake
        x = 0.8 * np.minimum(t, 4.0) + 0.8 * brake - 0.4 * brake ** 2
        return np.stack([x, 0 * t], -1), np.stack([speed, 0 * t], -1)
    raise ValueError(f"unknown track kind {kind!r}; choose one of {', '.join(KINDS)}")


def score_filter(kind, sigma, seeds, motion='cv', duration_s=DURATION_S, rate_hz=RATE_HZ):
    """Run a filter over ``seeds`` noisy copies of one track and return its scores.

    Returns a dict of arrays over time (T,): ``t``; ``rmse`` [m], the position error's root
    mean square over the seeds; ``std`` [m], the mean position std the filter reports (the
    larger axis, :meth:`ObservationFilter.position_std`); ``nees``, the mean over the seeds of
    the (x, y, vx, vy) error's squared norm in the filter's covariance, which a consistent
    filter keeps near 4; and ``nees_band``, the chi-square 95 % band of that mean.
    """
    t = np.arange(0.0, duration_s + 1e-9, 1.0 / rate_hz)
    pos, vel = true_track(kind, t)
    err = np.empty((len(seeds), len(t), 2, 2))
    cov = np.empty((len(seeds), len(t), 2, 2, 2))
    std = np.empty((len(seeds), len(t)))
    for s, seed in enumerate(seeds):
        rng = np.random.default_rng(seed)
        filt = ObservationFilter(sigma, motion=motion)
        for k, tk in enumerate(t):
            p = np.zeros((1, 3))
            v = np.zeros((1, 3))
            p[0, :2] = pos[k] + rng.normal(0.0, sigma, 2)
            v[0, :2] = vel[k] + rng.normal(0.0, sigma, 2)
            p, v, _, _ = filt(tk, np.array([1]), p, v, np.zeros(3), np.zeros((0, 3)))
            err[s, k, :, 0] = p[0, :2] - pos[k]
            err[s, k, :, 1] = v[0, :2] - vel[k]
            cov[s, k] = filt.covariance()[0]
            std[s, k] = filt.position_std()[0][0]
    nees = np.einsum('stai,staij,staj->st', err, np.linalg.inv(cov), err)
    nees_pos = (err[..., 0] ** 2 / cov[..., 0, 0]).sum(-1)
    band = chi_square_band(4 * len(seeds)) / len(seeds)
    return {'t': t, 'rmse': np.sqrt((err[..., 0] ** 2).sum(-1).mean(0)),
            'std': std.mean(0), 'nees': nees.mean(0), 'nees_pos': nees_pos.mean(0),
            'nees_band': band}


def chi_square_band(dof, z=1.959964):
    """Return the 95 % band (2,) of a chi-square variable of ``dof`` degrees of freedom.

    By the Wilson-Hilferty cube-root approximation: relative error below 1e-3 from 40 dof on.
    """
    c = 2.0 / (9.0 * dof)
    return dof * (1.0 - c + np.array([-z, z]) * np.sqrt(c)) ** 3
