from conftest import make_dynamics, random_swarm
import pytest
import torch

from swarm_gnn_controller.dynamics import GnnDynamics, model_config_for
from swarm_gnn_controller.graph import FeatureConfig, World
from swarm_gnn_controller.model import count_parameters, ModelConfig, SwarmNet


def test_default_size_matches_thesis_code():
    # Edge MLPs 2 x 128 (three kinds), node decoder 2 x 64: about 66k parameters.
    features = FeatureConfig()
    n = count_parameters(GnnDynamics(features, model_config_for(features)))
    assert 60_000 < n < 72_000


def test_permutation_equivariance_over_boids(dynamics):
    boids, mask, world = random_swarm(batch=4, n=6, m=2)
    perm = torch.tensor([3, 0, 5, 1, 4, 2])
    with torch.no_grad():
        out = dynamics.delta(boids, mask, world)
        out_perm = dynamics.delta(boids[:, perm], mask[:, perm], world)
    torch.testing.assert_close(out_perm, out[:, perm], rtol=1e-5, atol=1e-6)


def test_invariance_to_obstacle_order(dynamics):
    boids, mask, world = random_swarm(batch=4, n=5, m=3)
    perm = torch.tensor([2, 0, 1])
    swapped = World(world.goal, world.obstacles[:, perm], world.obstacle_radii[:, perm],
                    world.obstacle_mask[:, perm])
    with torch.no_grad():
        torch.testing.assert_close(dynamics.delta(boids, mask, swapped),
                                   dynamics.delta(boids, mask, world), rtol=1e-5, atol=1e-6)


def test_translation_invariance(dynamics):
    boids, mask, world = random_swarm(batch=3, n=5, m=2)
    shift = torch.tensor([7.5, -3.25])
    moved = boids.clone()
    moved[..., :2] += shift
    world_moved = World(world.goal + shift, world.obstacles + shift, world.obstacle_radii,
                        world.obstacle_mask)
    with torch.no_grad():
        torch.testing.assert_close(dynamics.delta(moved, mask, world_moved),
                                   dynamics.delta(boids, mask, world), rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize('aggregation', ['sum', 'sum_mean'])
def test_padding_and_masking_do_not_change_results(aggregation):
    dynamics = make_dynamics(aggregation=aggregation)
    boids, mask, world = random_swarm(batch=3, n=4, m=2)
    # Pad with 3 garbage boids (masked) and one garbage obstacle (masked).
    garbage = torch.full((3, 3, 4), 1e3)
    boids_p = torch.cat([boids, garbage], 1)
    mask_p = torch.cat([mask, torch.zeros(3, 3, dtype=torch.bool)], 1)
    world_p = World(world.goal, torch.cat([world.obstacles, torch.zeros(3, 1, 2)], 1),
                    torch.cat([world.obstacle_radii, torch.ones(3, 1)], 1),
                    torch.cat([world.obstacle_mask, torch.zeros(3, 1, dtype=torch.bool)], 1))
    with torch.no_grad():
        out = dynamics.delta(boids, mask, world)
        out_p = dynamics.delta(boids_p, mask_p, world_p)
        rolled = dynamics.rollout(boids, mask, world, 4)
        rolled_p = dynamics.rollout(boids_p, mask_p, world_p, 4)
    # Equal up to float summation order of the padded reductions.
    torch.testing.assert_close(out_p[:, :4], out, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(rolled_p[:, :, :4], rolled, rtol=1e-5, atol=1e-6)
    assert torch.equal(rolled_p[:, :, 4:], garbage[:, None].expand(-1, 4, -1, -1))


def test_masked_edges_contribute_nothing_even_if_nan():
    cfg = ModelConfig(node_in=2, edge_in={'a': 3, 'b': 1}, out_dim=2, edge_hidden=(8, 8),
                      node_hidden=(8,))
    net = SwarmNet(cfg)
    x = torch.randn(2, 3, 2)
    fa, fb = torch.randn(2, 3, 4, 3), torch.randn(2, 3, 2, 1)
    ma = torch.rand(2, 3, 4) > 0.4
    mb = torch.ones(2, 3, 2, dtype=torch.bool)
    ref = net(x, {'a': (fa, ma), 'b': (fb, mb)})
    fa_nan = torch.where(ma[..., None], fa, torch.nan)
    assert torch.equal(net(x, {'a': (fa_nan, ma), 'b': (fb, mb)}), ref)


def test_any_number_of_boids_and_empty_sender_sets(dynamics):
    for n in (1, 2, 9):
        boids, mask, world = random_swarm(batch=2, n=n, m=0)
        with torch.no_grad():
            out = dynamics.delta(boids, mask, world)
        assert out.shape == (2, n, 4) and torch.isfinite(out).all()


def test_delta_velocity_output_integrates_semi_implicitly():
    dyn = make_dynamics(output_kind='delta_velocity')
    boids, mask, world = random_swarm(batch=2, n=5, m=1)
    with torch.no_grad():
        delta = dyn.delta(boids, mask, world)
    dt = dyn.features.dt
    torch.testing.assert_close(delta[..., :2], dt * (boids[..., 2:] + delta[..., 2:]))
