"""PPO fine-tuning of the imitation-trained GNN, and the joint RL + imitation objective (no ROS).

Thesis Chapter 4.3.1: every drone flies a Gaussian policy around the GNN's command,
``a ~ N(mu, diag(exp(log_std))^2)`` with ``mu = v + delta_v`` (``GnnPolicy.command``), and
the policy maximises the clipped objective of Eq. 4.3,

    L(s, a, theta', theta) = min(r A, clip(r, 1 - eps, 1 + eps) A),  r = pi_theta / pi_theta',

with A the generalised advantage estimate of per-drone rewards (Eq. 4.2), discount gamma. The
goal -> boid message function stays locked; the obstacle -> boid and boid -> boid ones and the
node decoder are free. The value function is an added MLP; it is trained first with the policy
frozen (as the thesis did), then alongside the policy.

The joint objective (thesis Chapter 5, after Hester et al. 2018 and Gao et al. 2018) adds
behaviour cloning to the PPO loss, weighted by ``w_k`` annealed over the updates k:

    loss = -L_PPO + w_k (c_demo L_demo + c_expert L_expert)

``L_demo`` is the imitation loss on the Boids demonstrations (the single-step normalised error
of Eq. 3.1 / 3.2 with the imitation's input noise) and ``L_expert`` the squared error between
the policy's mean on the noisy views the drones saw and the Boids expert's setpoint for the
true state they were in (the expert's action for visited states), over (0.1 m/s)^2.

The critic sees the true local view (asymmetric actor-critic: only the actor is deployed, and
it sees what the controller node sees): the frozen embedding ``[x_i, ebar_i]`` of the initial
GNN, distance to the goal, clearance to the nearest obstacle surface, distance to the nearest
other drone and the elapsed fraction of the episode, so that timeouts are terminal states.
"""

from copy import deepcopy
from dataclasses import dataclass
import math
from typing import NamedTuple, Optional

import numpy as np
import torch
from torch import nn

from swarm_gnn_controller.dynamics import GnnDynamics, Normalizer
from swarm_gnn_controller.graph import build_local_graph, EDGE_KINDS, Graph, World
from swarm_gnn_controller.model import mlp


BC_SCALE = 0.1  # [m/s] the expert term is the squared setpoint error over BC_SCALE^2
CRITIC_SCALARS = 4  # goal distance, obstacle clearance, nearest drone, time fraction


# -- views and the GNN ---------------------------------------------------------------------

class TensorViews(NamedTuple):
    """Local views of B drones as tensors (see ``rl_env.Views``)."""

    own: torch.Tensor          # (B, 4)
    others: torch.Tensor       # (B, K, 4)
    others_mask: torch.Tensor  # (B, K) bool
    world: World               # goal (B, 2), obstacles (B, M, 2), radii, mask (B, M)

    def index(self, idx) -> 'TensorViews':
        """Return the rows ``idx``."""
        w = World(*(t[idx] for t in self.world))
        return TensorViews(self.own[idx], self.others[idx], self.others_mask[idx], w)


def tensor_views(views, device='cpu') -> TensorViews:
    """Turn ``rl_env.Views`` (NumPy) into :class:`TensorViews` on ``device``."""
    def f32(x):
        return torch.as_tensor(np.asarray(x), dtype=torch.float32, device=device)

    obstacles = f32(views.obstacles)
    mask = torch.ones(obstacles.shape[:2], dtype=torch.bool, device=device)
    return TensorViews(f32(views.own), f32(views.others),
                       torch.as_tensor(np.asarray(views.others_mask), dtype=torch.bool,
                                       device=device),
                       World(f32(views.goal), obstacles, f32(views.obstacle_radii), mask))


def cat_views(parts: list) -> TensorViews:
    """Concatenate :class:`TensorViews` along the batch."""
    world = World(*(torch.cat([p.world[i] for p in parts]) for i in range(4)))
    return TensorViews(torch.cat([p.own for p in parts]), torch.cat([p.others for p in parts]),
                       torch.cat([p.others_mask for p in parts]), world)


def local_graph(dyn: GnnDynamics, tv: TensorViews) -> Graph:
    """Return the one-receiver graphs of the views."""
    return build_local_graph(dyn.features, tv.own, tv.others, tv.others_mask, tv.world)


def gnn_embedding(dyn: GnnDynamics, graph: Graph) -> torch.Tensor:
    """Return the node decoder's input ``[x_i, psi(sum e_ij)]`` (B, N, F_node + H).

    ``dyn.net.node(gnn_embedding(dyn, g))`` is the network's output for ``g``
    (:meth:`swarm_gnn_controller.model.SwarmNet.embed`).
    """
    return dyn.net.embed(*dyn.normalized(graph))


def freeze(dyn: GnnDynamics, kinds) -> list:
    """Lock the message functions of the edge ``kinds``; return the trainable parameters."""
    for kind in kinds:
        if kind not in EDGE_KINDS:
            raise ValueError(f'frozen: unknown edge kind {kind!r} '
                             f'(kinds: {", ".join(EDGE_KINDS)})')
        for p in dyn.net.messages[kind].parameters():
            p.requires_grad_(False)
    return [p for p in dyn.parameters() if p.requires_grad]


class GaussianPolicy(nn.Module):
    """``N(v + delta_v, exp(log_std)^2)`` per drone around a :class:`GnnDynamics`."""

    def __init__(self, dynamics: GnnDynamics, log_std_init: float, frozen=('goal',)):
        super().__init__()
        self.dynamics = dynamics
        d = dynamics.features.dim
        self.log_std = nn.Parameter(torch.full((d,), float(log_std_init)))
        for p in dynamics.parameters():
            p.requires_grad_(True)
        self.trainable = freeze(dynamics, frozen) + [self.log_std]

    def mean(self, tv: TensorViews) -> torch.Tensor:
        """Return the GNN's setpoint (B, d) [m/s], as ``GnnPolicy.command`` computes it."""
        d = self.dynamics.features.dim
        delta = self.dynamics.local_delta(tv.own, tv.others, tv.others_mask, tv.world)
        return tv.own[:, d:] + delta[:, d:]

    def distribution(self, tv: TensorViews) -> torch.distributions.Normal:
        """Return the action distribution (B, d)."""
        mu = self.mean(tv)
        return torch.distributions.Normal(mu, self.log_std.exp().expand_as(mu))


# -- critic ----------------------------------------------------------------------------------

def critic_scalars(tv: TensorViews, time_fraction) -> torch.Tensor:
    """Return (B, 4): goal distance, obstacle clearance, nearest drone distance [m], time."""
    p = tv.own[:, :2]
    d_goal = torch.linalg.vector_norm(tv.world.goal - p, dim=-1)
    far = torch.full_like(d_goal, 5.0)
    if tv.world.obstacles.shape[1]:
        gap = torch.linalg.vector_norm(tv.world.obstacles - p[:, None], dim=-1) \
            - tv.world.obstacle_radii
        clearance = gap.min(dim=1).values.clamp_max(5.0)
    else:
        clearance = far
    if tv.others.shape[1]:
        dist = torch.linalg.vector_norm(tv.others[..., :2] - p[:, None], dim=-1)
        nearest = torch.where(tv.others_mask, dist, 5.0).min(dim=1).values.clamp_max(5.0)
    else:
        nearest = far
    t = torch.as_tensor(time_fraction, dtype=p.dtype, device=p.device).expand_as(d_goal)
    return torch.stack([d_goal, clearance, nearest, t], dim=-1)


class Critic(nn.Module):
    """Value of a drone's true local view: an MLP on a frozen GNN embedding plus scalars.

    ``encoder`` is a frozen copy of the initial GNN; the returned value is in units of
    ``value_scale`` (returns are divided by it for training).
    """

    def __init__(self, encoder: GnnDynamics, hidden=(128, 128), value_scale: float = 10.0):
        super().__init__()
        self.encoder = deepcopy(encoder).eval()
        for p in self.encoder.parameters():
            p.requires_grad_(False)
        cfg = self.encoder.net.cfg
        width = cfg.edge_hidden[-1] * (2 if cfg.aggregation == 'sum_mean' else 1)
        agg = cfg.aggregate_hidden[-1] if cfg.aggregate_hidden else width
        self.in_size = cfg.node_in + agg + CRITIC_SCALARS
        self.in_norm = Normalizer(self.in_size)
        self.head = mlp((self.in_size, *hidden, 1), final_activation=False)
        self.value_scale = float(value_scale)

    @torch.no_grad()
    def features(self, tv: TensorViews, time_fraction) -> torch.Tensor:
        """Return the critic's inputs (B, in_size) for true views at ``time_fraction``."""
        emb = gnn_embedding(self.encoder, local_graph(self.encoder, tv))[:, 0]
        return torch.cat([emb, critic_scalars(tv, time_fraction)], dim=-1)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """Return values (B,) [reward units] of critic inputs."""
        return self.head(self.in_norm(features))[:, 0] * self.value_scale


# -- losses ----------------------------------------------------------------------------------

def clipped_surrogate(logp: torch.Tensor, logp_old: torch.Tensor, advantage: torch.Tensor,
                      clip: float) -> torch.Tensor:
    """Return the loss ``-mean(L)`` of Eq. 4.3 over samples (B,)."""
    ratio = torch.exp(logp - logp_old)
    clipped = torch.clamp(ratio, 1.0 - clip, 1.0 + clip)
    return -torch.minimum(ratio * advantage, clipped * advantage).mean()


def gae(reward: np.ndarray, value: np.ndarray, valid: np.ndarray, gamma: float,
        lam: float) -> tuple:
    """Return (advantages, returns), (T, B), of per-row episodes.

    ``reward``, ``value`` and ``valid`` are (T, B); row b's episode runs while ``valid``; the
    step after its last valid one is terminal (value 0).
    """
    t_len = reward.shape[0]
    adv = np.zeros_like(reward, dtype=float)
    last = np.zeros(reward.shape[1])
    for t in reversed(range(t_len)):
        nxt_valid = valid[t + 1] if t + 1 < t_len else np.zeros(reward.shape[1], bool)
        nxt_value = value[t + 1] if t + 1 < t_len else 0.0
        delta = reward[t] + gamma * nxt_value * nxt_valid - value[t]
        last = delta + gamma * lam * nxt_valid * last
        adv[t] = last * valid[t]
    return adv, (adv + value) * valid


def expert_loss(mean: torch.Tensor, expert: torch.Tensor) -> torch.Tensor:
    """Return mean |mu - a_expert|^2 / BC_SCALE^2 over samples (B, d)."""
    return ((mean - expert) ** 2).sum(-1).mean() / BC_SCALE ** 2


class DemoLoss:
    """Single-step imitation loss (Eq. 3.1 / 3.2) on random windows of demonstrations."""

    def __init__(self, data, batch_size: int, noise_sigma: float, seed: int):
        from swarm_gnn_controller.training.data import persistence_mse

        self.data = data
        self.batch_size = int(batch_size)
        self.noise_sigma = float(noise_sigma)
        self.ref = persistence_mse(data)
        self.rng = np.random.default_rng(seed)
        self.gen = torch.Generator(device=data.boids.device).manual_seed(seed)

    def __call__(self, dyn: GnnDynamics) -> torch.Tensor:
        """Return the normalised single-step error of ``dyn`` on one random batch."""
        from swarm_gnn_controller.training.data import windows
        from swarm_gnn_controller.training.train import masked_mse

        device = self.data.boids.device
        traj = torch.from_numpy(self.rng.integers(0, len(self.data), self.batch_size))
        start = torch.from_numpy(self.rng.integers(0, self.data.boids.shape[1] - 1,
                                                   self.batch_size))
        states, mask, world = windows(self.data, traj.to(device), start.to(device), 1)
        pred = dyn.rollout(states[:, 0], mask, world, 1, self.noise_sigma, self.gen)
        return masked_mse(pred, states[:, 1:], mask) / self.ref


# -- rollouts and updates ---------------------------------------------------------------------

@dataclass
class Batch:
    """Flat samples of one set of rollouts (valid steps only, tick-major)."""

    views: TensorViews
    action: torch.Tensor        # (S, 2)
    logp: torch.Tensor          # (S,)
    critic_in: torch.Tensor     # (S, F)
    advantage: torch.Tensor     # (S,)
    returns: torch.Tensor       # (S,)
    expert: Optional[torch.Tensor]  # (S, 2) expert setpoints for the true states, or None

    def __len__(self) -> int:
        return self.action.shape[0]


def collect(env, policy: GaussianPolicy, critic: Critic, seeds, gamma: float, lam: float,
            generator: torch.Generator, expert=None, deterministic: bool = False) -> tuple:
    """Fly ``env.n_envs`` episodes; return (Batch, per-episode stats list).

    ``expert`` (optional) has the ``command`` signature; its setpoints for the true views of
    the visited states are stored for the behaviour-cloning term. ``deterministic`` flies the
    mean (for evaluation).
    """
    device = policy.log_std.device
    n = env.n_drones
    obs, truth, r0 = env.reset(seeds)
    e_count = env.n_envs
    b_all = e_count * n
    ep_reward = r0.mean(axis=1)
    reached = np.zeros((e_count, n), bool)
    length = np.zeros(e_count, int)
    collided = np.zeros(e_count, bool)
    views, actions, logps, crit, experts = [], [], [], [], []
    rewards, values, valid = [], [], []
    std = policy.log_std.detach().exp()
    tol = env.scenario.goal_tolerance
    while env.active.any():
        rows = np.repeat(env.active, n)
        tv = tensor_views(obs, device).index(torch.from_numpy(rows).to(device))
        tt = tensor_views(truth, device).index(torch.from_numpy(rows).to(device))
        with torch.no_grad():
            mu = policy.mean(tv)
            a = mu if deterministic else mu + std * torch.randn(
                mu.shape, generator=generator, device=device)
            logp = torch.distributions.Normal(mu, std.expand_as(mu)).log_prob(a).sum(-1)
            feats = critic.features(tt, env.time_fraction())
            v = critic(feats)
        if expert is not None:
            experts.append(np.asarray(expert.command(**{
                k: np.asarray(x)[rows] for k, x in truth.kwargs().items()}), dtype=np.float32))
        full_action = np.zeros((b_all, 2))
        full_action[rows] = a.cpu().numpy()
        res = env.step(full_action.reshape(e_count, n, 2))
        views.append(tv)
        actions.append(a)
        logps.append(logp)
        crit.append(feats)
        r_full = res.reward.reshape(-1)
        v_full = np.zeros(b_all)
        v_full[rows] = v.cpu().numpy()
        rewards.append(r_full)
        values.append(v_full)
        valid.append(rows)
        ep_reward += res.reward.mean(axis=1)
        length += res.active
        collided |= res.collided
        d_goal = np.linalg.norm(res.truth.own[:, :2] - res.truth.goal, axis=1).reshape(e_count, n)
        reached |= (d_goal <= tol) & res.active[:, None]
        obs, truth = res.obs, res.truth
    adv, ret = gae(np.array(rewards), np.array(values), np.array(valid), gamma, lam)
    mask = np.array(valid).reshape(-1)

    def flat(x):
        return torch.as_tensor(x.reshape(-1)[mask], dtype=torch.float32, device=device)

    batch = Batch(
        views=cat_views(views), action=torch.cat(actions), logp=torch.cat(logps),
        critic_in=torch.cat(crit), advantage=flat(adv), returns=flat(ret),
        expert=(torch.as_tensor(np.concatenate(experts), device=device)
                if expert is not None else None))
    stats = [{'seed': int(s), 'reward': float(ep_reward[e]), 'ticks': int(length[e]),
              'collided': bool(collided[e]), 'drones_reached_goal': int(reached[e].sum())}
             for e, s in enumerate(seeds)]
    return batch, stats


@dataclass
class UpdateConfig:
    """Hyper-parameters of one PPO (or joint) update."""

    clip: float = 0.2
    epochs: int = 4
    minibatch: int = 1024
    max_grad_norm: float = 0.5
    entropy_coef: float = 0.0
    bc_demo: float = 0.0      # weight c_demo of the demonstration term
    bc_expert: float = 0.0    # weight c_expert of the visited-state expert term


def _minibatches(n: int, size: int, generator: torch.Generator) -> list:
    perm = torch.randperm(n, generator=generator)
    return [perm[i:i + size] for i in range(0, n, size)]


def value_update(critic: Critic, batch: Batch, opt: torch.optim.Optimizer, epochs: int,
                 minibatch: int, generator: torch.Generator) -> float:
    """Fit the critic head to the batch's returns; return the last epoch's mean loss."""
    loss_sum, count = 0.0, 0
    for _ in range(epochs):
        loss_sum, count = 0.0, 0
        for idx in _minibatches(len(batch), minibatch, generator):
            idx = idx.to(batch.returns.device)
            pred = critic(batch.critic_in[idx]) / critic.value_scale
            loss = ((pred - batch.returns[idx] / critic.value_scale) ** 2).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            loss_sum += float(loss.detach())
            count += 1
    return loss_sum / max(count, 1)


def policy_update(policy: GaussianPolicy, critic: Critic, batch: Batch, cfg: UpdateConfig,
                  actor_opt: torch.optim.Optimizer, critic_opt: torch.optim.Optimizer,
                  bc_weight: float, generator: torch.Generator,
                  demos: Optional[DemoLoss] = None) -> dict:
    """One PPO update (Eq. 4.3) plus ``bc_weight`` times the behaviour-cloning terms."""
    adv = batch.advantage
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    sums = {'ppo': 0.0, 'bc_demo': 0.0, 'bc_expert': 0.0, 'value': 0.0, 'clip_fraction': 0.0}
    count = 0
    use_expert = bc_weight > 0 and cfg.bc_expert > 0 and batch.expert is not None
    use_demo = bc_weight > 0 and cfg.bc_demo > 0 and demos is not None
    for _ in range(cfg.epochs):
        for idx in _minibatches(len(batch), cfg.minibatch, generator):
            idx = idx.to(adv.device)
            tv = batch.views.index(idx)
            dist = policy.distribution(tv)
            logp = dist.log_prob(batch.action[idx]).sum(-1)
            loss_ppo = clipped_surrogate(logp, batch.logp[idx], adv[idx], cfg.clip)
            loss = loss_ppo - cfg.entropy_coef * dist.entropy().sum(-1).mean()
            if use_expert:
                loss_e = expert_loss(dist.mean, batch.expert[idx])
                loss = loss + bc_weight * cfg.bc_expert * loss_e
                sums['bc_expert'] += float(loss_e.detach())
            if use_demo:
                loss_d = demos(policy.dynamics)
                loss = loss + bc_weight * cfg.bc_demo * loss_d
                sums['bc_demo'] += float(loss_d.detach())
            actor_opt.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.max_grad_norm > 0:
                torch.nn.utils.clip_grad_norm_(policy.trainable, cfg.max_grad_norm)
            actor_opt.step()
            pred = critic(batch.critic_in[idx]) / critic.value_scale
            loss_v = ((pred - batch.returns[idx] / critic.value_scale) ** 2).mean()
            critic_opt.zero_grad(set_to_none=True)
            loss_v.backward()
            critic_opt.step()
            with torch.no_grad():
                ratio = torch.exp(logp.detach() - batch.logp[idx])
                sums['clip_fraction'] += float(((ratio - 1).abs() > cfg.clip).float().mean())
            sums['ppo'] += float(loss_ppo.detach())
            sums['value'] += float(loss_v.detach())
            count += 1
    return {k: v / max(count, 1) for k, v in sums.items()}


def anneal(start: float, end: float, progress: float, schedule: str = 'linear') -> float:
    """Return the weight at ``progress`` in [0, 1]: linear or cosine from start to end."""
    progress = min(max(progress, 0.0), 1.0)
    if schedule == 'cosine':
        progress = 0.5 * (1.0 - math.cos(math.pi * progress))
    elif schedule != 'linear':
        raise ValueError(f"anneal schedule must be 'linear' or 'cosine', got {schedule!r}")
    return start + (end - start) * progress
