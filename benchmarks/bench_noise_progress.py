"""
Where a noisy swarm loses its way to the goal: the policy's command against the shield's.

    python benchmarks/bench_noise_progress.py [--model gnn_robust] [--motion cv] \
        [--sigma 0.8] [--seeds 600:620] [--workers 2] [--json results/progress.json]

Flies the deployment scenario in-process, one drone at a time as the controller nodes do
(filter, policy, shield, clip), and logs every drone's controller tick: the component along
the direction to its perceived goal of the policy's command, of the command after the safety
shield, and of the drone's own velocity [m/s]. Averaged over 2 s bins of the flight, the
three say whether a swarm that arrives late is slow because its policy asks for little or
because the shield takes it back (the shield keeps the speed it is asked for where it can,
sliding along its margins, so the loss is in direction rather than in speed). The noise-free
flight of the same model is printed beside it. Seeds 600-639 are docs/noise.md's tune seeds.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import json
from pathlib import Path
import sys

from bench_tracker import parse_seeds  # this folder is the script's first sys.path entry
import numpy as np


BIN_S = 2.0   # [s] width of the time bins


def _fly(task):
    """Fly one seed; return the (tick, drone) rows (t, policy, shielded, own) along the goal."""
    model, motion, sigma, seed = task
    import torch

    from swarm_sim.core.episode import fly
    import swarm_sim.core.pipeline as pipeline
    from swarm_sim.core.resources import scenario_path
    from swarm_sim.core.safety import SafetyParams, shield
    from swarm_sim.core.scenario import load_scenario
    from swarm_sim.core.spec import noisy_spec
    from swarm_sim.tools.plugins import policy_factory

    torch.set_num_threads(1)
    rows = []
    tick = {'n': 0}

    def logged_shield(velocity, drone_id, view, params):   # DronePipeline.guard's shield
        out = shield(velocity, drone_id, view, params)
        here = np.asarray(view.own, dtype=float)
        to_goal = np.asarray(view.goal, dtype=float)[:2] - here[:2]
        along = to_goal / max(float(np.linalg.norm(to_goal)), 1e-9)
        rows.append((tick['n'], float(np.asarray(velocity)[:2] @ along), float(out @ along),
                     float(here[2:4] @ along)))
        tick['n'] += 1
        return out

    pipeline.shield = logged_shield
    scenario = load_scenario(scenario_path('deployment'), {'seed': seed})
    fly(scenario, policy_factory('gnn')(model),
        noisy_spec(sigma, motion if sigma else None, SafetyParams()))
    n = scenario.n_drones
    period = 1.0 / scenario.ctrl_hz
    return [(k // n * period, p, s, o) for k, p, s, o in rows]


def bins(rows, duration):
    """Return [{'from_s', 'to_s', 'policy', 'shielded', 'own'}] means per BIN_S bin."""
    rows = np.asarray(rows)
    out = []
    for start in np.arange(0.0, duration, BIN_S):
        inside = rows[(rows[:, 0] >= start) & (rows[:, 0] < start + BIN_S)]
        out.append({'from_s': float(start), 'to_s': float(start + BIN_S),
                    'policy': float(inside[:, 1].mean()), 'shielded': float(inside[:, 2].mean()),
                    'own': float(inside[:, 3].mean())})
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[1].strip(),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--model', default='gnn_robust', help='GNN checkpoint name or path')
    parser.add_argument('--motion', default='cv', choices=('cv', 'imm'),
                        help="the filter's motion model (default cv)")
    parser.add_argument('--sigma', type=float, default=0.8, help='noise sigma [m, m/s]')
    parser.add_argument('--seeds', default='600:620', type=parse_seeds,
                        help='seeds START:STOP (default 600:620, tune seeds)')
    parser.add_argument('--workers', type=int, default=2, help='worker processes')
    parser.add_argument('--json', type=Path, help='write the bins here')
    args = parser.parse_args(argv)
    if args.sigma <= 0:
        sys.exit(f'bench_noise_progress: --sigma must be > 0, got {args.sigma:g}')
    result = {'model': args.model, 'motion': args.motion,
              'seeds': [args.seeds.start, args.seeds.stop]}
    with ProcessPoolExecutor(args.workers) as pool:
        for sigma in (args.sigma, 0.0):
            tasks = [(args.model, args.motion, sigma, s) for s in args.seeds]
            rows = [r for seed_rows in pool.map(_fly, tasks) for r in seed_rows]
            result[f'sigma {sigma:g}'] = bins(rows, 12.0)
    print(f'{args.model}, {args.motion} filter, seeds {args.seeds.start}-{args.seeds.stop - 1}: '
          'mean components along the way to the goal [m/s]')
    print('| time [s] | ' + ' | '.join(f'sigma {s:g}: {k}' for s in (args.sigma, 0.0)
                                        for k in ('policy', 'shielded', 'own')) + ' |')
    print('|---|' + '---|' * 6)
    for i, row in enumerate(result[f'sigma {args.sigma:g}']):
        clean = result['sigma 0'][i]
        print(f"| {row['from_s']:g}-{row['to_s']:g} | "
              + ' | '.join(f'{r[k]:.2f}' for r in (row, clean)
                           for k in ('policy', 'shielded', 'own')) + ' |')
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1))
        print(f'wrote {args.json}')


if __name__ == '__main__':
    main()
