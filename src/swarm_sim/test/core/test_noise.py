import numpy as np
import pytest

from swarm_sim.core.noise import NoiseChannel, NoiseParams


IDS = np.array([0, 1, 2])
POS = np.array([[0.0, 0.0, 0.5], [1.0, 0.0, 0.5], [0.0, 1.0, 0.5]])
VEL = np.array([[0.1, 0.0, 0.0], [0.0, 0.2, 0.0], [0.3, 0.3, 0.0]])
GOAL = np.array([3.0, 3.0, 0.5])
OBST = np.array([[1.5, 1.5, 0.5]])


def _observe(channel):
    return channel.observe(IDS, POS, VEL, GOAL, OBST)


def test_zero_noise_is_an_exact_pass_through():
    obs = _observe(NoiseChannel(NoiseParams(), seed=0, receiver_id=1))
    np.testing.assert_array_equal(obs.position, POS)
    np.testing.assert_array_equal(obs.velocity, VEL)
    np.testing.assert_array_equal(obs.goal, GOAL)
    np.testing.assert_array_equal(obs.obstacle_centres, OBST)


def test_own_state_is_exact_and_others_have_the_configured_spread():
    channel = NoiseChannel(NoiseParams.uniform_sigma(0.5), seed=3, receiver_id=1)
    samples = np.array([_observe(channel).position for _ in range(4000)])
    np.testing.assert_array_equal(samples[:, 1], np.broadcast_to(POS[1], samples[:, 1].shape))
    spread = (samples[:, [0, 2]] - POS[[0, 2]]).std(axis=0)
    np.testing.assert_allclose(spread, 0.5, rtol=0.05)


def test_receivers_are_independent_and_seeded():
    params = NoiseParams.uniform_sigma(0.3)
    a1 = _observe(NoiseChannel(params, seed=7, receiver_id=0)).position
    a2 = _observe(NoiseChannel(params, seed=7, receiver_id=0)).position
    b = _observe(NoiseChannel(params, seed=7, receiver_id=2)).position
    np.testing.assert_array_equal(a1, a2)
    assert not np.allclose(a1[1], b[1])


def test_uniform_model_is_multiplicative_and_bounded():
    channel = NoiseChannel(NoiseParams(position_sigma=0.2, model='uniform'), 0, receiver_id=0)
    obs = np.array([_observe(channel).position for _ in range(500)])
    ratio = obs[:, 1, 0] / POS[1, 0]
    assert ratio.min() >= 0.8 and ratio.max() <= 1.2 and ratio.std() > 0.05
    np.testing.assert_array_equal(obs[:, 1, 1], 0.0)  # x * (1 + u) keeps zeros


def test_dropout_keeps_the_last_observed_value():
    channel = NoiseChannel(NoiseParams(dropout=1.0), seed=0, receiver_id=0)
    first = _observe(channel)
    moved = channel.observe(IDS, POS + 1.0, VEL, GOAL, OBST)
    np.testing.assert_array_equal(moved.position[1:], first.position[1:])
    np.testing.assert_array_equal(moved.position[0], POS[0] + 1.0)


def test_delay_hands_out_the_view_of_earlier_publications():
    channel = NoiseChannel(NoiseParams(delay_steps=2), seed=0, receiver_id=0)
    views = [channel.observe(IDS, POS + k, VEL, GOAL, OBST).position[1, 0] for k in range(5)]
    assert views == [1.0, 1.0, 1.0, 2.0, 3.0]


@pytest.mark.parametrize('kwargs', [
    {'position_sigma': -0.1}, {'dropout': 1.5}, {'delay_steps': -1}, {'model': 'laplace'},
    {'velocity_sigma': float('nan')},
])
def test_invalid_parameters_are_rejected(kwargs):
    with pytest.raises(ValueError):
        NoiseParams(**kwargs)
