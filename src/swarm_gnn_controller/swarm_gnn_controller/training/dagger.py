"""Closed-loop data aggregation (DAgger, Ross et al. 2011) for the swarm GNN.

    ros2 run swarm_gnn_controller dagger --model gnn_general_bc.pt --out gnn_general.pt

Imitation of open-loop demonstrations compounds small errors in closed loop: the learner drifts
into states the expert never visited, exactly where the swarm meets an obstacle. DAgger lets the
learner fly and the expert label what it visits. Each round:

1. the current learner flies ``episodes_per_round`` procedural scenarios
   (``swarm_sim.core.procedural``, the ``train`` seed range, a new block of seeds every round)
   in-process through the PID and the physics, with the per-drone pipeline the controller node
   uses (``swarm_sim.core.episode.fly``: relay, filter, policy, shield, clip);
2. at every controller tick the Boids expert labels each drone's view: the velocity setpoint
   it would command from the *true* state (``BoidsPolicy.command`` on the drone's inputs built
   from the truth, not from what the learner perceives);
3. the labels join those of earlier rounds, and the learner trains on all of them (plus
   single-step windows of its demonstrations, so that it does not forget them) for
   ``epochs_per_round`` epochs.

Under perception noise (``noise_sigmas``: the episodes of a round take these sigmas in turn)
this is privileged-expert imitation: the learner flies on the relay's noisy observations,
filtered (``filter``, the controller node's ``filter_sigma`` set to the episode's sigma) and
shielded (``shield``) as it would fly in a noisy deployment, while its labels stay those of an
expert that sees the truth. It learns what to command from a noisy view, not to copy the
expert's reaction to noise. Without noise the two views are the same.

The closed-loop error of a round is the learner's mean squared command error against the
expert's labels on the states it visited itself, in (m/s)^2. Writes the checkpoint,
``<stem>_report.json`` (every round) and ``<stem>_dagger.png`` next to it.
"""

import argparse
from dataclasses import asdict, dataclass, field
import json
import math
from pathlib import Path
import sys
import tempfile
import time
from typing import Optional

import numpy as np
import torch

from swarm_gnn_controller.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from swarm_gnn_controller.training.labelling import (
    closed_loop_error,
    fly_and_label,
    LabelledViews,
    view_loss,
)
from swarm_gnn_controller.training.train import config_values, resolve_device


@dataclass
class DaggerConfig:
    """Everything a DAgger run depends on (filled from YAML, then command-line flags)."""

    model: str = ''            # checkpoint the learner starts from (name or path)
    out: str = ''              # checkpoint to write (.pt)
    expert: str = 'scaled'     # Boids preset or generator YAML that labels the states
    demos: str = ''            # optional demonstration .npz mixed in (single-step windows)
    demo_batch_size: int = 64  # demonstration windows per gradient step (0: none)
    rounds: int = 6
    episodes_per_round: int = 96
    seed_offset: int = 0       # first seed: the train range's start + seed_offset
    duration_s: float = 0.0    # episode length [s]; 0: the scenario's
    noise_sigmas: list = field(default_factory=lambda: [0.0])  # perception noise, in turn
    filter: bool = True        # filter noisy observations (Kalman, assuming the sigma)
    filter_motion: str = 'cv'  # the filter's motion model: cv or imm (swarm_sim.core.perception)
    uncertainty: bool = False  # give the learner the filter's std per neighbour as an input
    size_per_sigma: float = 0.0  # [m per m of sigma] the expert's boid size grows with noise
    slow_per_sigma: float = 0.0  # [m/s per m of sigma] the expert's max speed falls with it
    size_handover_radius: float = 0.0  # [m] near the goal the widening hands over (0: never)
    goal_size_per_sigma: float = 0.0   # [m per m of sigma] the widening within that radius
    shield: bool = False       # fly with the safety shield after the learner, as --shield does
    safety: dict = field(default_factory=dict)  # SafetyParams fields changed for those flights
    label_shield: bool = False  # label with the expert's command after the safety shield
    epochs_per_round: int = 4
    batch_size: int = 256
    lr: float = 3e-4
    lr_final: float = 3e-5     # cosine from lr to lr_final over all rounds
    grad_clip: float = 1.0
    workers: int = 2           # processes flying episodes
    batched: bool = False      # one learner call per tick for every drone (faster; equal to the
    #                            per-drone calls to float rounding: swarm_sim.core.pipeline)
    ray: str = ''              # or a Ray cluster flying them: its HOST:PORT or auto ('': none)
    threads: int = 2           # torch threads for training
    device: str = 'cpu'
    seed: int = 0
    progress: bool = True

    @classmethod
    def from_sources(cls, yaml_path: Optional[str], overrides: dict) -> 'DaggerConfig':
        """Return defaults, updated by a YAML file, updated by explicit overrides."""
        cfg = cls(**config_values(cls, yaml_path, overrides))
        for name in ('rounds', 'episodes_per_round', 'epochs_per_round', 'batch_size',
                     'workers', 'threads'):
            if getattr(cfg, name) < 1:
                raise ValueError(f'{name} must be >= 1, got {getattr(cfg, name)}')
        if (cfg.seed_offset < 0 or cfg.demo_batch_size < 0 or cfg.duration_s < 0
                or not cfg.size_per_sigma >= 0 or not cfg.slow_per_sigma >= 0
                or not cfg.size_handover_radius >= 0 or not cfg.goal_size_per_sigma >= 0):
            raise ValueError('seed_offset, demo_batch_size, duration_s, size_per_sigma, '
                             'slow_per_sigma, size_handover_radius and goal_size_per_sigma '
                             'must be >= 0')
        sigmas = cfg.noise_sigmas
        if (not isinstance(sigmas, list) or not sigmas
                or not all(isinstance(x, (int, float)) and math.isfinite(x) and x >= 0
                           for x in sigmas)):
            raise ValueError(f'noise_sigmas must be a list of numbers >= 0, got {sigmas!r}')
        cfg.noise_sigmas = [float(x) for x in sigmas]
        from swarm_sim.core.perception import MOTIONS
        from swarm_sim.core.safety import SafetyParams
        if cfg.filter_motion not in MOTIONS:
            raise ValueError(f"filter_motion must be one of {', '.join(MOTIONS)}, "
                             f'got {cfg.filter_motion!r}')
        try:
            SafetyParams(**cfg.safety)
        except TypeError as error:
            raise ValueError(f'safety: {error}') from None
        if not cfg.model or not cfg.out:
            raise ValueError('give --model (the learner to start from) and --out')
        return cfg

    def episode_spec(self, sigma):
        """Return the EpisodeSpec of a training flight at noise ``sigma`` (swarm_sim.core.spec).

        The learner (``gnn``; its checkpoint changes every round, so the spec names no model)
        flies with the relays' sigma, filtered at it (``filter``) with ``filter_motion``,
        shielded (``shield``) with ``safety`` over the shield's defaults.
        """
        from swarm_sim.core.safety import SafetyParams
        from swarm_sim.core.spec import noisy_spec

        return noisy_spec(sigma, self.filter_motion if self.filter else None,
                          SafetyParams(**self.safety) if self.shield else None,
                          controller='gnn', duration_s=self.duration_s or None,
                          transport='inproc')


# ----------------------------------------------------------------------------- loop

def _fly_round(path, cfg: DaggerConfig, seeds: list, pool, bar=None):
    sigmas = cfg.noise_sigmas
    tasks = [(str(path), cfg, s, sigmas[k % len(sigmas)]) for k, s in enumerate(seeds)]
    # In the order of the seeds, whoever flies them: the same labels in the same order, so
    # that training (its batches are drawn from that order) is reproducible.
    results = pool.imap(fly_and_label, tasks) if pool else map(fly_and_label, tasks)
    samples, stats = [], []
    for part, st in results:
        samples.extend(part)
        stats.append(st)
        if bar is not None:
            bar.update(1)
    stats.sort(key=lambda s: s['seed'])
    return samples, stats


def _summary(stats: list, by_sigma: bool = True) -> dict:
    n = len(stats)
    out = {'episodes': n,
           'contact_free': sum(s['collisions'] == 0 for s in stats) / n,
           'all_at_goal': sum(bool(s['all_at_goal']) for s in stats) / n}
    sigmas = sorted({s['sigma'] for s in stats})
    if by_sigma and len(sigmas) > 1:   # the same shares per noise level
        out['by_sigma'] = {f'{x:g}': _summary([s for s in stats if s['sigma'] == x], False)
                           for x in sigmas}
    return out


def _train_round(dyn, opt, views: LabelledViews, demos, cfg: DaggerConfig, rng, device,
                 lr_at) -> float:
    from swarm_gnn_controller.training.data import windows
    from swarm_gnn_controller.training.train import masked_mse

    data = views.tensors(device)
    s = len(views)
    total, steps = 0.0, 0
    dyn.train()
    for epoch in range(cfg.epochs_per_round):
        for g in opt.param_groups:
            g['lr'] = lr_at(epoch)
        order = torch.from_numpy(rng.permutation(s)).to(device)
        for lo in range(0, s, cfg.batch_size):
            idx = order[lo:lo + cfg.batch_size]
            loss = view_loss(dyn, {k: v[idx] for k, v in data.items()})
            if demos is not None:
                data_d, ref = demos
                traj = torch.from_numpy(rng.integers(0, len(data_d), cfg.demo_batch_size))
                start = torch.from_numpy(
                    rng.integers(0, data_d.boids.shape[1] - 1, cfg.demo_batch_size))
                states, mask, world = windows(data_d, traj.to(device), start.to(device), 1)
                pred = dyn.rollout(states[:, 0], mask, world, 1)
                loss = loss + masked_mse(pred, states[:, 1:], mask) / ref
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(dyn.parameters(), cfg.grad_clip)
            opt.step()
            total += float(loss.detach())
            steps += 1
    dyn.eval()
    return total / max(steps, 1)


def dagger(cfg: DaggerConfig) -> dict:
    """Run DAgger as configured; write the checkpoint, report and figure; return the report."""
    from swarm_sim.core.procedural import seed_range

    t_start = time.perf_counter()
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    device = resolve_device(cfg.device)
    start = load_checkpoint(cfg.model, device=device)
    dyn = start.dynamics.to(device)
    if cfg.uncertainty and not dyn.features.uncertainty:
        from swarm_gnn_controller.dynamics import with_uncertainty
        dyn = with_uncertainty(dyn)
    for p in dyn.parameters():
        p.requires_grad_(True)
    demos = None
    if cfg.demos and cfg.demo_batch_size > 0:
        from swarm_gnn_controller.training.data import load_npz, persistence_mse
        data = load_npz(cfg.demos).to(device).trim()
        demos = (data, persistence_mse(data))
    seeds = seed_range('train', cfg.rounds * cfg.episodes_per_round, cfg.seed_offset)
    opt = torch.optim.Adam(dyn.parameters(), lr=cfg.lr)
    out = Path(cfg.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    views = LabelledViews()
    history = []
    total_epochs = cfg.rounds * cfg.epochs_per_round

    def lr_schedule(round_index):
        def lr_at(epoch):
            t = (round_index * cfg.epochs_per_round + epoch) / max(total_epochs - 1, 1)
            return cfg.lr_final + 0.5 * (cfg.lr - cfg.lr_final) * (1 + math.cos(math.pi * t))
        return lr_at

    from tqdm import tqdm

    from swarm_sim.runs.cluster import worker_pool

    pool = worker_pool(cfg.workers, cfg.ray)
    bar = tqdm(total=(cfg.rounds + 1) * cfg.episodes_per_round, unit='episode',
               desc='dagger', disable=not cfg.progress, file=sys.stderr, dynamic_ncols=True)
    try:
        with tempfile.TemporaryDirectory(prefix='.dagger.', dir=out.parent) as tmp:
            for r in range(cfg.rounds + 1):
                t0 = time.perf_counter()
                path = Path(tmp) / f'round{r}.pt'
                save_checkpoint(path, dyn, start.dt, train_config=start.train_config)
                block = seeds[r * cfg.episodes_per_round:(r + 1) * cfg.episodes_per_round] \
                    if r < cfg.rounds else \
                    seed_range('train', cfg.episodes_per_round,
                               cfg.seed_offset + cfg.rounds * cfg.episodes_per_round)
                samples, stats = _fly_round(path, cfg, block, pool, bar)
                row = {'round': r, 'seeds': [block[0], block[-1]],
                       'closed_loop_error': closed_loop_error(samples),
                       'labels_this_round': len(samples), **_summary(stats),
                       'fly_time_s': time.perf_counter() - t0}
                if r < cfg.rounds:   # the last flight only measures the final learner
                    views.add(samples)
                    t1 = time.perf_counter()
                    row['train_loss'] = _train_round(dyn, opt, views, demos, cfg, rng, device,
                                                     lr_schedule(r))
                    row['labels_total'] = len(views)
                    row['train_time_s'] = time.perf_counter() - t1
                history.append(row)
                msg = (f"dagger: round {r}: closed-loop error {row['closed_loop_error']:.4f} "
                       f"(m/s)^2, contact-free {row['contact_free']:.2f}, all at goal "
                       f"{row['all_at_goal']:.2f}, {len(views)} labels")
                bar.write(msg) if cfg.progress else print(msg, file=sys.stderr, flush=True)
    finally:
        bar.close()
        if pool is not None:
            pool.close()
            pool.join()
    total = time.perf_counter() - t_start
    config = {**start.train_config, 'dagger': asdict(cfg)}
    # The imitation stage's metrics (its test split, its curves) describe the starting model.
    metrics = {'imitation': start.metrics, 'dagger_rounds': history, 'dagger_time_s': total}
    save_checkpoint(out, dyn, start.dt, train_config=config, metrics=metrics, data=start.data)
    report = {'checkpoint': str(out), 'started_from': start.source, 'config': asdict(cfg),
              'rounds': history, 'labels': len(views), 'total_time_s': total}
    stem = out.with_suffix('')
    Path(f'{stem}_report.json').write_text(json.dumps(report, indent=2) + '\n')
    plot_rounds(history, f'{stem}_dagger.png', title=out.stem)
    return report


def plot_rounds(history: list, path: str, title: str = '') -> None:
    """Save the per-round closed-loop error and flight outcomes."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    rounds = [r['round'] for r in history]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    ax1.semilogy(rounds, [r['closed_loop_error'] for r in history], marker='o')
    ax1.set_xlabel('round (the learner of round r flies before training on its labels)')
    ax1.set_ylabel('closed-loop command error [(m/s)^2]')
    ax1.grid(True, which='both', alpha=0.3)
    ax2.plot(rounds, [r['contact_free'] for r in history], marker='o', label='no contact')
    ax2.plot(rounds, [r['all_at_goal'] for r in history], marker='s', label='all at goal')
    ax2.set_xlabel('round')
    ax2.set_ylabel("share of the round's episodes (train seeds)")
    ax2.set_ylim(0, 1.02)
    ax2.grid(alpha=0.3)
    ax2.legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser (unset flags leave YAML/defaults untouched)."""
    p = argparse.ArgumentParser(prog='dagger', description=__doc__.split('\n\n')[0])
    p.add_argument('--model', default=None, help='learner checkpoint to start from')
    p.add_argument('--out', default=None, help='checkpoint to write (.pt)')
    p.add_argument('--config', default=None, help='YAML with DaggerConfig fields')
    p.add_argument('--expert', default=None, help='Boids preset or YAML (default scaled)')
    p.add_argument('--demos', default=None, help='demonstration .npz mixed into training')
    p.add_argument('--rounds', type=int, default=None)
    p.add_argument('--episodes-per-round', type=int, default=None)
    p.add_argument('--epochs-per-round', type=int, default=None)
    p.add_argument('--duration', dest='duration_s', type=float, default=None,
                   help="episode length [s] (default: the scenario's 15 s)")
    p.add_argument('--noise-sigmas', nargs='+', type=float, default=None, metavar='SIGMA',
                   help='perception noise sigmas the learner flies at, one per episode in turn '
                        '(labels stay those of the expert on the truth; default 0)')
    p.add_argument('--uncertainty', action='store_true', default=None,
                   help="give the learner the filter's uncertainty about each neighbour as an "
                        'input (a model without that input gets it, with zero weights at first)')
    p.add_argument('--size-per-sigma', type=float, default=None, metavar='M',
                   help="grow the expert's boid size (its separation distance) by M metres per "
                        "metre of the episode's noise sigma, so that the labels keep a noisy "
                        'swarm wider apart (default 0: the same expert at every sigma)')
    p.add_argument('--slow-per-sigma', type=float, default=None, metavar='V',
                   help="lower the expert's max speed by V m/s per metre of the episode's sigma "
                        '(at least a fifth of it is kept; default 0)')
    p.add_argument('--size-handover-radius', type=float, default=None, metavar='R',
                   help="within R metres of the goal the expert's widening is "
                        '--goal-size-per-sigma instead, blended back by 2R, so the swarm kept '
                        'apart on the way packs at the goal (default 0: no hand-over)')
    p.add_argument('--goal-size-per-sigma', type=float, default=None, metavar='M',
                   help='the widening within --size-handover-radius of the goal [m per m of '
                        'sigma] (default 0: the expert packs as without noise)')
    p.add_argument('--no-filter', dest='filter', action='store_false', default=None,
                   help='fly on the raw noisy observations (default: Kalman-filtered)')
    p.add_argument('--filter-motion', choices=('cv', 'imm'), default=None,
                   help="the filter's model of the other drones' motion: cv (default), or imm, "
                        'the interacting multiple model filter (swarm_sim.core.perception)')
    p.add_argument('--shield', action='store_true', default=None,
                   help='fly with the safety shield after the learner')
    p.add_argument('--label-shield', action='store_true', default=None,
                   help="label with the expert's command after the safety shield, so the "
                        'learner learns to keep its margins')
    p.add_argument('--workers', type=int, default=None, help='processes flying episodes')
    p.add_argument('--batched', action='store_true', default=None,
                   help='one learner call per tick for every drone of an episode (faster; '
                        'equal to the per-drone calls to float rounding)')
    p.add_argument('--ray', metavar='ADDRESS', default=None,
                   help='fly the episodes on this running Ray cluster instead of --workers '
                        'processes: HOST:PORT of its head (ray start --head prints it) or auto '
                        '(the one started on this machine); see docs/cluster.md')
    p.add_argument('--threads', type=int, default=None, help='torch threads for training')
    p.add_argument('--seed', type=int, default=None)
    p.add_argument('--no-progress', dest='progress', action='store_false', default=None)
    return p


def main(argv=None) -> int:
    """Entry point of ``ros2 run swarm_gnn_controller dagger``."""
    from swarm_sim.runs.cluster import ClusterError

    args = vars(build_parser().parse_args(argv))
    yaml_path = args.pop('config')
    try:
        cfg = DaggerConfig.from_sources(yaml_path, args)
        report = dagger(cfg)
    except (ValueError, OSError, CheckpointError, ClusterError) as exc:
        print(f'dagger: {exc}', file=sys.stderr)
        return 1
    last = report['rounds'][-1]
    print(json.dumps({'checkpoint': report['checkpoint'], 'labels': report['labels'],
                      'closed_loop_error': last['closed_loop_error'],
                      'contact_free': last['contact_free'], 'all_at_goal': last['all_at_goal'],
                      'total_time_s': round(report['total_time_s'], 1)}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
