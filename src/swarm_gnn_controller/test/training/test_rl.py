from copy import deepcopy
import json
import math

from conftest import make_dynamics, random_swarm
import numpy as np
import pytest
import torch

from swarm_gnn_controller.checkpoint import load_checkpoint
from swarm_gnn_controller.graph import build_swarm_graph
from swarm_gnn_controller.policy import GnnPolicy
from swarm_gnn_controller.training import train_rl
from swarm_gnn_controller.training.ppo import (
    clipped_surrogate,
    collect,
    Critic,
    expert_loss,
    gae,
    GaussianPolicy,
    gnn_embedding,
    policy_update,
    tensor_views,
    UpdateConfig,
)
from swarm_gnn_controller.training.rl_env import clip_speeds, SwarmEnv


swarm_sim = pytest.importorskip('swarm_sim')
from swarm_sim.core.episode import fly  # noqa: E402
from swarm_sim.core.guards import clip_speed  # noqa: E402
from swarm_sim.core.noise import NoiseParams  # noqa: E402
from swarm_sim.core.reward import RewardParams, step_reward  # noqa: E402
from swarm_sim.core.scenario import Obstacle, Scenario  # noqa: E402
from swarm_sim.core.spec import EpisodeSpec  # noqa: E402


def scenario(duration=2.0, **kw):
    kw.setdefault('obstacles', (Obstacle('sphere', (1.5, 1.5, 0.5), 0.5),))
    return Scenario(name='test', n_drones=kw.pop('n_drones', 3), duration_s=duration, **kw)


class PerRow:
    """A policy called one drone at a time, as ``fly`` calls it."""

    def __init__(self, policy):
        self.policy = policy

    def command(self, **kw):
        b = len(kw['own'])
        return np.concatenate([self.policy.command(**{k: v[i:i + 1] for k, v in kw.items()})
                               for i in range(b)])


@pytest.fixture(scope='module')
def gnn():
    return GnnPolicy(make_dynamics(sensing_radius=1.5, output_kind='delta_velocity'), 0.2)


def test_reset_and_step_shapes():
    sc = scenario()
    with SwarmEnv(sc, 2, NoiseParams.uniform_sigma(0.3)) as env:
        obs, truth, r0 = env.reset([0, 1])
        assert obs.own.shape == (6, 4) and obs.others.shape == (6, 2, 4)
        assert obs.obstacles.shape == (6, 1, 2) and obs.goal.shape == (6, 2)
        assert r0.shape == (2, 3)
        assert np.array_equal(obs.own, truth.own)  # own state perfect
        assert not np.allclose(obs.others, truth.others)  # others through the channel
        res = env.step(np.zeros((2, 3, 2)))
        assert res.reward.shape == (2, 3) and res.done.shape == (2,)
        assert env.horizon == 10 and env.tick == 1 and res.active.all()


def test_episode_equals_the_in_process_runner(gnn):
    sc = scenario(duration=3.0)
    noise = NoiseParams.uniform_sigma(0.2)
    expected = fly(sc.replace(seed=7), gnn, EpisodeSpec(noise=noise)).metrics['episode_reward']
    with SwarmEnv(sc, 1, noise, end_on_collision=False) as env:
        obs, _, r0 = env.reset([7])
        total = r0.sum()
        while env.active.any():
            res = env.step(PerRow(gnn).command(**obs.kwargs())[None])
            total, obs = total + res.reward.sum(), res.obs
    assert total / sc.n_drones == pytest.approx(expected, rel=1e-9, abs=1e-9)


def test_reward_is_eq_4_2_of_the_state():
    sc = scenario(n_drones=2, start_positions=((0.0, 0.0), (0.0, 0.5)))
    with SwarmEnv(sc, 1) as env:
        _, truth, r0 = env.reset([0])
        params = RewardParams()
        expected = step_reward(params, np.array([[0.0, 0.0, 0.5], [0.0, 0.5, 0.5]]),
                               (3.0, 3.0), np.array([[1.5, 1.5, 0.5]]), np.array([0.5]))
        assert r0[0] == pytest.approx(expected, abs=1e-6)
        d = math.hypot(3.0, 3.0)
        assert r0[0, 0] == pytest.approx(1.0 / (d + 0.5) - 0.16 - 0.01 * 0.5, abs=1e-6)


def test_episode_ends_on_collision():
    sc = scenario(duration=6.0, n_drones=2, start_positions=((0.0, 0.0), (0.0, 1.0)),
                  obstacles=())
    with SwarmEnv(sc, 2) as env:
        env.reset([0, 1])
        toward = np.array([[[0.0, 1.0], [0.0, -1.0]], [[0.0, 0.0], [0.0, 0.0]]])
        ticks = 0
        while env.active[0]:
            res = env.step(toward)
            ticks += 1
        assert res.done[0] and res.collided[0] and ticks < env.horizon
        assert (res.reward[0] < -5).any()  # the contact state scores the collision cost
        assert env.active[1]  # the hovering pair flies on
        frozen = env.step(toward)
        assert not frozen.active[0] and (frozen.reward[0] == 0).all()


def test_clip_speeds_is_clip_speed_row_wise():
    v = np.array([[3.0, 4.0], [0.1, 0.2], [np.nan, 1.0]])
    assert np.allclose(clip_speeds(v, 1.5), [clip_speed(row, 1.5) for row in v])


def test_clipped_loss_on_a_hand_example():
    logp_old = torch.zeros(3)
    logp = torch.log(torch.tensor([1.5, 0.5, 1.1]))
    adv = torch.tensor([1.0, -2.0, 3.0])
    # ratio 1.5 A=1 -> min(1.5, 1.2) = 1.2; ratio 0.5 A=-2 -> min(-1, -1.6) = -1.6; 1.1 * 3.
    expected = -(1.2 - 1.6 + 3.3) / 3
    assert clipped_surrogate(logp, logp_old, adv, 0.2).item() == pytest.approx(expected)


def test_gae_stops_at_the_episode_end():
    reward = np.array([[1.0, 1.0], [1.0, 1.0], [5.0, 1.0]])
    value = np.zeros((3, 2))
    valid = np.array([[True, True], [True, True], [False, True]])
    adv, ret = gae(reward, value, valid, 0.5, 1.0)
    assert ret[:, 0] == pytest.approx([1.5, 1.0, 0.0])
    assert ret[:, 1] == pytest.approx([1.75, 1.5, 1.0])


def test_embedding_reproduces_the_network():
    dyn = make_dynamics()
    boids, mask, world = random_swarm(batch=2, n=4, m=2)
    g = build_swarm_graph(dyn.features, boids, mask, world)
    x = dyn.node_norm(g.nodes)
    edges = {k: (dyn.edge_norm[k](g.edges[k].features), g.edges[k].mask)
             for k in dyn.model_config.kinds}
    assert torch.allclose(dyn.net.node(gnn_embedding(dyn, g)), dyn.net(x, edges), atol=1e-6)


def _rollout(gnn, log_std=-2.0, expert=None, n_envs=2):
    policy = GaussianPolicy(deepcopy(gnn.dynamics), log_std, frozen=('goal',))
    critic = Critic(gnn.dynamics, (16,))
    env = SwarmEnv(scenario(duration=1.0), n_envs, NoiseParams.uniform_sigma(0.3))
    gen = torch.Generator().manual_seed(0)
    with env:
        batch, stats = collect(env, policy, critic, np.arange(n_envs), 0.95, 0.95, gen,
                               expert=expert)
    return policy, critic, batch, stats


def test_policy_mean_is_the_gnn_command(gnn):
    policy, _, batch, stats = _rollout(gnn)
    assert len(batch) == 2 * 3 * 5 and len(stats) == 2
    tv = batch.views
    kwargs = {'own': tv.own, 'others': tv.others, 'others_mask': tv.others_mask,
              'goal': tv.world.goal, 'obstacles': tv.world.obstacles,
              'obstacle_radii': tv.world.obstacle_radii}
    with torch.no_grad():
        assert torch.allclose(policy.mean(tv), gnn.command(**kwargs), atol=1e-6)


def test_update_keeps_the_goal_function_and_moves_the_others(gnn):
    policy, critic, batch, _ = _rollout(gnn)
    goal = [p.clone() for p in policy.dynamics.net.messages['goal'].parameters()]
    boid = [p.clone() for p in policy.dynamics.net.messages['boid'].parameters()]
    opt = torch.optim.Adam(policy.trainable, lr=1e-3)
    copt = torch.optim.Adam(critic.head.parameters(), lr=1e-3)
    batch.advantage = torch.randn(len(batch), generator=torch.Generator().manual_seed(1))
    policy_update(policy, critic, batch, UpdateConfig(epochs=1, minibatch=64), opt, copt, 0.0,
                  torch.Generator().manual_seed(0))
    after = list(policy.dynamics.net.messages['goal'].parameters())
    assert all(torch.equal(a, b) for a, b in zip(goal, after, strict=True))
    moved = list(policy.dynamics.net.messages['boid'].parameters())
    assert any(not torch.equal(a, b) for a, b in zip(boid, moved, strict=True))


class Expert:
    """Commands hovering: the BC target is zero velocity."""

    def command(self, own, **kw):
        return np.zeros((len(own), 2))


def test_bc_term_pulls_toward_the_expert(gnn):
    policy, critic, batch, _ = _rollout(gnn, expert=Expert())
    assert batch.expert is not None and torch.all(batch.expert == 0)
    with torch.no_grad():
        before = expert_loss(policy.mean(batch.views), batch.expert).item()
    opt = torch.optim.Adam(policy.trainable, lr=3e-3)
    copt = torch.optim.Adam(critic.head.parameters(), lr=1e-3)
    batch.advantage = torch.zeros(len(batch))
    policy_update(policy, critic, batch, UpdateConfig(epochs=40, minibatch=64, bc_expert=1.0,
                                                      max_grad_norm=0.0),
                  opt, copt, 1.0, torch.Generator().manual_seed(0))
    with torch.no_grad():
        after = expert_loss(policy.mean(batch.views), batch.expert).item()
    assert after < 0.5 * before


def test_tensor_views_round_trip():
    with SwarmEnv(scenario(), 1) as env:
        obs, _, _ = env.reset([0])
    tv = tensor_views(obs)
    assert tv.own.dtype == torch.float32 and tv.world.obstacle_mask.all()
    assert np.allclose(tv.others.numpy(), obs.others)


def test_train_rl_writes_a_checkpoint_that_flies(tmp_path, capsys):
    out = tmp_path / 'rl.pt'
    rc = train_rl.main(['--init', 'gnn_noise', '--objective', 'ppo', '--out', str(out),
                        '--episodes', '2', '--pretrain-episodes', '2', '--n-envs', '2',
                        '--eval-episodes', '2', '--no-progress', '--threads', '1'])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary['checkpoint'] == str(out)
    report = json.loads((tmp_path / 'rl_report.json').read_text())
    assert [h['phase'] for h in report['history']] == ['pretrain'] * 2 + ['train'] * 2
    assert report['metrics']['goal_edge_function_unchanged']
    assert (tmp_path / 'rl_curve.png').stat().st_size > 0
    assert (tmp_path / 'rl_curve.csv').read_text().count('\n') == 5
    assert load_checkpoint(out).train_config['objective'] == 'ppo'
    policy = GnnPolicy.from_checkpoint(str(out))
    sc = scenario(duration=3.0)
    result = fly(sc, policy, EpisodeSpec(noise=NoiseParams.uniform_sigma(0.1)))
    assert np.isfinite(result.metrics['episode_reward'])
    goal_distance = np.linalg.norm(result.position[:, :, :2] - np.array(sc.goal), axis=2)
    assert goal_distance[-1].mean() < goal_distance[0].mean() - 1.0


def test_train_rl_refuses_bad_input(tmp_path, capsys):
    assert train_rl.main(['--init', str(tmp_path / 'missing.pt'),
                          '--out', str(tmp_path / 'x.pt')]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith('train_rl:') and 'not found' in err and '\n' not in err
    assert train_rl.main(['--objective', 'joint', '--out', str(tmp_path / 'x.pt')]) == 1
    assert 'bc_demo' in capsys.readouterr().err
    assert train_rl.main(['--episodes', '0', '--out', str(tmp_path / 'x.pt')]) == 1
    assert not (tmp_path / 'x.pt').exists()
    with pytest.raises(SystemExit):
        train_rl.main(['--objective', 'dqn'])
