"""Benchmark GNN policy inference: per-tick latency of one drone and batched throughput.

    PYTHONPATH=src/swarm_gnn_controller python benchmarks/bench_gnn.py [--model gnn_clean]
        [--threads 1] [--json OUT]

Per tick: one drone (B = 1) perceiving E entities (goal + obstacles + other drones), NumPy in,
NumPy out, exactly as the controller node calls ``GnnPolicy.command``. Batched: 1000 swarms in
one call, through ``command_swarm`` (whole swarms, perfect perception) and through ``command``
(every drone's own view, as with per-drone noise). Swarm tick: one swarm of N drones on a
0.5 m grid (as packed as at the goal: up to 28 neighbours within the 1.5 m sensing radius), with
two obstacles, every drone's own view in one ``command`` call: the batched in-process runner's
call each controller tick (``swarm_sim.core.pipeline.SwarmPipeline``). Each figure is the median
over ``--repeats`` runs, with the min and max of those runs.
"""

import argparse
import json
import statistics
import time

import numpy as np
import torch

from swarm_gnn_controller.policy import GnnPolicy


def scenario(rng, n_swarms, n_drones, n_obstacles):
    boids = np.concatenate([rng.uniform(-2, 2, (n_swarms, n_drones, 2)),
                            rng.uniform(-0.5, 0.5, (n_swarms, n_drones, 2))], -1)
    goal = rng.uniform(2, 4, (n_swarms, 2))
    obstacles = rng.uniform(0, 2, (n_swarms, n_obstacles, 2))
    radii = rng.uniform(0.3, 0.7, (n_swarms, n_obstacles))
    return boids, goal, obstacles, radii


def local_views(boids, goal, obstacles, radii):
    b, n, _ = boids.shape
    own = boids.reshape(b * n, -1)
    idx = np.array([[j for j in range(n) if j != i] for i in range(n)])
    others = boids[:, idx].reshape(b * n, n - 1, -1)
    rep = lambda a: np.repeat(a, n, axis=0)  # noqa: E731
    return own, others, np.ones(others.shape[:2], bool), rep(goal), rep(obstacles), rep(radii)


def summarise(values):
    return {'median': statistics.median(values), 'min': min(values), 'max': max(values)}


def time_calls(policy, args, iters, repeats, warmup):
    """Return each repeat's (median, p99) [ms] of ``iters`` calls of ``policy.command(*args)``."""
    for _ in range(warmup):
        policy.command(*args)
    medians, p99s = [], []
    for _ in range(repeats):
        times = np.empty(iters)
        for i in range(iters):
            t0 = time.perf_counter()
            policy.command(*args)
            times[i] = time.perf_counter() - t0
        medians.append(float(np.median(times)) * 1e3)
        p99s.append(float(np.percentile(times, 99)) * 1e3)
    return medians, p99s


def bench_tick(policy, entities, iters, repeats, rng):
    n_obstacles = 1
    n_others = entities - 1 - n_obstacles
    boids, goal, obstacles, radii = scenario(rng, 1, n_others + 1, n_obstacles)
    args = local_views(boids, goal, obstacles, radii)
    medians, p99s = time_calls(policy, tuple(a[:1] for a in args), iters, repeats, warmup=200)
    return {'entities': entities, 'others': n_others, 'obstacles': n_obstacles,
            'median_ms': summarise(medians), 'p99_ms': summarise(p99s)}


def bench_swarm_tick(policy, n_drones, iters, repeats, rng):
    side = int(np.ceil(np.sqrt(n_drones)))
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)
    boids = np.concatenate([grid[:n_drones] * 0.5, rng.uniform(-0.5, 0.5, (n_drones, 2))], -1)
    obstacles = np.array([[[-1.0, 1.0], [1.0, -1.0]]])
    views = local_views(boids[None], np.array([[6.0, 6.0]]), obstacles, np.full((1, 2), 0.3))
    medians, _ = time_calls(policy, views, iters, repeats, warmup=10)
    return {'drones': n_drones, 'median_ms': summarise(medians)}


def bench_batched(policy, n_swarms, n_drones, repeats, rng):
    boids, goal, obstacles, radii = scenario(rng, n_swarms, n_drones, 1)
    mask = np.ones(boids.shape[:2], bool)
    views = local_views(boids, goal, obstacles, radii)
    out = {'swarms': n_swarms, 'drones_per_swarm': n_drones}
    for name, fn in (('command_swarm', lambda: policy.command_swarm(boids, mask, goal, obstacles,
                                                                      radii)),
                     ('command_local_views', lambda: policy.command(*views))):
        fn()
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            times.append((time.perf_counter() - t0) * 1e3)
        s = summarise(times)
        s['drone_commands_per_s'] = n_swarms * n_drones / (s['median'] / 1e3)
        out[f'{name}_ms'] = s
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--model', default='gnn_clean')
    p.add_argument('--threads', type=int, default=1)
    p.add_argument('--iters', type=int, default=2000, help='ticks per repeat')
    p.add_argument('--repeats', type=int, default=5)
    p.add_argument('--swarms', type=int, default=1000)
    p.add_argument('--json', default=None)
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    policy = GnnPolicy.from_checkpoint(args.model)
    result = {'model': policy.source, 'threads': args.threads, 'torch': torch.__version__,
              'tick': [bench_tick(policy, e, args.iters, args.repeats, rng) for e in (5, 10, 20)],
              'swarm_tick': [bench_swarm_tick(policy, n, max(args.iters // 10, 20), args.repeats,
                                              rng) for n in (20, 50, 100)],
              'batched': [bench_batched(policy, args.swarms, n, args.repeats, rng)
                          for n in (5, 20)]}
    for t in result['tick']:
        m, q = t['median_ms'], t['p99_ms']
        print(f"tick, {t['entities']:2d} entities: median {m['median']:.3f} ms "
              f"(min {m['min']:.3f}, max {m['max']:.3f}), p99 {q['median']:.3f} ms")
    for t in result['swarm_tick']:
        m = t['median_ms']
        print(f"swarm tick, {t['drones']:3d} drones' own views in one call: median "
              f"{m['median']:.2f} ms (min {m['min']:.2f}, max {m['max']:.2f})")
    for b in result['batched']:
        for name in ('command_swarm', 'command_local_views'):
            s = b[f'{name}_ms']
            print(f"{b['swarms']} swarms x {b['drones_per_swarm']} drones, {name}: median "
                  f"{s['median']:.1f} ms (min {s['min']:.1f}, max {s['max']:.1f}), "
                  f"{s['drone_commands_per_s']:.3g} drone commands/s")
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(result, f, indent=2)
            f.write('\n')


if __name__ == '__main__':
    main()
