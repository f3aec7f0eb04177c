from conftest import make_dynamics, random_swarm
import numpy as np
import pytest
import torch

from swarm_gnn_controller.checkpoint import CheckpointError
from swarm_gnn_controller.policy import GnnPolicy


def _views(boids, world):
    """Every drone's local view of its swarm: (B*N) rows of own, others, goal, obstacles."""
    b, n, _ = boids.shape
    own = boids.reshape(b * n, 4)
    others = torch.stack([torch.cat([boids[:, :i], boids[:, i + 1:]], 1) for i in range(n)], 1)
    rep = n
    return (own.numpy(), others.reshape(b * n, n - 1, 4).numpy(), np.ones((b * n, n - 1), bool),
            world.goal.repeat_interleave(rep, 0).numpy(),
            world.obstacles.repeat_interleave(rep, 0).numpy(),
            world.obstacle_radii.repeat_interleave(rep, 0).numpy())


def test_command_is_velocity_plus_predicted_change():
    dyn = make_dynamics()
    policy = GnnPolicy(dyn, dt=0.2)
    boids, mask, world = random_swarm(batch=2, n=4, m=1)
    views = _views(boids, world)
    cmd = policy.command(*views)
    assert isinstance(cmd, np.ndarray) and cmd.shape == (8, 2)
    with torch.no_grad():
        delta = dyn.delta(boids, mask, world).reshape(8, 4)
    np.testing.assert_allclose(cmd, views[0][:, 2:] + delta[:, 2:].numpy(), rtol=1e-5,
                               atol=1e-6)
    # The batched whole-swarm path gives the same commands.
    np.testing.assert_allclose(policy.command_swarm(boids.numpy(), mask.numpy(),
                                                    world.goal.numpy(), world.obstacles.numpy(),
                                                    world.obstacle_radii.numpy()).reshape(8, 2),
                               cmd, rtol=1e-5, atol=1e-6)


def test_max_delta_v_clips_the_change_not_the_velocity():
    boids, _, world = random_swarm(batch=2, n=4, m=1)
    views = _views(boids, world)
    free = GnnPolicy(make_dynamics(), dt=0.2).command(*views)
    clipped = GnnPolicy(make_dynamics(), dt=0.2, max_delta_v=0.01).command(*views)
    change = np.linalg.norm(clipped - views[0][:, 2:], axis=1)
    assert np.all(change <= 0.01 + 1e-6)
    np.testing.assert_allclose(
        (clipped - views[0][:, 2:]) / change[:, None],
        (free - views[0][:, 2:]) / np.linalg.norm(free - views[0][:, 2:], axis=1)[:, None],
        rtol=1e-4, atol=1e-5)


def test_lonely_drone_without_obstacles_and_torch_inputs():
    policy = GnnPolicy(make_dynamics(), dt=0.2)
    own = torch.tensor([[0.0, 0.0, 0.1, 0.0]])
    cmd = policy.command(own, torch.zeros(1, 0, 4), torch.zeros(1, 0, dtype=torch.bool),
                         torch.tensor([[3.0, 3.0]]), torch.zeros(1, 0, 2), torch.zeros(1, 0))
    assert isinstance(cmd, torch.Tensor) and cmd.shape == (1, 2) and torch.isfinite(cmd).all()


def test_missing_model_raises_checkpoint_error():
    with pytest.raises(CheckpointError, match='not found'):
        GnnPolicy.from_checkpoint('gnn_does_not_exist')


@pytest.mark.parametrize('name', ['gnn_clean', 'gnn_noise', 'gnn_scaled', 'gnn_general',
                                  'gnn_general_fast'])
def test_shipped_policy_heads_for_the_goal(name):
    # Thesis scenario: drones at (-1, y), goal (3, 3), obstacle (1.5, 1.5) r 0.5. A drone at
    # rest accelerates towards the goal, and still does when the goal is 30 m away.
    policy = GnnPolicy.from_checkpoint(name)
    ys = np.array([1.5, 1.0, 0.5, 0.0, -0.5])
    swarm = np.stack([np.full(5, -1.0), ys, np.zeros(5), np.zeros(5)], 1)
    for goal in (np.array([3.0, 3.0]), np.array([25.0, 20.0])):
        own = swarm
        others = np.stack([np.delete(swarm, i, 0) for i in range(5)])
        cmd = policy.command(own, others, np.ones((5, 4), bool), np.tile(goal, (5, 1)),
                             np.tile([[[1.5, 1.5]]], (5, 1, 1)), np.full((5, 1), 0.5))
        to_goal = goal - swarm[:, :2]
        cos = (cmd * to_goal).sum(1) / (np.linalg.norm(cmd, axis=1)
                                        * np.linalg.norm(to_goal, axis=1))
        assert cos.mean() > 0.8, (name, goal, cmd)
        assert np.all(np.linalg.norm(cmd, axis=1) < 1.5)


def test_default_policy_command_rotates_with_the_scene():
    """The default gnn_general_fast as the controller node calls it (float32, NumPy in and
    out): turning the whole scene about any point turns every drone's command, to float
    precision."""
    policy = GnnPolicy.from_checkpoint('gnn_general_fast')
    rng = np.random.default_rng(7)
    own = np.concatenate([rng.uniform(-2, 2, (6, 2)), rng.uniform(-0.5, 0.5, (6, 2))], 1)
    others = np.concatenate([rng.uniform(-2, 2, (6, 5, 2)), rng.uniform(-0.5, 0.5, (6, 5, 2))],
                            -1)
    goal, obstacles = rng.uniform(2, 4, (6, 2)), rng.uniform(-1, 2, (6, 2, 2))
    radii, mask = rng.uniform(0.3, 0.6, (6, 2)), np.ones((6, 5), bool)
    reference = policy.command(own, others, mask, goal, obstacles, radii)
    for angle in (0.7, 2.9, -2.2):
        c, s = np.cos(angle), np.sin(angle)
        turn = np.array([[c, -s], [s, c]])
        about = np.array([0.4, -1.1])

        def point(p, turn=turn, about=about):
            return (p - about) @ turn.T + about

        turned_own = np.concatenate([point(own[:, :2]), own[:, 2:] @ turn.T], 1)
        turned_others = np.concatenate([point(others[..., :2]), others[..., 2:] @ turn.T], -1)
        cmd = policy.command(turned_own, turned_others, mask, point(goal), point(obstacles),
                             radii)
        np.testing.assert_allclose(cmd, reference @ turn.T, atol=2e-5)


def test_uncertainty_input_starts_neutral_then_is_an_input_of_each_neighbour(tmp_path):
    """``with_uncertainty``: the same commands until trained; the stds reach the boid edges."""
    from swarm_gnn_controller.checkpoint import load_checkpoint, save_checkpoint
    from swarm_gnn_controller.dynamics import with_uncertainty

    dyn = make_dynamics(frame='goal')
    policy = GnnPolicy(dyn, dt=0.2)
    wide = GnnPolicy(with_uncertainty(dyn), dt=0.2)
    assert wide.dynamics.features.uncertainty and not dyn.features.uncertainty
    boids, _, world = random_swarm(batch=2, n=4, m=1)
    views = _views(boids, world)
    std = np.full(views[1].shape[:2] + (2,), 0.35)
    np.testing.assert_allclose(wide.command(*views, others_std=std), policy.command(*views),
                               atol=1e-6)
    # A model without the input ignores the stds; no stds means a perfect view (zeros).
    np.testing.assert_array_equal(policy.command(*views, others_std=std), policy.command(*views))
    with torch.no_grad():   # once the std weights are not zero, the commands depend on them
        wide.dynamics.net.messages['boid'].edge.weight[:, -2:] = 1.0
    sure, unsure = wide.command(*views), wide.command(*views, others_std=std)
    np.testing.assert_array_equal(sure, wide.command(*views, others_std=0 * std))
    assert np.abs(sure - unsure).max() > 1e-3
    # ... and a checkpoint keeps the input.
    save_checkpoint(tmp_path / 'u.pt', wide.dynamics, 0.2)
    again = GnnPolicy.from_checkpoint(tmp_path / 'u.pt')
    assert load_checkpoint(tmp_path / 'u.pt').dynamics.features.uncertainty
    np.testing.assert_allclose(again.command(*views, others_std=std), unsure, atol=1e-6)


def test_a_batched_flight_flies_as_the_per_drone_one_to_float_rounding():
    """The in-process runner with one GNN call per tick for every drone (LoopParams.batched)
    against one call per drone, as the controller nodes make them. A batched matrix product
    sums in another order than single ones (MKL's kernels depend on the batch), so a command
    differs by a few float32 ulps (measured up to 1.8e-7 m/s on these flights); in 3 s of
    closed loop that stays far below a millimetre and a metric."""
    from swarm_sim.core.episode import fly, LoopParams
    from swarm_sim.core.procedural import generate_scenario
    from swarm_sim.core.safety import SafetyParams
    from swarm_sim.core.spec import noisy_spec

    policy = GnnPolicy.from_checkpoint('gnn_robust')
    scenario = generate_scenario(1300).replace(duration_s=3.0)
    spec = noisy_spec(0.8, 'cv', SafetyParams())
    one = fly(scenario, policy, spec)
    batched = fly(scenario, policy, spec, loop=LoopParams(batched=True))
    np.testing.assert_allclose(batched.position, one.position, rtol=0, atol=1e-4)
    assert batched.metrics['collisions'] == one.metrics['collisions']
    assert batched.metrics['drones_at_goal'] == one.metrics['drones_at_goal']
    assert abs(batched.metrics['episode_reward'] - one.metrics['episode_reward']) < 1e-3
