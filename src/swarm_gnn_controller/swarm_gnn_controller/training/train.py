"""Imitation training of the swarm GNN on Boids demonstrations (thesis Chapter 3.1, Table 3.1).

    ros2 run swarm_gnn_controller train --data train.npz --out gnn_clean.pt [--config YAML]

Loss: Eq. 3.1 over multi-step autoregressive rollouts (the model's predictions are fed back),
divided by Eq. 3.2 of the training split, so the printed loss is the normalised error. The
default schedule is the curriculum of Table 3.1: horizons 1, 2, 4, 8, 16, 1 for 80, 40, 20, 10,
5, 160 epochs. An epoch draws ``windows_per_trajectory`` random windows (of the stage's horizon)
from every training trajectory, so its cost grows with the horizon, not with the trajectory
length. Optional Gaussian perception noise on the inputs (Chapter 4.3). Writes the checkpoint,
``<stem>_report.json`` and ``<stem>_loss.png`` next to it.
"""

import argparse
from dataclasses import asdict, dataclass, field, fields
import json
import math
from pathlib import Path
import sys
import time
from typing import Optional

import numpy as np
import torch
from tqdm import tqdm
import yaml

from swarm_gnn_controller.checkpoint import save_checkpoint
from swarm_gnn_controller.dynamics import GnnDynamics, model_config_for
from swarm_gnn_controller.graph import FeatureConfig, World
from swarm_gnn_controller.model import count_parameters
from swarm_gnn_controller.training.data import (
    all_starts,
    load_npz,
    persistence_mse,
    split_indices,
    SwarmData,
    windows,
)
from swarm_gnn_controller.training.evaluate import evaluate, rollout_error


TABLE_3_1 = [[1, 80], [2, 40], [4, 20], [8, 10], [16, 5], [1, 160]]


@dataclass
class TrainConfig:
    """Everything a training run depends on (filled from YAML, then command-line flags)."""

    data: str = ''
    out: str = ''
    device: str = 'auto'
    seed: int = 0
    threads: int = 2
    # [horizon, epochs] per curriculum stage (Table 3.1).
    curriculum: list = field(default_factory=lambda: [list(s) for s in TABLE_3_1])
    windows_per_trajectory: int = 1
    batch_size: int = 64
    lr: float = 1e-3
    lr_final: float = 1e-5
    # 'constant', or 'cosine_last_stage': constant, then cosine to lr_final in the last stage.
    lr_schedule: str = 'cosine_last_stage'
    weight_decay: float = 0.0
    grad_clip: float = 1.0
    # Std of Gaussian perception noise on every input but the receiver's own state [m, m/s].
    noise_sigma: float = 0.0
    val_fraction: float = 0.1
    test_fraction: float = 0.1
    # Features (graph.FeatureConfig) [m].
    sensing_radius: float = 1.5
    far_clip: float = 4.0
    # 'delta_state' (predict the change of [p, v]) or 'delta_velocity' (p' = p + dt v').
    output: str = 'delta_velocity'
    heading_frame: bool = False  # goal/obstacle offsets also in the receiver's heading frame
    # 'world', or 'goal': every vector in the receiver's goal frame (rotation-equivariant).
    frame: str = 'world'
    # Network widths (model.ModelConfig).
    edge_hidden: list = field(default_factory=lambda: [128, 128])
    aggregate_hidden: list = field(default_factory=list)
    node_hidden: list = field(default_factory=lambda: [64, 64])
    aggregation: str = 'sum'
    # Rotate every training window by a random angle about the vertical axis (the Boids rules
    # are rotation-equivariant), so every direction to the goal is seen.
    rotate: bool = False
    norm_samples: int = 20000
    eval_horizons: list = field(default_factory=lambda: [1, 8, 16])
    progress: bool = True

    @classmethod
    def from_sources(cls, yaml_path: Optional[str], overrides: dict) -> 'TrainConfig':
        """Return defaults, updated by a YAML file, updated by explicit overrides."""
        cfg = cls(**config_values(cls, yaml_path, overrides))
        cfg.curriculum = [[int(h), int(e)] for h, e in cfg.curriculum]
        if cfg.lr_schedule not in ('constant', 'cosine_last_stage'):
            raise ValueError(f"lr_schedule must be 'constant' or 'cosine_last_stage', got "
                             f'{cfg.lr_schedule!r}')
        if not cfg.curriculum or any(h < 1 or e < 0 for h, e in cfg.curriculum):
            raise ValueError('curriculum needs [horizon >= 1, epochs >= 0] stages')
        return cfg


def config_values(cls, yaml_path: Optional[str], overrides: dict) -> dict:
    """Return the fields of dataclass ``cls`` from a YAML file, then explicit overrides.

    Overrides that are None are left out; raises ValueError naming unknown options.
    """
    values = {}
    if yaml_path:
        with open(yaml_path) as f:
            values.update(yaml.safe_load(f) or {})
    values.update({k: v for k, v in overrides.items() if v is not None})
    unknown = sorted(set(values) - {f.name for f in fields(cls)})
    if unknown:
        raise ValueError(f'unknown option(s): {", ".join(unknown)}')
    return values


def resolve_device(name: str) -> torch.device:
    """Map auto|cpu|cuda to a torch device (auto: CUDA when available)."""
    if name == 'auto':
        name = 'cuda' if torch.cuda.is_available() else 'cpu'
    if name == 'cuda' and not torch.cuda.is_available():
        raise ValueError('--device cuda requested but CUDA is not available')
    return torch.device(name)


def masked_mse(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Return Eq. 3.1: mean squared error over (W, H, N, 2d) where mask (W, N) is True."""
    m = mask[:, None, :, None].to(pred.dtype)
    return ((pred - target) ** 2 * m).sum() / (m.sum() * pred.shape[1] * pred.shape[-1])


def rotate_windows(states: torch.Tensor, world: World, angle: torch.Tensor):
    """Rotate states (W, H, N, 2d) and world (W, ...) by angle (W,) [rad] about the z axis."""
    d = states.shape[-1] // 2
    c, s = torch.cos(angle), torch.sin(angle)

    def rot(v, shape):  # v (..., d) with leading dims matching ``shape`` broadcast of (W,)
        cc, ss = c.view(shape), s.view(shape)
        x, y = v[..., 0], v[..., 1]
        return torch.cat([torch.stack([cc * x - ss * y, ss * x + cc * y], -1), v[..., 2:]], -1)

    w = states.shape[0]
    shape4 = (w, 1, 1)
    states = torch.cat([rot(states[..., :d], shape4), rot(states[..., d:], shape4)], -1)
    world = World(rot(world.goal, (w,)), rot(world.obstacles, (w, 1)), world.obstacle_radii,
                  world.obstacle_mask)
    return states, world


def epoch_batches(n_boids: np.ndarray, per_trajectory: int, steps: int, horizon: int,
                  batch_size: int, rng: np.random.Generator) -> list:
    """Return the batches of one epoch as (trajectory indices, start steps, boid count).

    Every trajectory gives ``per_trajectory`` windows with uniformly random starts; windows are
    grouped by agent count so that each batch carries no padding beyond its own count.
    """
    traj = np.repeat(np.arange(len(n_boids)), per_trajectory)
    traj = traj[rng.permutation(len(traj))]
    start = rng.integers(0, steps - horizon, size=len(traj))
    batches = []
    for n in np.unique(n_boids):
        sel = n_boids[traj] == n
        t, s = traj[sel], start[sel]
        batches += [(t[i:i + batch_size], s[i:i + batch_size], int(n))
                    for i in range(0, len(t), batch_size)]
    return [batches[i] for i in rng.permutation(len(batches))]


def learning_rate(cfg: TrainConfig, stage: int, epoch_in_stage: int) -> float:
    """Return the learning rate of an epoch."""
    last = len(cfg.curriculum) - 1
    if cfg.lr_schedule == 'constant' or stage != last:
        return cfg.lr
    n = max(cfg.curriculum[last][1] - 1, 1)
    c = 0.5 * (1.0 + math.cos(math.pi * epoch_in_stage / n))
    return cfg.lr_final + (cfg.lr - cfg.lr_final) * c


def build_dynamics(cfg: TrainConfig, data: SwarmData, rng: np.random.Generator) -> GnnDynamics:
    """Create the model and fit its normalisation on random states of ``data``."""
    features = FeatureConfig(dim=data.dim, sensing_radius=cfg.sensing_radius,
                             far_clip=cfg.far_clip, output=cfg.output, dt=data.dt,
                             heading_frame=cfg.heading_frame, frame=cfg.frame)
    dyn = GnnDynamics(features, model_config_for(
        features, edge_hidden=cfg.edge_hidden, aggregate_hidden=cfg.aggregate_hidden,
        node_hidden=cfg.node_hidden, aggregation=cfg.aggregation)).to(data.boids.device)
    t_all, s_all = all_starts(data, 1)
    pick = torch.from_numpy(rng.choice(len(t_all), min(cfg.norm_samples, len(t_all)),
                                       replace=False))
    states, mask, world = windows(data, t_all[pick].to(data.boids.device),
                                  s_all[pick].to(data.boids.device), 1)
    dyn.fit_normalization(states[:, 0], mask, world, states[:, 1])
    return dyn


def train(cfg: TrainConfig) -> dict:
    """Run the training described by ``cfg``; write the checkpoint and report; return it."""
    t_start = time.perf_counter()
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    device = resolve_device(cfg.device)
    data = load_npz(cfg.data)
    max_h = max(h for h, _ in cfg.curriculum)
    if data.boids.shape[1] <= max_h:
        raise ValueError(f'trajectories of {data.boids.shape[1]} steps are too short for the '
                         f'curriculum horizon {max_h}')
    train_idx, val_idx, test_idx = split_indices(len(data), cfg.val_fraction, cfg.test_fraction,
                                                 cfg.seed)
    data = data.to(device)
    train_data = data.subset(train_idx.to(device)).trim()
    val_data = data.subset(val_idx.to(device)).trim() if len(val_idx) else None
    test_data = data.subset(test_idx.to(device)) if len(test_idx) else None

    dyn = build_dynamics(cfg, train_data, rng)
    ref = persistence_mse(train_data)
    ref_val = persistence_mse(val_data) if val_data is not None else None
    opt = torch.optim.Adam(dyn.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    gen = torch.Generator(device=device).manual_seed(cfg.seed) if cfg.noise_sigma > 0 else None
    rot_gen = torch.Generator().manual_seed(cfg.seed + 1)

    n_boids = train_data.n_boids.cpu().numpy()
    steps = train_data.boids.shape[1]
    history, stages = [], []
    total_epochs = sum(e for _, e in cfg.curriculum)
    bar = tqdm(total=total_epochs, disable=not cfg.progress, file=sys.stderr, mininterval=2.0,
               dynamic_ncols=True)
    t_loop = time.perf_counter()
    epoch = 0
    for stage, (horizon, n_epochs) in enumerate(cfg.curriculum):
        for ep in range(n_epochs):
            lr = learning_rate(cfg, stage, ep)
            for g in opt.param_groups:
                g['lr'] = lr
            dyn.train()
            loss_sum, n_batches = 0.0, 0
            for traj, start, n in epoch_batches(n_boids, cfg.windows_per_trajectory, steps,
                                                horizon, cfg.batch_size, rng):
                states, mask, world = windows(train_data, torch.from_numpy(traj).to(device),
                                              torch.from_numpy(start).to(device), horizon)
                states, mask = states[:, :, :n], mask[:, :n]  # drop padding of this batch
                if cfg.rotate:
                    angle = torch.rand(states.shape[0], generator=rot_gen) * (2 * math.pi)
                    states, world = rotate_windows(states, world, angle.to(device))
                pred = dyn.rollout(states[:, 0], mask, world, horizon, cfg.noise_sigma, gen)
                loss = masked_mse(pred, states[:, 1:], mask) / ref
                opt.zero_grad(set_to_none=True)
                loss.backward()
                if cfg.grad_clip > 0:
                    torch.nn.utils.clip_grad_norm_(dyn.parameters(), cfg.grad_clip)
                opt.step()
                loss_sum += float(loss.detach())
                n_batches += 1
            dyn.eval()
            val = (rollout_error(dyn, val_data, 1, batch_size=2048) / ref_val
                   if val_data is not None else float('nan'))
            row = {'epoch': epoch, 'stage': stage, 'horizon': horizon, 'lr': lr,
                   'train_loss': loss_sum / max(n_batches, 1), 'val_single_step': val,
                   'time_s': time.perf_counter() - t_loop}
            history.append(row)
            epoch += 1
            bar.update(1)
            bar.set_postfix(h=horizon, loss=f"{row['train_loss']:.4f}", val=f'{val:.4f}')
        stages.append({'epochs': n_epochs, 'horizon': horizon,
                       'train_loss_at_end': history[-1]['train_loss'],
                       'val_single_step_at_end': history[-1]['val_single_step']})
        if not cfg.progress:
            print(f'train: stage {stage} (H={horizon}, {n_epochs} epochs) done after '
                  f"{history[-1]['time_s']:.0f} s: loss {history[-1]['train_loss']:.4f}, "
                  f"val single-step {history[-1]['val_single_step']:.4f}", file=sys.stderr,
                  flush=True)
    bar.close()
    train_time = time.perf_counter() - t_loop

    metrics = {'train_time_s': train_time, 'parameters': count_parameters(dyn),
               'stages': stages, 'persistence_mse_train': ref}
    if val_data is not None:
        metrics['val'] = evaluate(dyn, val_data, cfg.eval_horizons)
    if test_data is not None:
        metrics['test_split'] = evaluate(dyn, test_data, cfg.eval_horizons)
    config = asdict(cfg)
    data_info = {'file': cfg.data, 'seed': data.seed, 'trajectories': len(data),
                 'steps': steps, 'max_boids': int(data.boids.shape[2]), 'dt': data.dt,
                 'agent_counts': sorted(set(data.n_boids.tolist())),
                 'split': {'train': len(train_idx), 'val': len(val_idx), 'test': len(test_idx)},
                 'params': data.params}
    out = Path(cfg.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(out, dyn, data.dt, train_config=config, metrics=metrics, data=data_info)
    report = {
        'checkpoint': str(out), 'config': config, 'device': str(device), 'data': data_info,
        'metrics': metrics, 'normalization': dyn.normalization_stats(), 'history': history,
        'total_time_s': time.perf_counter() - t_start,
    }
    stem = out.with_suffix('')
    with open(f'{stem}_report.json', 'w') as f:
        json.dump(report, f, indent=2)
        f.write('\n')
    plot_history(history, f'{stem}_loss.png', title=out.stem)
    return report


def plot_history(history: list, path: str, title: str = '') -> None:
    """Save the loss curve (train loss and validation single-step error per epoch)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    epochs = [r['epoch'] for r in history]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.semilogy(epochs, [r['train_loss'] for r in history],
                label='train loss (Eq. 3.1 / 3.2 over the stage horizon H)')
    ax.semilogy(epochs, [r['val_single_step'] for r in history],
                label='validation single-step error')
    start = 0
    for r_prev, r in zip(history, history[1:] + [None], strict=True):
        if r is None or r['stage'] != r_prev['stage']:
            end = r_prev['epoch'] + 1
            ax.axvspan(start, end, alpha=0.06 * (1 + r_prev['stage'] % 2), color='grey')
            ax.text((start + end) / 2, 0.99 - 0.05 * (r_prev['stage'] % 2),
                    f"H={r_prev['horizon']}", ha='center', va='top',
                    transform=ax.get_xaxis_transform(), fontsize=8)
            start = end
    ax.set_xlabel('epoch')
    ax.set_ylabel('normalised error')
    ax.set_title(title)
    ax.grid(True, which='both', alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def parse_curriculum(text: str) -> list:
    """Parse ``'1:80,2:40'`` into [[1, 80], [2, 40]]."""
    return [[int(a) for a in item.split(':')] for item in text.split(',') if item]


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser (unset flags leave YAML/defaults untouched)."""
    p = argparse.ArgumentParser(prog='train', description=__doc__.split('\n\n')[0])
    p.add_argument('--data', required=True, help='demonstration .npz (schema 1)')
    p.add_argument('--out', required=True, help='checkpoint to write (.pt)')
    p.add_argument('--config', default=None, help='YAML with TrainConfig fields')
    p.add_argument('--device', choices=['auto', 'cpu', 'cuda'], default=None)
    p.add_argument('--seed', type=int, default=None)
    p.add_argument('--threads', type=int, default=None, help='CPU threads for torch')
    p.add_argument('--noise-sigma', type=float, default=None,
                   help='perception noise on the inputs [m, m/s] (thesis: 0.1)')
    p.add_argument('--curriculum', type=parse_curriculum, default=None,
                   help="stages 'horizon:epochs,...' (default Table 3.1: 1:80,2:40,...,1:160)")
    p.add_argument('--frame', choices=['world', 'goal'], default=None,
                   help="feature frame: world (the thesis's) or goal (rotation-equivariant)")
    p.add_argument('--windows-per-trajectory', type=int, default=None)
    p.add_argument('--batch-size', type=int, default=None)
    p.add_argument('--lr', type=float, default=None)
    p.add_argument('--no-progress', dest='progress', action='store_false', default=None)
    return p


def main(argv=None) -> int:
    """Entry point of ``ros2 run swarm_gnn_controller train``."""
    args = vars(build_parser().parse_args(argv))
    yaml_path = args.pop('config')
    try:
        cfg = TrainConfig.from_sources(yaml_path, args)
        report = train(cfg)
    except (ValueError, OSError) as exc:
        print(f'train: {exc}', file=sys.stderr)
        return 1
    m = report['metrics']
    summary = {'checkpoint': report['checkpoint'], 'train_time_s': round(m['train_time_s'], 1)}
    if 'test_split' in m:
        summary['test_split_normalized_error'] = m['test_split']['normalized_error']
    print(json.dumps(summary))
    return 0


if __name__ == '__main__':
    sys.exit(main())
