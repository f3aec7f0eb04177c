import math

import numpy as np
import pytest

from swarm_sim.core.reward import EpisodeMetrics, RewardParams, step_reward


P = RewardParams()
GOAL = np.array([3.0, 3.0, 0.5])
OBST = np.array([[1.5, 1.5, 0.5]])
RADII = np.array([0.5])


def test_goal_term_matches_eq_4_1_and_grows_toward_the_goal():
    far = np.array([[-1.0, 0.0, 0.5]])
    at = np.array([[3.0, 3.0, 0.5]])
    assert step_reward(P, at, GOAL, OBST, RADII)[0] == pytest.approx(1 / 0.5 - 0.16)
    assert step_reward(P, far, GOAL, OBST, RADII)[0] == pytest.approx(1 / (5.0 + 0.5) - 0.16)


def test_drone_pair_term_is_linear_then_a_collision_cost():
    apart = np.array([[3.0, 3.0, 0.5], [3.0, 4.0, 0.5]])
    touching = np.array([[3.0, 3.0, 0.5], [3.0, 3.1, 0.5]])
    r_apart = step_reward(P, apart, GOAL, np.zeros((0, 3)), np.zeros(0))
    r_touch = step_reward(P, touching, GOAL, np.zeros((0, 3)), np.zeros(0))
    goal_apart = 1 / (np.array([0.0, 1.0]) + 0.5) - 0.16
    goal_touch = 1 / (np.array([0.0, 0.1]) + 0.5) - 0.16
    np.testing.assert_allclose(r_apart, goal_apart - 0.01 * 1.0)
    np.testing.assert_allclose(r_touch, goal_touch - 10.0)


def test_obstacle_collision_uses_radius_plus_margin_in_the_plane():
    just_inside = np.array([[1.5 + 0.5 + 0.0897 - 1e-3, 1.5, 2.0]])
    just_outside = np.array([[1.5 + 0.5 + 0.0897 + 1e-3, 1.5, 0.5]])
    inside = step_reward(P, just_inside, GOAL, OBST, RADII)[0]
    outside = step_reward(P, just_outside, GOAL, OBST, RADII)[0]
    assert inside - outside == pytest.approx(-10.0, abs=1e-3)


def test_episode_metrics_accumulate_reward_time_to_goal_and_collisions():
    metrics = EpisodeMetrics(P, [0, 1], GOAL, 0.75, OBST, RADII)
    start = np.array([[-1.0, 0.0, 0.5], [-1.0, 0.5, 0.5]])
    end = np.array([[3.0, 3.2, 0.5], [2.9, 2.0, 0.5]])
    metrics.add_state(0.0, start)
    metrics.add_state(0.2, end)
    metrics.add_collision(0.2, 1)
    summary = metrics.summary()
    expected = (step_reward(P, start, GOAL, OBST, RADII).sum()
                + step_reward(P, end, GOAL, OBST, RADII).sum()) / 2
    assert summary['episode_reward'] == pytest.approx(expected)
    assert summary['drones_at_goal'] == 1
    assert summary['collisions'] == 1 and summary['first_collision_time_s'] == 0.2
    assert summary['per_drone'][0]['reached_goal'] and summary['per_drone'][0][
        'time_to_goal_s'] == 0.2
    assert not summary['per_drone'][1]['reached_goal']
    assert summary['min_pair_distance_m'] == pytest.approx(0.5)
    assert summary['min_obstacle_clearance_m'] == pytest.approx(
        math.hypot(1.4, 0.5) - 0.5)


def test_bad_reward_constants_are_rejected(tmp_path):
    path = tmp_path / 'reward.yaml'
    path.write_text('reward:\n  gamma: 1.0\n  colision_cost: 3\n')
    with pytest.raises(ValueError, match='unknown reward keys'):
        RewardParams.from_yaml(path)
    with pytest.raises(ValueError, match='alpha'):
        RewardParams(alpha=0.0)
