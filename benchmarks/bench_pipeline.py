"""
One drone's control tick, filter + policy + shield, as the controller node runs it (no ROS).

    python benchmarks/bench_pipeline.py [--model gnn_robust] [--drones 5,20] [--ticks 300]
        [--repeats 5] [--json benchmarks/pipeline.json]

Per variant (filter motion ``cv`` or ``imm``; shield off, the sigma rule or the chance
constraint of ``swarm_sim.core.safety``) it times ``DronePipeline.step`` of drone 0 over
``--ticks`` noisy observations at sigma 0.8 of a swarm of N drones and one obstacle, one
thread, as one controller process does on its tick. Each figure is the median per tick over
the ``--repeats`` runs (each run's median), with the slowest run's median beside it. Issue 29's
bound is 1.5 ms per drone tick.
"""

import argparse
import json
from pathlib import Path
import statistics
import sys
import time

import numpy as np
import torch


VARIANTS = {   # name -> (filter motion, SafetyParams overrides or None for no shield)
    'cv, no shield': ('cv', None),
    'cv, sigma rule': ('cv', {'epsilon': 0.0}),
    'imm, sigma rule': ('imm', {'epsilon': 0.0}),
    'imm, chance constraint': ('imm', {}),
}


def time_variant(policy, motion, safety, n_drones, ticks, rng):
    from swarm_sim.core.noise import Observation
    from swarm_sim.core.pipeline import DronePipeline
    from swarm_sim.core.safety import SafetyParams

    params = None if safety is None else SafetyParams(**safety)
    pipeline = DronePipeline(0, policy, 0.8, params, filter_motion=motion)
    ids = np.arange(n_drones)
    truth = np.c_[rng.uniform(-2.0, 2.0, (n_drones, 2)), np.full(n_drones, 0.5)]
    centres, radii = np.array([[1.5, 1.5, 0.5]]), np.array([0.5])
    goal = np.array([3.0, 3.0, 0.5])
    times = np.empty(ticks)
    for k in range(ticks):
        position = truth + rng.normal(0.0, 0.8, truth.shape)
        velocity = rng.normal(0.0, 0.8, truth.shape)
        own = np.r_[truth[0, :2], 0.0, 0.0]
        started = time.perf_counter()
        seen = Observation(position, velocity, goal + rng.normal(0, 0.8, 3),
                           centres + rng.normal(0.0, 0.8, centres.shape))
        pipeline.step(0.2 * k, own, ids, seen, radii)
        times[k] = time.perf_counter() - started
    return float(np.median(times[ticks // 10:]))   # the first ticks open the tracks


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[1].strip(),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--model', default='gnn_robust', help='GNN checkpoint name or path')
    parser.add_argument('--drones', default='5,20', help='comma-separated swarm sizes')
    parser.add_argument('--ticks', type=int, default=300, help='ticks per run')
    parser.add_argument('--repeats', type=int, default=5, help='runs per figure')
    parser.add_argument('--json', type=Path, default=None, help='write the figures here')
    args = parser.parse_args(argv)
    try:
        sizes = [int(n) for n in args.drones.split(',')]
    except ValueError:
        parser.error(f'--drones {args.drones!r}: give comma-separated integers, e.g. 5,20')
    if min(sizes) < 2 or args.ticks < 20 or args.repeats < 1:
        parser.error('--drones must be >= 2, --ticks >= 20 and --repeats >= 1')
    from swarm_sim.tools.plugins import policy_factory

    torch.set_num_threads(1)
    policy = policy_factory('gnn')(args.model)
    rng = np.random.default_rng(0)
    rows = []
    for n in sizes:
        for name, (motion, safety) in VARIANTS.items():
            runs = [time_variant(policy, motion, safety, n, args.ticks, rng) * 1e3
                    for _ in range(args.repeats)]
            rows.append({'drones': n, 'variant': name, 'median_ms': statistics.median(runs),
                         'slowest_run_ms': max(runs), 'runs_ms': runs})
            print(f'{n:3d} drones  {name:24s} {statistics.median(runs):6.3f} ms per tick '
                  f'(slowest run {max(runs):.3f})', flush=True)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({'model': args.model, 'ticks': args.ticks,
                                         'repeats': args.repeats, 'rows': rows}, indent=1)
                             + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
