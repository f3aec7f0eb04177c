"""Speed of the in-process runner against its own physics + PID core, per drone or batched.

The in-process runner (``swarm_up --transport inproc``, the experiments, DAgger) flies every
drone's relay, filter, policy, shield and PID around the physics. This benchmark flies the
deployment scenario with N drones (the thesis layout for N) for ``--seconds`` of sim time and
reports, per N, the real-time factor (sim time / wall time) of

- ``core``: the physics + PID core alone at a constant formation velocity
  (``bench_physics.run_once``, 4 s at most: the floor the runner cannot beat);
- ``per_drone``: the runner as the controller nodes call the policy, once per drone a tick;
- ``batched``: the runner with one policy call for the swarm a tick (``LoopParams.batched``);

with the share of the runner's wall time spent in the policy. The runner's figures time its
flight loop, as the core's do (``*_whole_call``: the whole ``fly`` call, building the physics
world included, as ``swarm_up --transport inproc`` reports it). The three alternate within each
repeat; ratios to the core are taken within a repeat and reported as medians, so a slow spell
of the machine cancels out.

Usage:
    python benchmarks/bench_inproc.py [--sizes 5 20 50 100] [--repeats 3] [--seconds 4]
        [--noise 0.8] [--json benchmarks/inproc.json]
"""

import argparse
import json
import os
from pathlib import Path
import platform
import statistics
import sys
import time

from bench_physics import run_once  # this folder is the script's first sys.path entry
import numpy as np


class _Timed:
    """A policy wrapper that adds up the wall time of ``command`` (and ``see_truth``)."""

    def __init__(self, policy):
        self.policy = policy
        self.uses_uncertainty = getattr(policy, 'uses_uncertainty', False)
        self.seconds = 0.0

    def command(self, **inputs):
        started = time.perf_counter()
        try:
            return self.policy.command(**inputs)
        finally:
            self.seconds += time.perf_counter() - started


def fly_once(n, seconds, noise, batched, policy):
    """Return (real-time factor, policy's share, metrics, whole-call real-time factor).

    The real-time factor and the policy's share are of the flight loop, as the core's figure is
    (``run_once`` builds its world before the clock starts); the whole call's also counts
    building the physics world (about 0.3 s for 100 drones).
    """
    from swarm_sim.core.episode import fly, LoopParams
    from swarm_sim.core.resources import scenario_path
    from swarm_sim.core.safety import SafetyParams
    from swarm_sim.core.scenario import load_scenario
    from swarm_sim.core.spec import EpisodeSpec, noisy_spec

    scenario = load_scenario(scenario_path('deployment'),
                             {'n_drones': n, 'duration_s': seconds, 'seed': 1})
    spec = noisy_spec(noise, 'cv', SafetyParams()) if noise else EpisodeSpec(
        safety=SafetyParams())
    timed = _Timed(policy)
    result = fly(scenario, timed, spec, loop=LoopParams(batched=batched))
    return (seconds / result.flight_time_s, timed.seconds / result.flight_time_s,
            result.metrics, seconds / result.wall_time_s)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('--sizes', type=int, nargs='+', default=[5, 20, 50, 100],
                        help='drone counts')
    parser.add_argument('--repeats', type=int, default=3, help='repeats per size')
    parser.add_argument('--seconds', type=float, default=4.0, help='sim time per flight [s]')
    parser.add_argument('--noise', type=float, default=0.0,
                        help='relay sigma [m, m/s]; > 0 flies gnn_robust filtered at it')
    parser.add_argument('--json', type=Path, help='write every run and the medians here')
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.seconds <= 0 or any(n < 1 for n in args.sizes):
        sys.exit('bench_inproc: --repeats >= 1, --seconds > 0 and sizes >= 1, please')
    import torch

    from swarm_sim.tools.plugins import policy_factory

    torch.set_num_threads(1)
    policy = policy_factory('gnn')('gnn_robust' if args.noise else 'gnn_general_fast')
    rows = []
    print(f'deployment scenario, {args.seconds:g} s sim time, noise {args.noise:g}, '
          f'{args.repeats} repeats; real-time factor, median (ratio to the core)')
    print(f'{"N":>4} {"core":>8} {"per drone":>18} {"batched":>18} {"policy share":>14}')
    for n in args.sizes:
        runs = []
        for _ in range(args.repeats):
            # the core's formation reaches the sphere after about 5 s: time 4 s of it
            rate, _, _ = run_once(n, min(args.seconds, 4.0), False)
            core = rate / (n * 240)
            per_drone = fly_once(n, args.seconds, args.noise, False, policy)
            batched = fly_once(n, args.seconds, args.noise, True, policy)
            runs.append({'core': core, 'per_drone': per_drone[0], 'batched': batched[0],
                         'policy_share_per_drone': per_drone[1],
                         'policy_share_batched': batched[1],
                         'per_drone_ratio': per_drone[0] / core,
                         'batched_ratio': batched[0] / core,
                         'per_drone_whole_call': per_drone[3], 'batched_whole_call': batched[3],
                         'batched_whole_call_ratio': batched[3] / core,
                         'collisions': [per_drone[2]['collisions'], batched[2]['collisions']]})
        med = {k: statistics.median(r[k] for r in runs) for k in runs[0]
               if k != 'collisions'}
        rows.append({'n_drones': n, 'median': med, 'runs': runs})
        print(f'{n:>4} {med["core"]:>7.1f}x {med["per_drone"]:>7.2f}x '
              f'({med["per_drone_ratio"]:.3f}) {med["batched"]:>7.2f}x '
              f'({med["batched_ratio"]:.3f})  {med["policy_share_per_drone"]:>5.0%} -> '
              f'{med["policy_share_batched"]:.0%}')
    if args.json:
        args.json.write_text(json.dumps({
            'benchmark': 'in-process runner real-time factor, per drone and batched, against '
                         'the physics + PID core',
            'command': 'python benchmarks/bench_inproc.py ' + ' '.join(argv or sys.argv[1:]),
            'seconds': args.seconds, 'noise': args.noise, 'repeats': args.repeats,
            'machine': {'python': platform.python_version(), 'platform': platform.platform(),
                        'cpus': os.cpu_count(), 'torch': torch.__version__,
                        'numpy': np.__version__},
            'results': rows}, indent=1) + '\n')


if __name__ == '__main__':
    main()
