"""Evaluate a checkpoint on a demonstration file: normalised errors (Eq. 3.1 / Eq. 3.2).

    ros2 run swarm_gnn_controller evaluate --model gnn_clean --data test.npz [--json OUT]

For a horizon H the model starts from every true state s*(t) (t = 0 .. T-1-H), feeds its own
predictions back for H steps, and the error is Eq. 3.1 averaged over those H steps, every real
boid and every state component, divided by Eq. 3.2 (the MSE of "next state = current state" of
the same data). H = 1 is the thesis's "normalised test error for single step prediction".
"""

import argparse
from collections.abc import Sequence
import json
import sys

import torch

from swarm_gnn_controller.checkpoint import CheckpointError, load_checkpoint
from swarm_gnn_controller.dynamics import GnnDynamics
from swarm_gnn_controller.training.data import (
    all_starts,
    load_npz,
    persistence_mse,
    SwarmData,
    windows,
)


@torch.no_grad()
def rollout_sse(dyn: GnnDynamics, data: SwarmData, horizon: int, batch_size: int = 512,
                noise_sigma: float = 0.0, seed: int = 0) -> tuple:
    """Return (sum of squared errors, number of terms) of H-step rollouts from every start."""
    device = data.boids.device
    gen = torch.Generator(device=device).manual_seed(seed) if noise_sigma > 0 else None
    t_idx, s_idx = all_starts(data, horizon)
    t_idx, s_idx = t_idx.to(device), s_idx.to(device)
    total, count = 0.0, 0
    for i in range(0, len(t_idx), batch_size):
        states, mask, world = windows(data, t_idx[i:i + batch_size], s_idx[i:i + batch_size],
                                      horizon)
        pred = dyn.rollout(states[:, 0], mask, world, horizon, noise_sigma, gen)
        err = (pred - states[:, 1:]) ** 2  # (W, H, N, 2d)
        m = mask[:, None, :, None].expand_as(err)
        total += float(err[m].sum())
        count += int(m.sum())
    return total, count


def rollout_error(dyn: GnnDynamics, data: SwarmData, horizon: int, batch_size: int = 512,
                  noise_sigma: float = 0.0, seed: int = 0) -> float:
    """Return the Eq. 3.1 MSE of H-step rollouts from every start of ``data`` [state units^2].

    Trajectories are evaluated per agent count, without padding beyond that count.
    """
    total, count = 0.0, 0
    for n in sorted(set(data.n_boids.tolist())):
        part = data.subset(data.n_boids == n).trim()
        t, c = rollout_sse(dyn, part, horizon, batch_size, noise_sigma, seed)
        total, count = total + t, count + c
    return total / max(count, 1)


def _summary(n_traj: int, ref: float, sse: dict) -> dict:
    mse = {h: t / max(c, 1) for h, (t, c) in sse.items()}
    return {'n_trajectories': n_traj, 'persistence_mse': ref,
            'normalized_error': {h: v / ref for h, v in mse.items()}, 'mse': mse}


def evaluate(dyn: GnnDynamics, data: SwarmData, horizons: Sequence[int] = (1, 8, 16),
             batch_size: int = 512, noise_sigma: float = 0.0, seed: int = 0) -> dict:
    """Return normalised errors at each horizon, overall and per agent count.

    Per agent count the normaliser (Eq. 3.2) is that of the trajectories with that count; the
    overall figures pool the squared errors of all real boids of the file. ``noise_sigma`` adds
    perception noise to the inputs (the targets stay clean).
    """
    dyn.eval()
    horizons = [str(h) for h in horizons if data.boids.shape[1] > h]
    per_count, pooled = {}, {h: (0.0, 0) for h in horizons}
    for n in sorted(set(data.n_boids.tolist())):
        part = data.subset(data.n_boids == n).trim()
        sse = {h: rollout_sse(dyn, part, int(h), batch_size, noise_sigma, seed)
               for h in horizons}
        per_count[str(n)] = _summary(len(part), persistence_mse(part), sse)
        pooled = {h: (pooled[h][0] + sse[h][0], pooled[h][1] + sse[h][1]) for h in horizons}
    result = _summary(len(data), persistence_mse(data), pooled)
    result.update(steps=int(data.boids.shape[1]), noise_sigma=noise_sigma)
    if len(per_count) > 1:
        result['per_agent_count'] = per_count
    return result


def expert_mismatch(trained: dict, evaluated: dict) -> str:
    """Describe how the expert (``boids``) parameters of two data files differ ('' if not)."""
    a, b = trained.get('boids'), evaluated.get('boids')
    if not isinstance(a, dict) or not isinstance(b, dict):
        return ''
    keys = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    return ', '.join(f'{k} {b.get(k)} (trained on {a.get(k)})' for k in keys)


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    p = argparse.ArgumentParser(prog='evaluate', description=__doc__.split('\n\n')[0])
    p.add_argument('--model', required=True, help='checkpoint path or shipped name (gnn_clean)')
    p.add_argument('--data', required=True, help='demonstration .npz (schema 1)')
    p.add_argument('--horizons', type=int, nargs='+', default=[1, 8, 16])
    p.add_argument('--noise-sigma', type=float, default=0.0,
                   help='perception noise on the inputs [m, m/s]')
    p.add_argument('--batch-size', type=int, default=512, help='windows per forward pass')
    p.add_argument('--device', default='cpu', choices=['auto', 'cpu', 'cuda'])
    p.add_argument('--threads', type=int, default=2, help='CPU threads for torch')
    p.add_argument('--seed', type=int, default=0, help='seed of the input noise')
    p.add_argument('--json', default=None, help='also write the result to this file')
    return p


def main(argv=None) -> int:
    """Entry point: print the evaluation as JSON."""
    args = build_parser().parse_args(argv)
    torch.set_num_threads(args.threads)
    device = 'cuda' if args.device == 'auto' and torch.cuda.is_available() else args.device
    if device == 'auto':
        device = 'cpu'
    try:
        ckpt = load_checkpoint(args.model, device=device)
        data = load_npz(args.data).to(device)
    except (CheckpointError, ValueError, OSError) as exc:
        print(f'evaluate: {exc}', file=sys.stderr)
        return 1
    if data.dim != ckpt.dynamics.features.dim:
        print(f'evaluate: data has dim {data.dim}, model expects {ckpt.dynamics.features.dim}',
              file=sys.stderr)
        return 1
    result = evaluate(ckpt.dynamics, data, args.horizons, args.batch_size, args.noise_sigma,
                      args.seed)
    result = {'model': ckpt.source, 'data': args.data, 'data_seed': data.seed, **result}
    mismatch = expert_mismatch(ckpt.data.get('params', {}), data.params)
    if mismatch:
        result['warning'] = ('the Boids parameters of the data differ from those of the '
                             f'training data: {mismatch}')
        print(f"evaluate: warning: {result['warning']}", file=sys.stderr)
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        with open(args.json, 'w') as f:
            f.write(text + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
