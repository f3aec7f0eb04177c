"""
Boids demonstration generator: random scenarios, batched simulation, ``.npz`` output.

``ros2 run boids_expert generate --out demos.npz`` (or ``python -m boids_expert.generate``)
writes the thesis's training set shape by default: 2048 trajectories of 35 states at 5 Hz,
5 boids, 1 obstacle, 1 goal. Same seed and config, same bytes.
"""

import argparse
from dataclasses import dataclass
import math
from pathlib import Path
import sys
from typing import Optional

import numpy as np

from boids_expert import dataset
from boids_expert.boids import step
from boids_expert.cli import one_line, Parser, UsageError
from boids_expert.config import (
    GeneratorConfig,
    load_config,
    preset_path,
    PRESETS,
    SamplingParams,
)


DEFAULT_TRAJECTORIES = 2048
DEFAULT_STEPS = 35
DEFAULT_CHUNK = 2048


# --------------------------------------------------------------------------- scenarios

@dataclass(frozen=True)
class Scenarios:
    """
    Initial conditions of B scenarios.

    Attributes:
        pos, vel: (B, N, dim) boid start positions [m] and velocities [m/s] (0 when padded).
        mask: (B, N) bool, boid present.
        goal: (B, dim) [m]; obstacles: (B, M, dim) [m]; obstacle_radii: (B, M) [m].
        obstacle_mask: (B, M) bool, obstacle present (absent ones are zero).

    """

    pos: np.ndarray
    vel: np.ndarray
    mask: np.ndarray
    goal: np.ndarray
    obstacles: np.ndarray
    obstacle_radii: np.ndarray
    obstacle_mask: np.ndarray


def _rotate(xy, angle):
    """Rotate (..., 2) vectors by ``angle`` [rad], which broadcasts against xy[..., 0]."""
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * xy[..., 0] - s * xy[..., 1], s * xy[..., 0] + c * xy[..., 1]], -1)


def sample_scenarios(rng: np.random.Generator, n: int, sampling: SamplingParams) -> Scenarios:
    """Draw ``n`` random scenarios (see SamplingParams); the draws depend only on rng and n."""
    sp = sampling
    n_max, m = sp.max_agents, sp.obstacle_counts[1]

    n_boids = rng.integers(sp.min_agents, n_max + 1, size=n)
    goal_xy = rng.uniform(sp.goal_low, sp.goal_high, size=(n, 2))
    distance = rng.uniform(*sp.start_distance, size=n)
    heading = np.deg2rad(rng.uniform(*sp.approach_angle_deg, size=n))
    towards = np.stack([np.cos(heading), np.sin(heading)], -1)  # (B, 2) swarm -> goal
    centre_xy = goal_xy - distance[:, None] * towards

    # Formation: distinct random cells of a G x G grid, jittered so that no two boids come
    # closer than formation_min_gap, then the whole grid turned by a random angle.
    grid = math.ceil(math.sqrt(2 * n_max))
    cells = np.argsort(rng.random((n, grid * grid)), axis=1, kind='stable')[:, :n_max]
    cell_xy = np.stack([cells % grid, cells // grid], -1).astype(float)
    offsets = (cell_xy + 0.5 - grid / 2) * sp.formation_spacing
    jitter = 0.5 * (sp.formation_spacing - sp.formation_min_gap)
    offsets = offsets + rng.uniform(-jitter, jitter, size=(n, n_max, 2))
    offsets = _rotate(offsets, rng.uniform(0.0, 2 * math.pi, size=n)[:, None])
    pos_xy = centre_xy[:, None, :] + offsets

    speed = rng.uniform(*sp.initial_speed, size=(n, n_max))
    direction = rng.uniform(0.0, 2 * math.pi, size=(n, n_max))
    vel_xy = speed[..., None] * np.stack([np.cos(direction), np.sin(direction)], -1)

    fraction = rng.uniform(*sp.obstacle_fraction, size=(n, m))
    offset = rng.uniform(*sp.obstacle_offset, size=(n, m))
    radii = rng.uniform(*sp.obstacle_radius, size=(n, m))
    side = np.stack([-towards[:, 1], towards[:, 0]], -1)  # left of the swarm -> goal line
    obstacles_xy = (centre_xy[:, None, :]
                    + fraction[..., None] * (goal_xy - centre_xy)[:, None, :]
                    + offset[..., None] * side[:, None, :])

    if sp.dim == 3:
        centre_z = rng.uniform(*sp.altitude, size=n)
        goal_z = rng.uniform(*sp.altitude, size=n)
        boid_z = centre_z[:, None] + rng.uniform(-jitter, jitter, size=(n, n_max))
        obstacle_z = centre_z[:, None] + fraction * (goal_z - centre_z)[:, None]
        pos = np.concatenate([pos_xy, boid_z[..., None]], -1)
        vel = np.concatenate([vel_xy, np.zeros((n, n_max, 1))], -1)
        goal = np.concatenate([goal_xy, goal_z[:, None]], -1)
        obstacles = np.concatenate([obstacles_xy, obstacle_z[..., None]], -1)
    else:
        pos, vel, goal, obstacles = pos_xy, vel_xy, goal_xy, obstacles_xy

    mask = np.arange(n_max) < n_boids[:, None]
    pos = np.where(mask[..., None], pos, 0.0)
    vel = np.where(mask[..., None], vel, 0.0)
    # A range of obstacle counts is drawn last, so fixed-count configs keep their draws.
    low, high = sp.obstacle_counts
    count = rng.integers(low, high + 1, size=n) if low < high else np.full(n, high)
    obstacle_mask = np.arange(m) < count[:, None]
    obstacles = np.where(obstacle_mask[..., None], obstacles, 0.0)
    radii = np.where(obstacle_mask, radii, 0.0)
    return Scenarios(pos, vel, mask, goal, obstacles, radii, obstacle_mask)


def generate(n_trajectories: int, steps: int, seed: int, config: GeneratorConfig,
             chunk_size: int = DEFAULT_CHUNK, progress: bool = False,
             extra_params: Optional[dict] = None) -> dataset.Demonstrations:
    """
    Simulate ``n_trajectories`` random scenarios for ``steps`` states each.

    All initial conditions are drawn first from ``numpy.random.default_rng(seed)``, then the
    trajectories are simulated ``chunk_size`` at a time into one float32 array, so the result
    does not depend on the chunk size. Returns the dataset (schema in ``dataset``).
    """
    if n_trajectories < 1:
        raise ValueError(f'need at least 1 trajectory, got {n_trajectories}')
    if steps < 2:
        raise ValueError(f'need at least 2 steps per trajectory, got {steps}')
    if chunk_size < 1:
        raise ValueError(f'chunk size must be >= 1, got {chunk_size}')
    params, sp = config.boids, config.sampling
    dim, m, n_max = sp.dim, sp.obstacle_counts[1], sp.max_agents
    sc = sample_scenarios(np.random.default_rng(seed), n_trajectories, sp)

    boids = slice(1 + m, 1 + m + n_max)
    states = np.zeros((n_trajectories, steps, 1 + m + n_max, 2 * dim), dtype=np.float32)
    states[:, :, 0, :dim] = sc.goal[:, None, :]
    states[:, :, 1:1 + m, :dim] = sc.obstacles[:, None, :, :]
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=n_trajectories * (steps - 1), unit='step', unit_scale=True,
                   desc='boids', file=sys.stderr, dynamic_ncols=True)
    try:
        for lo in range(0, n_trajectories, chunk_size):
            sl = slice(lo, min(lo + chunk_size, n_trajectories))
            pos, vel, mask = sc.pos[sl], sc.vel[sl], sc.mask[sl]
            goal, obstacles, radii = sc.goal[sl], sc.obstacles[sl], sc.obstacle_radii[sl]
            obstacle_mask = sc.obstacle_mask[sl]
            states[sl, 0, boids, :dim] = pos
            states[sl, 0, boids, dim:] = vel
            for t in range(1, steps):
                pos, vel = step(pos, vel, mask, goal, obstacles, radii, params, obstacle_mask)
                states[sl, t, boids, :dim] = pos
                states[sl, t, boids, dim:] = vel
                if bar is not None:
                    bar.update(sl.stop - sl.start)
    finally:
        if bar is not None:
            bar.close()

    mask = np.concatenate([np.ones((n_trajectories, 1), bool), sc.obstacle_mask, sc.mask],
                          axis=1)
    radii = np.zeros((n_trajectories, 1 + m + n_max), dtype=np.float32)
    radii[:, 1:1 + m] = sc.obstacle_radii
    radii[:, boids] = np.where(sc.mask, params.size, 0.0)
    meta = {'boids': params.to_dict(), 'sampling': sp.to_dict(),
            'trajectories': n_trajectories, 'steps': steps, 'seed': seed,
            'generator': 'boids_expert.generate'}
    meta.update(extra_params or {})
    return dataset.Demonstrations(
        states=states, kinds=dataset.entity_kinds(m, n_max), mask=mask, radii=radii,
        n_boids=sc.mask.sum(axis=1).astype(np.int32), dt=params.dt, seed=seed, dim=dim,
        params=meta)


# --------------------------------------------------------------------------- CLI

def _build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog='generate',
        description='Generate Boids flocking demonstrations (thesis Chapter 3.1) as an .npz '
                    'file for imitation learning.',
        epilog='Example: ros2 run boids_expert generate --out demos.npz --trajectories 2048 '
               '--steps 35 --seed 0')
    parser.add_argument('--out', required=True, type=Path, metavar='FILE.npz',
                        help='output file (written atomically)')
    parser.add_argument('--trajectories', '-n', type=int, default=DEFAULT_TRAJECTORIES,
                        metavar='N', help='number of trajectories (default: %(default)s)')
    parser.add_argument('--steps', '-t', type=int, default=DEFAULT_STEPS, metavar='T',
                        help='states per trajectory, 5 Hz with the presets '
                             '(default: %(default)s)')
    parser.add_argument('--seed', '-s', type=int, default=0, metavar='S',
                        help='random seed; same seed and config give the same file '
                             '(default: %(default)s)')
    source = parser.add_mutually_exclusive_group()
    source.add_argument('--config', type=Path, metavar='YAML',
                        help='generator config with boids: and sampling: sections '
                             '(default: the installed config/boids_default.yaml)')
    source.add_argument('--preset', choices=sorted(PRESETS),
                        help='shipped config: default (metres, Crazyflie-flyable), scaled '
                             '(default, tuned for swarms of 3-15 at one goal), general (scaled, '
                             'any approach direction, 0-3 obstacles, 3-12 boids: the '
                             'generalization benchmark), general_fast (general at 1.5 m/s: '
                             "the default controller's expert) or thesis (Table 3.2 units)")
    parser.add_argument('--min-agents', type=int, metavar='A',
                        help='fewest boids per trajectory (default: from the config)')
    parser.add_argument('--max-agents', type=int, metavar='B',
                        help='most boids; smaller swarms are padded and masked '
                             '(default: from the config)')
    parser.add_argument('--dim', type=int, choices=(2, 3),
                        help='space dimension (default: from the config, 2)')
    parser.add_argument('--chunk-size', type=int, default=DEFAULT_CHUNK, metavar='C',
                        help='trajectories simulated at once; only memory and speed depend on '
                             'it (default: %(default)s)')
    parser.add_argument('--quiet', '-q', action='store_true', help='no progress bar')
    return parser


def _resolve_config(args) -> GeneratorConfig:
    path = args.config if args.config is not None else preset_path(args.preset or 'default')
    config = load_config(path)
    sp = config.sampling.to_dict()
    for key, value in (('min_agents', args.min_agents), ('max_agents', args.max_agents),
                       ('dim', args.dim)):
        if value is not None:
            sp[key] = value
    if args.min_agents is not None and args.max_agents is None:
        sp['max_agents'] = max(sp['max_agents'], args.min_agents)
    if args.max_agents is not None and args.min_agents is None:
        sp['min_agents'] = min(sp['min_agents'], args.max_agents)
    try:
        return GeneratorConfig(config.boids, SamplingParams.from_dict(sp))
    except ValueError as exc:
        raise ValueError(f'{exc}; check --min-agents/--max-agents') from exc


def _count_text(counts) -> str:
    return str(counts[0]) if counts[0] == counts[1] else f'{counts[0]}-{counts[1]}'


def main(argv=None) -> int:
    """Entry point of ``ros2 run boids_expert generate``; returns the exit status."""
    parser = _build_parser()
    tmp = None
    try:
        args = parser.parse_args(argv)
        if args.trajectories < 1:
            raise UsageError(f'--trajectories must be >= 1, got {args.trajectories}')
        if args.steps < 2:
            raise UsageError(f'--steps must be >= 2 (a trajectory needs a next state), got '
                              f'{args.steps}')
        if args.chunk_size < 1:
            raise UsageError(f'--chunk-size must be >= 1, got {args.chunk_size}')
        config = _resolve_config(args)
        tmp = dataset.open_atomic(args.out)
        data = generate(args.trajectories, args.steps, args.seed, config,
                        chunk_size=args.chunk_size, progress=not args.quiet)
        dataset.save(args.out, data, tmp=tmp)
        tmp = None
    except UsageError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    except (ValueError, OSError) as exc:
        print(f'error: {one_line(exc)}', file=sys.stderr)
        return 1
    finally:
        if tmp is not None:
            dataset.discard(tmp)
    if not args.quiet:
        print(f'wrote {args.out}: {args.trajectories} trajectories x {args.steps} steps, '
              f'{config.sampling.min_agents}-{config.sampling.max_agents} boids, '
              f'{_count_text(config.sampling.obstacle_counts)} obstacle(s), '
              f'dim {config.sampling.dim}',
              file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
