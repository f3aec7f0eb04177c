"""The safety shield (no ROS): no closing in inside the margin, the margin grows with doubt.

Most tests below pin the sigma rule (``epsilon=0``), whose arithmetic is easy to write down;
the chance constraint (the default) has tests of its own at the end.
"""

import numpy as np
import pytest

from swarm_sim.core import safety
from swarm_sim.core.safety import SafetyParams, shield
from swarm_sim.core.view import DroneView


OWN = np.array([0.0, 0.0, 0.0, 0.0])   # x, y, vx, vy
NO_OBSTACLES = (np.zeros((0, 3)), np.zeros(0))
# The arithmetic of the tests below is written for 2 s^-1 and the sigma rule.
PARAMS = SafetyParams(gain=2.0, epsilon=0.0)


def shielded(velocity, others, others_std=None, obstacles=NO_OBSTACLES, obstacle_std=None,
             params=None, others_velocity=None, velocity_std=None, goal=None):
    """Shield drone 0 at the origin against drones 1.. at ``others`` (K, 2).

    ``others_velocity`` (K, 2) and ``velocity_std`` (K,) their perceived velocities.
    """
    others = np.asarray(others, dtype=float).reshape(-1, 2)
    ids = np.arange(len(others) + 1)
    position = np.zeros((len(ids), 3))
    position[1:, :2] = others
    std = np.zeros(len(ids)) if others_std is None else np.r_[0.0, others_std]
    centres, radii = obstacles
    obstacle_std = np.zeros(len(radii)) if obstacle_std is None else obstacle_std
    velocity_of = None
    if others_velocity is not None:
        velocity_of = np.zeros((len(ids), 3))
        velocity_of[1:, :2] = others_velocity
    velocity_std = None if velocity_std is None else np.r_[0.0, velocity_std]
    view = DroneView(OWN, ids, position, centres, radii, velocity=velocity_of, goal=goal,
                     position_std=std, velocity_std=velocity_std, obstacle_std=obstacle_std)
    return shield(np.asarray(velocity, dtype=float), 0, view, PARAMS if params is None else params)


def test_off_is_an_exact_pass_through():
    v = np.array([0.7, -0.3])
    out = shielded(v, [[0.1, 0.0]], params=SafetyParams(distance=0.0))
    np.testing.assert_array_equal(out, v)


def test_a_far_neighbour_changes_nothing():
    v = np.array([1.0, 0.5])
    np.testing.assert_array_equal(shielded(v, [[3.0, 0.0], [0.0, -2.0]]), v)


def test_inside_the_margin_the_drone_does_not_close_in_but_slides_or_leaves():
    # A neighbour 0.2 m ahead on x, inside the 0.25 m margin: the approach is cut to zero and
    # the drone slides sideways at the speed it was asked for; moving away is left as it is.
    out = shielded([1.0, 0.4], [[0.2, 0.0]])
    np.testing.assert_allclose(out, [0.0, np.hypot(1.0, 0.4)], atol=1e-12)
    np.testing.assert_array_equal(shielded([-0.5, 0.4], [[0.2, 0.0]]), [-0.5, 0.4])
    # Never pushed away from a neighbour: a hovering drone stays hovering.
    np.testing.assert_array_equal(shielded([0.0, 0.0], [[0.1, 0.0]]), [0.0, 0.0])


def test_the_closing_speed_shrinks_with_the_distance_to_the_margin():
    # 0.5 m away, 0.25 m outside the margin: at most gain * 0.25 = 0.5 m/s towards it (a
    # command straight at it has no sideways part to slide on).
    out = shielded([2.0, 0.0], [[0.5, 0.0]])
    np.testing.assert_allclose(out, [0.5, 0.0])
    # The same neighbour known to within 0.2 m only: the margin is 0.25 + 2 * 0.2 = 0.65 m,
    # so the drone is inside it and may not close in at all.
    out = shielded([2.0, 0.0], [[0.5, 0.0]], others_std=[0.2])
    np.testing.assert_allclose(out, [0.0, 0.0], atol=1e-12)


def test_the_bound_is_on_the_closing_speed_so_a_drone_may_follow_one_flying_ahead():
    # A neighbour 0.4 m ahead flying on at 1 m/s: a standing one would allow 0.3 m/s towards
    # it, one flying away allows its own 1 m/s more (the gap does not shrink).
    np.testing.assert_allclose(shielded([2.0, 0.0], [[0.4, 0.0]]), [0.3, 0.0])
    np.testing.assert_allclose(shielded([2.0, 0.0], [[0.4, 0.0]], others_velocity=[[1.0, 0.0]]),
                               [1.3, 0.0])
    # Inside the margin: follow it, no faster.
    np.testing.assert_allclose(shielded([2.0, 0.0], [[0.2, 0.0]], others_velocity=[[1.0, 0.0]]),
                               [1.0, 0.0])
    # Only what is known of its velocity counts: 2 sigmas of 0.4 m/s take 0.8 m/s off the credit.
    np.testing.assert_allclose(shielded([2.0, 0.0], [[0.2, 0.0]], others_velocity=[[1.0, 0.0]],
                                        velocity_std=[0.4]), [0.2, 0.0], atol=1e-12)
    # credit_scale 0.5 takes one sigma off, 0 none (the perceived speed, doubt and all).
    for scale, follow in ((0.5, 0.6), (0.0, 1.0)):
        params = SafetyParams(gain=2.0, epsilon=0.0, credit_scale=scale)
        np.testing.assert_allclose(shielded([2.0, 0.0], [[0.2, 0.0]], others_velocity=[[1.0, 0.0]],
                                            velocity_std=[0.4], params=params), [follow, 0.0],
                                   atol=1e-12)


def test_a_neighbour_coming_closer_does_not_push_the_drone_away():
    # Moving towards the drone, it gives no credit and takes none: the standing-still bound.
    np.testing.assert_allclose(shielded([2.0, 0.0], [[0.4, 0.0]], others_velocity=[[-1.0, 0.0]]),
                               [0.3, 0.0])
    np.testing.assert_array_equal(
        shielded([0.0, 0.0], [[0.1, 0.0]], others_velocity=[[-1.0, 0.0]]), [0.0, 0.0])


def test_two_neighbours_ahead_stop_the_approach_to_both():
    out = shielded([1.0, 0.0], [[0.2, 0.1], [0.2, -0.1]])
    for other in ([0.2, 0.1], [0.2, -0.1]):
        n = np.array(other) / np.linalg.norm(other)
        assert out @ n <= 1e-9


def test_a_drone_too_close_to_an_obstacle_backs_off():
    # Obstacle of radius 0.5 centred 0.6 m ahead: 0.1 m from its surface, the margin is
    # 0.3 m, so the drone must move away from it at gain * 0.2 = 0.4 m/s at least.
    obstacles = (np.array([[0.6, 0.0, 0.5]]), np.array([0.5]))
    out = shielded([0.0, 0.3], [], obstacles=obstacles)
    np.testing.assert_allclose(out, [-0.4, 0.3])
    # Its estimate 0.2 m uncertain: 0.4 m more margin, a faster retreat.
    out = shielded([0.0, 0.3], [], obstacles=obstacles, obstacle_std=np.array([0.2]))
    np.testing.assert_allclose(out, [-1.2, 0.3])


def test_a_drone_boxed_in_by_two_neighbours_stops_rather_than_slides_into_one():
    # Neighbours ahead-left and ahead-right, both inside the margin: sliding along one margin
    # would close in on the other, so what is left after scaling back up is projected again
    # (alternating projections leave a residual of micrometres per second here).
    out = shielded([1.0, 0.0], [[0.1, 0.2], [0.1, -0.2]])
    assert np.linalg.norm(out) < 1e-3
    for other in ([0.1, 0.2], [0.1, -0.2]):
        assert out @ (np.array(other) / np.linalg.norm(other)) <= 1e-3


def test_a_neighbour_on_top_of_the_drone_gives_no_direction_and_is_skipped():
    np.testing.assert_array_equal(shielded([0.3, 0.0], [[0.0, 0.0]]), [0.3, 0.0])


def test_near_the_goal_the_margin_hands_over_to_fewer_sigmas():
    # A neighbour 0.7 m ahead, its estimate 0.35 m uncertain: 2 sigmas make a 0.95 m margin,
    # so no closing in at all; within 0.75 m of the goal, 1 sigma (0.6 m) leaves
    # gain * 0.1 = 0.2 m/s of it; 0.9 m from it, 1.2 sigmas (0.67 m) leave 0.06 m/s; twice
    # 0.75 m out it is 2 sigmas again.
    params = SafetyParams(gain=2.0, handover_radius=0.75, handover_sigmas=1.0, epsilon=0.0)
    ahead, std = [[0.7, 0.0]], np.array([0.35])
    assert shielded([1.0, 0.0], ahead, std, params=params)[0] == pytest.approx(0.0, abs=1e-12)
    for goal, closing in (([0.5, 0.0], 0.2), ([1.5, 0.0], 0.0), ([0.9, 0.0], 0.06)):
        out = shielded([1.0, 0.0], ahead, std, params=params, goal=goal)
        assert out[0] == pytest.approx(closing, abs=1e-9), goal
    assert params.sigmas_at(0.3) == 1.0 and params.sigmas_at(1.125) == 1.5
    assert params.sigmas_at(2.0) == params.sigmas_at(None) == 2.0
    # Without a hand-over radius the goal changes nothing.
    never = SafetyParams(gain=2.0, handover_radius=0.0, epsilon=0.0)
    plain = shielded([1.0, 0.0], ahead, std, goal=[0.5, 0.0], params=never)
    np.testing.assert_array_equal(plain, shielded([1.0, 0.0], ahead, std, params=never))
    # Without noise (stds 0) the hand-over changes nothing either.
    np.testing.assert_array_equal(shielded([1.0, 0.0], ahead, goal=[0.5, 0.0], params=params),
                                  shielded([1.0, 0.0], ahead, params=never))


@pytest.mark.parametrize('changes, message', [
    ({'distance': -0.1}, 'distance must be'), ({'handover_sigmas': -1.0}, 'handover_sigmas'),
    ({'credit_scale': -0.5}, 'credit_scale'),
    ({'sigmas': float('nan')}, 'sigmas must be'),
    ({'gain': 0.0}, 'gain must be'), ({'obstacle_distance': float('inf')}, 'obstacle_distance'),
    ({'epsilon': 1.0}, 'epsilon must be'), ({'epsilon': -0.01}, 'epsilon must be'),
    ({'epsilon': 0.01, 'contact_distance': 0.0}, 'contact_distance must be > 0'),
    ({'horizon_s': -0.2}, 'horizon_s must be'),
])
def test_bad_safety_settings_are_refused(changes, message):
    with pytest.raises(ValueError, match=message):
        SafetyParams(**changes)


def test_the_contact_probability_is_the_monte_carlo_one():
    rng = np.random.default_rng(7)
    for distance, std in ((0.0, 0.1), (0.3, 0.1), (0.5, 0.33), (0.2, 0.02)):
        x = rng.normal(0.0, std, size=(400_000, 2)) + [distance, 0.0]
        sampled = np.mean(np.hypot(x[:, 0], x[:, 1]) < 0.12)
        exact = safety.contact_probability(distance, std, 0.12)
        assert exact == pytest.approx(sampled, abs=4 * np.sqrt(sampled * (1 - sampled) / len(x))
                                      + 1e-4), (distance, std)


def test_at_the_chance_margin_the_contact_probability_is_epsilon():
    margins = safety.chance_margins(0.005, 0.12)
    assert margins[0] == 0.12    # known exactly: the drones' contact distance
    for std in (0.05, 0.17, 0.33):
        margin = np.interp(std, safety.STD_GRID, margins)
        assert safety.contact_probability(margin, std, 0.12) == pytest.approx(0.005, rel=0.02), std
    # A doubtful estimate is never kept closer than a surer one (the running maximum).
    assert np.all(np.diff(margins) >= 0)


def test_the_chance_constraint_keeps_a_hovering_neighbour_closer_than_a_moving_one():
    # Known to 0.17 m (a neighbour that hovers, 5 s of sigma 0.8): 0.50 m; known to 0.33 m
    # (one in flight): 0.76 m. The sigma rule's 0.25 m + 2 sigmas would be 0.59 and 0.91 m.
    params = SafetyParams(epsilon=0.005, horizon_s=0.0)
    hover, moving = params.drone_margins([0.17, 0.33])
    assert hover == pytest.approx(0.496, abs=0.005) and moving == pytest.approx(0.757, abs=0.005)
    # The velocity's doubt over the horizon widens it; without noise the floor holds.
    grown = SafetyParams(epsilon=0.005, horizon_s=0.2).drone_margins([0.17], [0.5])[0]
    assert grown == pytest.approx(params.drone_margins([np.hypot(0.17, 0.1)])[0])
    assert SafetyParams().drone_margins([0.0])[0] == SafetyParams().distance


def test_with_the_chance_constraint_a_drone_stops_at_its_margin_and_follows_at_the_mean_speed():
    params = SafetyParams(gain=2.0, epsilon=0.005, horizon_s=0.0)
    margin = params.drone_margins([0.33])[0]
    std = np.array([0.33])
    for gap, closing in ((margin + 0.2, 0.4), (margin, 0.0), (margin - 0.1, 0.0)):
        out = shielded([2.0, 0.0], [[gap, 0.0]], std, params=params)
        assert out[0] == pytest.approx(closing, abs=1e-9), gap
    # Inside the margin it may follow a neighbour flying away at its perceived speed: the doubt
    # of that speed is in the margin already, not taken off the credit again.
    out = shielded([2.0, 0.0], [[margin - 0.1, 0.0]], std, params=params,
                   others_velocity=[[1.0, 0.0]], velocity_std=[0.4])
    assert out[0] == pytest.approx(1.0)


def test_the_projection_is_the_one_half_plane_at_a_time_sweep_bit_for_bit():
    """safety._project checks the rows up to the next violated one at once; the result is the
    plain sweep's (each half plane in turn, ``v @ n``), to the last bit."""
    from swarm_sim.core.safety import _project, SWEEPS

    def one_at_a_time(v, normal, bound):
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

    rng = np.random.default_rng(11)
    for k in (0, 1, 3, 20, 99):
        for _ in range(200):
            normal = rng.normal(0.0, 1.0, (k, 2))
            normal /= np.linalg.norm(normal, axis=1, keepdims=True).clip(1e-9)
            bound = rng.uniform(-0.5, 1.5, k)
            v = rng.normal(0.0, 1.5, 2)
            np.testing.assert_array_equal(_project(v, normal, bound),
                                          one_at_a_time(v, normal, bound))


@pytest.mark.parametrize('params', [SafetyParams(), SafetyParams(epsilon=0.005),
                                    SafetyParams(handover_radius=0.0, sigmas=1.0),
                                    SafetyParams(credit_scale=0.5)],
                         ids=['sigma rule', 'chance constraint', 'no hand-over', 'half credit'])
def test_the_batched_shield_equals_the_shield_of_each_drone_to_the_bit(params):
    """shield_batch (the in-process runner's) against shield (each controller node's)."""
    from swarm_sim.core.safety import shield_batch
    from swarm_sim.core.view import DroneView

    rng = np.random.default_rng(7)
    projected = 0
    for trial in range(60):
        n, m = int(rng.integers(2, 12)), int(rng.integers(0, 4))
        spread = rng.choice([0.3, 1.0, 3.0])
        truth = rng.uniform(-spread, spread, size=(n, 3))
        centres = rng.uniform(-spread, spread, size=(m, 3))
        radii = rng.uniform(0.1, 0.5, size=m)
        velocity = rng.normal(0.0, 1.0, size=(n, 2))
        views = []
        for i in range(n):
            noisy = truth + rng.normal(0.0, 0.2, size=truth.shape)
            noisy[i] = truth[i]
            if trial % 7 == 0 and n > 2:
                noisy[(i + 1) % n, :2] = truth[i, :2]   # a neighbour right on the drone
            views.append(DroneView(
                np.r_[truth[i, :2], velocity[i]], np.arange(n), noisy, centres, radii,
                velocity=None if trial % 5 == 0 else rng.normal(0, 0.5, size=(n, 3)),
                goal=None if trial % 4 == 0 else np.r_[rng.uniform(-2, 2, 2), 0.5],
                position_std=rng.uniform(0, 0.4, n), velocity_std=rng.uniform(0, 0.4, n),
                obstacle_std=rng.uniform(0, 0.3, m)))
        commands = rng.normal(0.0, 1.2, size=(n, 2))
        one = np.array([shield(c, i, view, params) for i, (c, view) in
                        enumerate(zip(commands, views, strict=True))])
        batch = shield_batch(commands, np.arange(n), views, params)
        np.testing.assert_array_equal(batch, one)
        projected += int((one != commands).any(axis=1).sum())
    assert projected > 50   # the shield acted on many of the commands compared
