"""Reinforcement learning after imitation (thesis Chapter 4.3.1) and the joint objective (Ch. 5).

    ros2 run swarm_gnn_controller train_rl --init gnn_noise --objective ppo --out gnn_ppo.pt
    ros2 run swarm_gnn_controller train_rl --init gnn_noise --objective joint --out gnn_joint.pt

Fine-tunes an imitation-trained checkpoint on real rollouts of the in-process runner's cores
(PyBullet physics, per-drone PID and noise channels; ``rl_env.SwarmEnv``) under perception noise:
first the value function alone with the policy frozen, then PPO (Eq. 4.3) with the goal -> boid
message function locked, or PPO plus behaviour cloning on the Boids demonstrations and on the
expert's action for the visited states, annealed (``--objective joint``). Writes an ordinary
controller checkpoint (atomically, at the end), ``<stem>_report.json``, ``<stem>_curve.csv``
(reward per episode) and ``<stem>_curve.png``. ``--plot REPORT ... --out PNG`` only draws the
reward curves of finished runs in one figure.
"""

import argparse
from dataclasses import asdict, dataclass, field
import json
import os
from pathlib import Path
import sys
import tempfile
import time
from typing import Optional

import numpy as np
import torch
from tqdm import tqdm

from swarm_gnn_controller.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from swarm_gnn_controller.training.ppo import (
    anneal,
    collect,
    Critic,
    DemoLoss,
    GaussianPolicy,
    policy_update,
    UpdateConfig,
    value_update,
)
from swarm_gnn_controller.training.train import config_values, resolve_device


OBJECTIVES = ('ppo', 'joint')
TRAIN_SEED_BASE = 1_000    # training episode j of seed s uses relay seed base + s * 1e5 + j
EVAL_SEED_BASE = 500_000   # evaluation episodes (the noise sweep uses seeds 0 .. trials - 1)


@dataclass
class RLConfig:
    """Everything a run depends on (defaults, then a YAML file, then command-line flags)."""

    init: str = 'gnn_noise'
    objective: str = 'ppo'
    out: str = ''
    device: str = 'auto'
    threads: int = 1
    seed: int = 0
    progress: bool = True
    # Environment: the scenario flown, the training perception noise [m, m/s] of every relay.
    scenario: str = 'deployment'
    noise_sigma: float = 0.7
    n_envs: int = 16               # episodes per rollout batch (one update each)
    end_on_collision: bool = True  # an episode ends at its first contact (else at the timeout)
    episodes: int = 1600           # training episodes after the value pre-training
    # Value pre-training with the policy frozen (Monte-Carlo returns).
    pretrain_episodes: int = 160
    pretrain_lr: float = 1.0e-3
    pretrain_epochs: int = 10
    # PPO (the thesis code's facts: clip 0.2, discount 0.95, lr 1e-6 / 1e-5, log-std -5).
    clip: float = 0.2
    gamma: float = 0.95
    gae_lambda: float = 0.95
    actor_lr: float = 1.0e-6
    critic_lr: float = 1.0e-5
    log_std_init: float = -5.0
    epochs: int = 4
    minibatch: int = 1024
    max_grad_norm: float = 0.5
    entropy_coef: float = 0.0
    frozen: list = field(default_factory=lambda: ['goal'])
    critic_hidden: list = field(default_factory=lambda: [128, 128])
    value_scale: float = 10.0
    # Joint objective: weights of the two behaviour-cloning terms, annealed factor on both.
    bc_demo: float = 0.0
    bc_expert: float = 0.0
    bc_weight_start: float = 1.0
    bc_weight_end: float = 0.2
    bc_schedule: str = 'linear'
    demos: str = ''                # demonstration .npz; empty: generate them in memory
    demo_trajectories: int = 2048  # generated set (seed 1 is gnn_noise's training data)
    demo_steps: int = 35
    demo_seed: int = 1
    demo_noise_sigma: float = 0.1  # input noise of the demonstration term (gnn_noise's)
    demo_batch: int = 256
    expert: str = 'default'        # Boids preset of the expert for the visited states
    # Deterministic evaluation (the policy's mean) before and after training.
    eval_episodes: int = 32

    @classmethod
    def from_sources(cls, yaml_path: Optional[str], overrides: dict) -> 'RLConfig':
        """Return defaults, updated by a YAML file, updated by explicit overrides."""
        cfg = cls(**config_values(cls, yaml_path, overrides))
        cfg.validate()
        return cfg

    def validate(self) -> None:
        """Raise ValueError (one line) for an unusable configuration."""
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}, "
                             f'got {self.objective!r}')
        if not self.out:
            raise ValueError('--out is required')
        for name in ('n_envs', 'episodes', 'epochs', 'minibatch', 'threads'):
            if getattr(self, name) < 1:
                raise ValueError(f'{name} must be >= 1, got {getattr(self, name)}')
        for name in ('pretrain_episodes', 'eval_episodes', 'pretrain_epochs'):
            if getattr(self, name) < 0:
                raise ValueError(f'{name} must be >= 0, got {getattr(self, name)}')
        if not self.noise_sigma >= 0:
            raise ValueError(f'noise_sigma must be >= 0, got {self.noise_sigma}')
        if not 0 < self.clip < 1 or not 0 < self.gamma <= 1 or not 0 <= self.gae_lambda <= 1:
            raise ValueError('need 0 < clip < 1, 0 < gamma <= 1, 0 <= gae_lambda <= 1')
        if self.objective == 'joint' and self.bc_demo <= 0 and self.bc_expert <= 0:
            raise ValueError('objective joint needs bc_demo > 0 or bc_expert > 0')
        if self.bc_schedule not in ('linear', 'cosine'):
            raise ValueError(f"bc_schedule must be 'linear' or 'cosine', got "
                             f'{self.bc_schedule!r}')


def _demonstrations(cfg: RLConfig, device):
    """Return the demonstrations of the BC term as ``data.SwarmData`` on ``device``."""
    from swarm_gnn_controller.training.data import load_npz

    if cfg.demos:
        return load_npz(cfg.demos).to(device)
    from boids_expert import dataset
    from boids_expert.generate import generate, load_config, preset_path

    demos = generate(cfg.demo_trajectories, cfg.demo_steps, cfg.demo_seed,
                     load_config(preset_path('default')))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'demos.npz'
        dataset.save(path, demos)
        return load_npz(str(path)).to(device)


def _expert(cfg: RLConfig):
    from boids_expert.policy import make_policy

    return make_policy(cfg.expert)


def _summarise(stats: list) -> dict:
    if not stats:
        return {}
    reward = np.array([s['reward'] for s in stats])
    return {'episodes': len(stats), 'reward_mean': float(reward.mean()),
            'reward_std': float(reward.std()),
            'collided_fraction': float(np.mean([s['collided'] for s in stats])),
            'ticks_mean': float(np.mean([s['ticks'] for s in stats])),
            'drones_reached_goal_mean': float(np.mean([s['drones_reached_goal']
                                                       for s in stats]))}


def evaluate_policy(env, policy, critic, n_episodes: int, generator) -> list:
    """Fly ``n_episodes`` with the policy's mean on evaluation seeds; return episode stats."""
    stats = []
    for lo in range(0, n_episodes, env.n_envs):
        seeds = EVAL_SEED_BASE + lo + np.arange(env.n_envs)
        _, batch_stats = collect(env, policy, critic, seeds, 1.0, 1.0, generator,
                                 deterministic=True)
        stats += batch_stats[:n_episodes - lo]
    return stats


def train(cfg: RLConfig) -> dict:
    """Run the fine-tuning described by ``cfg``; write checkpoint, report and curve."""
    from swarm_gnn_controller.training.rl_env import SwarmEnv
    from swarm_sim.core.noise import NoiseParams
    from swarm_sim.core.resources import scenario_path
    from swarm_sim.core.scenario import load_scenario

    t_start = time.perf_counter()
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    device = resolve_device(cfg.device)
    init = load_checkpoint(cfg.init, device=device)
    scenario = load_scenario(scenario_path(cfg.scenario))
    gen = torch.Generator(device=device).manual_seed(cfg.seed)
    cpu_gen = torch.Generator().manual_seed(cfg.seed + 1)
    joint = cfg.objective == 'joint'

    policy = GaussianPolicy(init.dynamics, cfg.log_std_init, cfg.frozen).to(device)
    critic = Critic(init.dynamics, cfg.critic_hidden, cfg.value_scale).to(device)
    actor_opt = torch.optim.Adam(policy.trainable, lr=cfg.actor_lr)
    critic_opt = torch.optim.Adam(critic.head.parameters(), lr=cfg.critic_lr)
    pre_opt = torch.optim.Adam(critic.head.parameters(), lr=cfg.pretrain_lr)
    ucfg = UpdateConfig(clip=cfg.clip, epochs=cfg.epochs, minibatch=cfg.minibatch,
                        max_grad_norm=cfg.max_grad_norm, entropy_coef=cfg.entropy_coef,
                        bc_demo=cfg.bc_demo if joint else 0.0,
                        bc_expert=cfg.bc_expert if joint else 0.0)
    demos = (DemoLoss(_demonstrations(cfg, device), cfg.demo_batch, cfg.demo_noise_sigma,
                      cfg.seed) if ucfg.bc_demo > 0 else None)
    expert = _expert(cfg) if ucfg.bc_expert > 0 else None
    goal_before = {k: v.detach().clone() for k, v in
                   policy.dynamics.net.messages['goal'].state_dict().items()}

    env = SwarmEnv(scenario, cfg.n_envs, NoiseParams.uniform_sigma(cfg.noise_sigma),
                   end_on_collision=cfg.end_on_collision)
    n_pre = -(-cfg.pretrain_episodes // cfg.n_envs)
    n_train = -(-cfg.episodes // cfg.n_envs)
    total = (n_pre + n_train) * cfg.n_envs + 2 * cfg.eval_episodes
    bar = tqdm(total=total, disable=not cfg.progress, file=sys.stderr, mininterval=2.0,
               dynamic_ncols=True, unit='ep')
    history, updates = [], []
    seed_base = TRAIN_SEED_BASE + cfg.seed * 100_000
    episode = 0
    try:
        start_eval = evaluate_policy(env, policy, critic, cfg.eval_episodes, gen)
        bar.update(cfg.eval_episodes)
        t_loop = time.perf_counter()
        for it in range(n_pre + n_train):
            pre = it < n_pre
            seeds = seed_base + episode + np.arange(cfg.n_envs)
            progress = (it - n_pre) / max(n_train - 1, 1)
            bc_weight = (anneal(cfg.bc_weight_start, cfg.bc_weight_end, progress,
                                cfg.bc_schedule) if joint and not pre else 0.0)
            batch, stats = collect(env, policy, critic, seeds, cfg.gamma,
                                   1.0 if pre else cfg.gae_lambda, gen,
                                   expert=None if pre else expert)
            if it == 0:
                critic.in_norm.fit(batch.critic_in, torch.ones(len(batch), dtype=torch.bool,
                                                               device=device))
            if pre:
                row = {'value_loss': value_update(critic, batch, pre_opt, cfg.pretrain_epochs,
                                                  cfg.minibatch, cpu_gen)}
            else:
                row = policy_update(policy, critic, batch, ucfg, actor_opt, critic_opt,
                                    bc_weight, cpu_gen, demos)
            row.update({'iteration': it, 'phase': 'pretrain' if pre else 'train',
                        'bc_weight': bc_weight, 'samples': len(batch),
                        'log_std': policy.log_std.detach().cpu().tolist(),
                        'time_s': time.perf_counter() - t_loop, **_summarise(stats)})
            updates.append(row)
            for s in stats:
                history.append({'episode': episode, 'phase': row['phase'], 'iteration': it,
                                'bc_weight': bc_weight, **s})
                episode += 1
            bar.update(len(stats))
            bar.set_postfix(phase=row['phase'], reward=f"{row['reward_mean']:.1f}",
                            coll=f"{row['collided_fraction']:.2f}")
            if not cfg.progress and (it % 10 == 0 or it == n_pre + n_train - 1):
                print(f"train_rl: iteration {it} ({row['phase']}): reward "
                      f"{row['reward_mean']:.2f}, collided {row['collided_fraction']:.2f}, "
                      f"{row['time_s']:.0f} s", file=sys.stderr, flush=True)
        train_time = time.perf_counter() - t_loop
        final_eval = evaluate_policy(env, policy, critic, cfg.eval_episodes, gen)
        bar.update(cfg.eval_episodes)
    finally:
        bar.close()
        env.close()

    goal_after = policy.dynamics.net.messages['goal'].state_dict()
    goal_locked = all(torch.equal(goal_before[k], goal_after[k]) for k in goal_before)
    train_rows = [h for h in history if h['phase'] == 'train']
    tenth = max(len(train_rows) // 10, 1)
    metrics = {
        'train_time_s': train_time,
        'episodes': {'pretrain': n_pre * cfg.n_envs, 'train': n_train * cfg.n_envs},
        'eval_start': _summarise(start_eval), 'eval_final': _summarise(final_eval),
        'pretrain': _summarise([h for h in history if h['phase'] == 'pretrain']),
        'train_first_tenth': _summarise(train_rows[:tenth]),
        'train_last_tenth': _summarise(train_rows[-tenth:]),
        'goal_edge_function_unchanged': goal_locked,
        'log_std_final': policy.log_std.detach().cpu().tolist(),
    }
    config = asdict(cfg)
    data = {**init.data, 'rl_init': init.source, 'rl_objective': cfg.objective}
    out = Path(cfg.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    stem = out.with_suffix('')
    report = {'checkpoint': str(out), 'config': config, 'device': str(device),
              'init': init.source, 'metrics': metrics, 'updates': updates, 'history': history,
              'total_time_s': time.perf_counter() - t_start}
    _write_atomic(out, lambda p: save_checkpoint(
        p, policy.dynamics, init.dt, train_config={**config, 'init_train_config':
                                                    init.train_config},
        metrics=metrics, data=data))
    _write_atomic(Path(f'{stem}_report.json'),
                  lambda p: Path(p).write_text(json.dumps(report, indent=2) + '\n'))
    _write_atomic(Path(f'{stem}_curve.csv'), lambda p: write_curve_csv(history, p))
    _write_atomic(Path(f'{stem}_curve.png'), lambda p: plot_curves(
        [report], p, title=f'{out.stem}: reward per episode (noise {cfg.noise_sigma:g})'))
    return report


def _write_atomic(path: Path, write) -> None:
    """Call ``write(tmp)`` on a temporary file next to ``path``, then rename it over ``path``."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f'.{path.name}.', suffix=path.suffix)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes the file private; keep it readable
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


CURVE_FIELDS = ('episode', 'phase', 'iteration', 'seed', 'reward', 'ticks', 'collided',
                'drones_reached_goal', 'bc_weight')


def write_curve_csv(history: list, path) -> None:
    """Write one row per training episode."""
    import csv

    with open(path, 'w', newline='') as f:
        writer = csv.DictWriter(f, fieldnames=CURVE_FIELDS, extrasaction='ignore')
        writer.writeheader()
        writer.writerows(history)


def _rolling(values: np.ndarray, window: int) -> np.ndarray:
    kernel = np.ones(window)
    return np.convolve(values, kernel, 'valid') / window


def plot_curves(reports: list, path, title: str = '', window: int = 64) -> None:
    """Plot reward per training episode of each report; the first one's start as a line."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    colours = plt.rcParams['axes.prop_cycle'].by_key()['color']
    for k, report in enumerate(reports):
        rows = [h for h in report['history'] if h['phase'] == 'train']
        if not rows:
            continue
        ep = np.arange(len(rows))
        reward = np.array([h['reward'] for h in rows])
        coll = np.array([float(h['collided']) for h in rows])
        w = min(window, len(rows))
        label = f"{Path(report['checkpoint']).stem} ({report['config']['objective']})"
        c = colours[k % len(colours)]
        axes[0].plot(ep, reward, '.', ms=2, alpha=0.25, color=c)
        axes[0].plot(ep[w - 1:], _rolling(reward, w), color=c, label=f'{label}, mean of {w}')
        axes[1].plot(ep[w - 1:], _rolling(coll, w), color=c, label=label)
    if reports:
        start = reports[0]['metrics']['eval_start']
        init = Path(reports[0]['init']).stem
        if start:
            axes[0].axhline(start['reward_mean'], color='k', ls='--',
                            label=f'{init} (imitation only), start')
            axes[1].axhline(start['collided_fraction'], color='k', ls='--', label=init)
        pre = reports[0]['metrics'].get('pretrain') or {}
        if pre:
            axes[0].axhline(pre['reward_mean'], color='grey', ls=':',
                            label=f'{init} during value pre-training')
    axes[0].set_ylabel('episode reward (Eq. 4.2, / N; ends at a contact)')
    axes[1].set_ylabel('episodes ending in a contact')
    for ax in axes:
        ax.set_xlabel('training episode (after value pre-training)')
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90, format='png')
    plt.close(fig)


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser (unset flags leave YAML/defaults untouched)."""
    p = argparse.ArgumentParser(prog='train_rl', description=__doc__.split('\n\n')[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=__doc__.split('\n\n', 1)[1])
    p.add_argument('--init', type=str, default=None,
                   help='imitation checkpoint to start from: shipped name or path '
                        '(default gnn_noise)')
    p.add_argument('--objective', choices=OBJECTIVES, default=None,
                   help='ppo: Eq. 4.3 alone (thesis Ch. 4.3.1); joint: PPO + annealed '
                        'behaviour cloning (Ch. 5)')
    p.add_argument('--out', type=str, default=None, help='checkpoint to write (.pt)')
    p.add_argument('--config', type=str, default=None,
                   help='YAML with RLConfig fields (config/train_rl_ppo.yaml, '
                        'train_rl_joint.yaml)')
    p.add_argument('--episodes', '--budget', dest='episodes', type=int, default=None,
                   help='training episodes after the value pre-training (default 1600)')
    p.add_argument('--pretrain-episodes', type=int, default=None,
                   help='value pre-training episodes, policy frozen (default 160)')
    p.add_argument('--n-envs', type=int, default=None, help='episodes per update (default 16)')
    p.add_argument('--end-on-collision', action=argparse.BooleanOptionalAction, default=None,
                   help='end an episode at its first contact (default) or fly to the timeout')
    p.add_argument('--noise-sigma', type=float, default=None,
                   help='training perception noise [m, m/s] (default 0.7)')
    p.add_argument('--eval-episodes', type=int, default=None,
                   help='deterministic evaluation episodes before and after (default 32)')
    p.add_argument('--seed', type=int, default=None, help='seed (default 0)')
    p.add_argument('--device', choices=['auto', 'cpu', 'cuda'], default=None,
                   help='auto: CUDA when available')
    p.add_argument('--threads', type=int, default=None, help='CPU threads for torch (default 1)')
    p.add_argument('--no-progress', dest='progress', action='store_false', default=None,
                   help='no progress bar (a line every 10 updates instead)')
    p.add_argument('--plot', nargs='+', metavar='REPORT', default=None,
                   help='only draw the reward curves of these *_report.json into --out (PNG)')
    return p


def main(argv=None) -> int:
    """Entry point of ``ros2 run swarm_gnn_controller train_rl``."""
    args = vars(build_parser().parse_args(argv))
    plot = args.pop('plot')
    if plot:
        try:
            if not args['out']:
                raise ValueError('--plot needs --out PNG')
            reports = [json.loads(Path(r).read_text()) for r in plot]
            _write_atomic(Path(args['out']), lambda p: plot_curves(
                reports, p, title='Reward per episode during RL fine-tuning'))
        except (ValueError, OSError, KeyError) as exc:
            print(f'train_rl: {exc}', file=sys.stderr)
            return 1
        print(json.dumps({'figure': args['out']}))
        return 0
    yaml_path = args.pop('config')
    try:
        cfg = RLConfig.from_sources(yaml_path, args)
        report = train(cfg)
    except (ValueError, OSError, CheckpointError, ImportError) as exc:
        print(f'train_rl: {" ".join(str(exc).split())}', file=sys.stderr)
        return 1
    m = report['metrics']
    print(json.dumps({
        'checkpoint': report['checkpoint'], 'train_time_s': round(m['train_time_s'], 1),
        'eval_start_reward': m['eval_start'].get('reward_mean'),
        'eval_final_reward': m['eval_final'].get('reward_mean'),
        'eval_start_collided': m['eval_start'].get('collided_fraction'),
        'eval_final_collided': m['eval_final'].get('collided_fraction')}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
