"""The batched runner with the shield in one pass over the swarm, or one drone at a time.

``LoopParams(batched=True)`` shields every drone's command in one vectorised pass
(``swarm_sim.core.pipeline.guard_batch`` -> ``swarm_sim.core.safety.shield_batch``), equal to
each drone's own shield to the bit. This flies the deployment scenario with N drones, batched,
both ways, alternating within each repeat, and reports the real-time factors (medians) and
whether the two trajectories are identical::

    python benchmarks/bench_shield_batch.py [--sizes 20 100] [--repeats 3] [--seconds 8]
        [--json benchmarks/shield_batch.json]
"""

import argparse
import json
import os
from pathlib import Path
import platform
import statistics
import sys
import time

import numpy as np


def one_at_a_time(pipelines, commands):
    """The shield and clip of each pipeline, one drone after the other (as before)."""
    return np.array([p.guard(c) for p, c in zip(pipelines, commands, strict=True)])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--sizes', type=int, nargs='+', default=[20, 100])
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--seconds', type=float, default=8.0)
    parser.add_argument('--json', type=Path, default=None)
    args = parser.parse_args(argv)
    import torch

    from swarm_sim.core.episode import fly, LoopParams
    import swarm_sim.core.pipeline as pipeline
    from swarm_sim.core.resources import scenario_path
    from swarm_sim.core.safety import SafetyParams
    from swarm_sim.core.scenario import load_scenario
    from swarm_sim.core.spec import EpisodeSpec
    from swarm_sim.tools.plugins import policy_factory

    torch.set_num_threads(1)
    policy = policy_factory('gnn')('gnn_general_fast')
    spec = EpisodeSpec(safety=SafetyParams())
    batched = pipeline.guard_batch
    rows = []
    for n in args.sizes:
        scenario = load_scenario(scenario_path('deployment'),
                                 {'n_drones': n, 'duration_s': args.seconds})
        factors, positions = {'one_at_a_time': [], 'one_pass': []}, {}
        for _ in range(args.repeats):
            for name, guard in (('one_at_a_time', one_at_a_time), ('one_pass', batched)):
                pipeline.guard_batch = guard
                result = fly(scenario, policy, spec, loop=LoopParams(batched=True))
                factors[name].append(args.seconds / result.wall_time_s)
                positions[name] = result.position
        pipeline.guard_batch = batched
        row = {'drones': n, 'real_time_factor': factors,
               'median': {k: statistics.median(v) for k, v in factors.items()},
               'identical': bool(np.array_equal(positions['one_at_a_time'],
                                                positions['one_pass']))}
        row['speed_up'] = row['median']['one_pass'] / row['median']['one_at_a_time']
        rows.append(row)
        print(f"N = {n:3d}: one drone at a time {row['median']['one_at_a_time']:.2f}x, one pass "
              f"{row['median']['one_pass']:.2f}x ({row['speed_up']:.2f}x), trajectories "
              f"{'identical' if row['identical'] else 'DIFFER'}", flush=True)
    if args.json:
        data = {'machine': f'{os.cpu_count()} cores, {platform.processor() or platform.machine()}',
                'date': time.strftime('%Y-%m-%d'), 'command': 'python benchmarks/'
                'bench_shield_batch.py ' + ' '.join(argv or sys.argv[1:]), 'rows': rows}
        args.json.write_text(json.dumps(data, indent=1) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
