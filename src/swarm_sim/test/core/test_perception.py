"""The observation filter (no ROS): exact at zero noise, closer to the truth than its input."""

import numpy as np
import pytest

from swarm_sim.core.perception import MOTIONS, ObservationFilter, SwarmFilter


DT = 0.2   # the controller period [s]


def flight(steps=60, sigma=0.5, seed=0):
    """Three drones at constant velocity, observed with Gaussian noise; (truth, observations)."""
    rng = np.random.default_rng(seed)
    start = np.array([[0.0, 0.0, 0.5], [0.5, 0.0, 0.5], [0.0, 0.5, 0.5]])
    velocity = np.array([[0.5, 0.2, 0.0], [0.3, 0.4, 0.0], [-0.2, 0.5, 0.0]])
    goal, obstacles = np.array([3.0, 3.0, 0.5]), np.array([[1.5, 1.5, 0.5]])
    truth, seen = [], []
    for k in range(steps):
        position = start + velocity * k * DT
        truth.append((position, velocity, goal, obstacles))
        seen.append(tuple(x + rng.normal(0.0, sigma, x.shape)
                          for x in (position, velocity, goal, obstacles)))
    return truth, seen


def test_zero_sigma_is_an_exact_pass_through():
    truth, _ = flight()
    filt = ObservationFilter(0.0)
    for k, (position, velocity, goal, obstacles) in enumerate(truth):
        out = filt(k * DT, [0, 1, 2], position, velocity, goal, obstacles)
        for a, b in zip(out, (position, velocity, goal, obstacles), strict=True):
            np.testing.assert_array_equal(a, b)


def test_filtered_view_is_closer_to_the_truth_than_the_noisy_one():
    truth, seen = flight(steps=60, sigma=0.5)
    filt = ObservationFilter(0.5)
    raw, filtered = [], []
    for k, ((position, _, _, _), obs) in enumerate(zip(truth, seen, strict=True)):
        out = filt(k * DT, [0, 1, 2], *obs)
        if k >= 10:   # after the first two seconds
            raw.append(obs[0][:, :2] - position[:, :2])
            filtered.append(out[0][:, :2] - position[:, :2])
        np.testing.assert_array_equal(out[0][:, 2], obs[0][:, 2])   # z passes unfiltered
    rms = lambda e: float(np.sqrt(np.mean(np.square(e))))  # noqa: E731
    assert rms(filtered) < 0.6 * rms(raw)


def test_the_goal_and_the_obstacles_average_out():
    """They do not move: after 60 observations the error is about that of their mean."""
    errors = []
    for seed in range(20):
        truth, seen = flight(steps=60, sigma=0.5, seed=seed)
        filt = ObservationFilter(0.5)
        for k, obs in enumerate(seen):
            out = filt(k * DT, [0, 1, 2], *obs)
        errors.append(out[2][:2] - truth[-1][2][:2])
        errors.append(out[3][0, :2] - truth[-1][3][0, :2])
    rms = float(np.sqrt(np.mean(np.square(errors))))
    assert rms < 1.5 * 0.5 / np.sqrt(60)   # the mean of 60 draws: 0.065 m per axis


def test_tracks_follow_the_ids_and_a_repeated_instant_changes_nothing():
    truth, seen = flight(steps=30, sigma=0.5)
    filt = ObservationFilter(0.5)
    for k in range(20):
        out = filt(k * DT, [0, 1, 2], *seen[k])
    settled = out[0][2].copy()
    again = filt(19 * DT, [0, 1, 2], *seen[19])   # the relay re-sent the same instant
    np.testing.assert_array_equal(again[0], out[0])
    # Drone 1 drops out of the view: drone 2's track goes on (it does not restart at the raw
    # observation), and a drone new to the view starts at its first observation.
    position, velocity, goal, obstacles = seen[20]
    newcomer = np.array([[4.0, -1.0, 0.5]])
    position = np.concatenate([position[[0, 2]], newcomer])
    velocity = np.concatenate([velocity[[0, 2]], np.zeros((1, 3))])
    out = filt(20 * DT, [0, 2, 7], position, velocity, goal, obstacles)
    kept_error = np.linalg.norm(out[0][1, :2] - truth[20][0][2, :2])
    assert kept_error < np.linalg.norm(settled[:2] - truth[19][0][2, :2]) + 0.2
    assert not np.array_equal(out[0][1], position[1])
    np.testing.assert_array_equal(out[0][2], newcomer[0])
    # Time going back is a new episode: every track starts again from its observation.
    out = filt(0.0, [0, 1, 2], *seen[0])
    np.testing.assert_array_equal(out[0], seen[0][0])


@pytest.mark.parametrize('sigma, accel', [(-0.1, 3.0), (float('nan'), 3.0), (0.5, 0.0)])
def test_bad_filter_settings_are_refused(sigma, accel):
    with pytest.raises(ValueError, match='must be a finite number'):
        ObservationFilter(sigma, accel)


def test_position_std_shrinks_as_observations_accumulate_and_is_zero_unfiltered():
    truth, seen = flight(steps=30, sigma=0.5)
    filt = ObservationFilter(0.5)
    stds = []
    for k, obs in enumerate(seen):
        filt(k * DT, [0, 1, 2], *obs)
        others, obstacles = filt.position_std()
        assert others.shape == (3,) and obstacles.shape == (1,)
        stds.append((others.max(), obstacles[0], filt.velocity_std().max()))
    assert stds[0] == pytest.approx((0.5, 0.5, 0.5))    # a new track: one observation's
    assert stds[-1][0] < 0.8 * 0.5                       # moving drones: a steady state below
    assert stds[-1][1] < 1.2 * 0.5 / np.sqrt(30)         # a static obstacle: the mean of 30
    assert stds[-1][2] < 0.5                             # velocities: measured and tracked
    off = ObservationFilter(0.0)
    off(0.0, [0, 1, 2], *seen[0])
    np.testing.assert_array_equal(off.position_std()[0], np.zeros(3))
    np.testing.assert_array_equal(off.position_std()[1], np.zeros(1))
    np.testing.assert_array_equal(off.velocity_std(), np.zeros(3))


@pytest.mark.parametrize('motion', MOTIONS)
def test_a_swarm_filter_estimates_what_each_drones_filter_estimates_to_the_bit(motion):
    """SwarmFilter (the batched runner's): B drones' views filtered as one, every estimate and
    std equal to B ObservationFilters', over a noisy minute with the world forgotten mid-way."""
    rng = np.random.default_rng(21)
    b, n, m = 6, 6, 2
    ids = np.arange(n)
    singles = [ObservationFilter(0.8, motion=motion) for _ in range(b)]
    swarm = SwarmFilter(0.8, motion=motion)
    truth = rng.normal(0.0, 1.0, (n, 3))
    for tick in range(300):
        t = 0.2 * tick
        truth[:, :2] += 0.2 * np.array([0.3, -0.1])
        position = truth + rng.normal(0.0, 0.8, (b, n, 3))
        velocity = np.array([0.3, -0.1, 0.0]) + rng.normal(0.0, 0.8, (b, n, 3))
        goal = np.array([3.0, 2.0, 1.0]) + rng.normal(0.0, 0.8, (b, 3))
        obstacles = np.array([[1.0, 0.0, 0.5], [0.0, 2.0, 0.5]]) + rng.normal(0.0, 0.8, (b, m, 3))
        if tick == 150:
            swarm.forget_world()
            for f in singles:
                f.forget_world()
        got = swarm(t, ids, position, velocity, goal, obstacles)
        stds = (*swarm.position_std(), swarm.velocity_std())
        for k, f in enumerate(singles):
            want = f(t, ids, position[k], velocity[k], goal[k], obstacles[k])
            for mine, theirs in zip((*got, *stds), (*want, *f.position_std(), f.velocity_std()),
                                    strict=True):
                np.testing.assert_array_equal(mine[k], theirs)
    assert swarm.position_std()[0].shape == (b, n) and swarm.position_std()[1].shape == (b, m)


def test_a_swarm_filter_at_sigma_zero_passes_the_views_through():
    rng = np.random.default_rng(22)
    position, velocity = rng.normal(size=(3, 4, 3)), rng.normal(size=(3, 4, 3))
    goal, obstacles = rng.normal(size=(3, 3)), rng.normal(size=(3, 1, 3))
    got = SwarmFilter(0.0)(0.0, np.arange(4), position, velocity, goal, obstacles)
    for mine, theirs in zip(got, (position, velocity, goal, obstacles), strict=True):
        np.testing.assert_array_equal(mine, theirs)
