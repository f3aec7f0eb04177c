"""
Filter and shield variants under perception noise, on the deployment scenario (in-process).

    python benchmarks/bench_noise_variants.py [--seeds 600:640] [--sigma 0.8] \
        [--model gnn_robust] [--variants kf,imm,imm-nohandover] [--workers 2] \
        [--at-times 4,6,8,10,12] [--duration 12] [--json benchmarks/noise_variants_tune.json]

Each variant is a filter motion model (``cv``: the constant-velocity Kalman filter, ``kf0.5``
and the like at another process noise than its 3 m/s^1.5; ``imm``: the interacting multiple
model filter, ``swarm_sim.core.perception``) and shield settings
(``swarm_sim.core.safety.SafetyParams``: the sigma rule as shipped, variants of it, the chance
constraint ``ccEPSILON``, or no shield). Every variant flies the same seeds (the relays'
noise draws are the seed's), and the table gives, per variant, the trials without a contact,
the mean number of drones at the goal and the mean reward (Eq. 4.2): the trade-off curve of
contact-free against at-goal that issue 29 asks for. Seeds 600-639 are the tune seeds of
docs/noise.md; 1000-1039 the held-out ones.

The arrival timeline beside it counts the drones within the goal tolerance at the
``--at-times`` [s] of the flight (those beyond the episode's end are left out): whether a swarm
that ends outside the tolerance is stuck there or still on its way. ``--duration`` flies
longer episodes than the scenario's 12 s to see where the timeline goes (the table's
contact-free and at-goal columns are then those of the longer flight).
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import json
from pathlib import Path
import sys
import time

from bench_tracker import parse_seeds  # this folder is the script's first sys.path entry
import numpy as np
from tqdm import tqdm


#: name -> (filter motion, SafetyParams overrides[, the 'cv' filter's process noise [m/s^1.5]
#: instead of perception.ACCEL_SIGMA])
VARIANTS = {
    'kf': ('cv', {}),
    'kf1': ('cv', {}, 1.0),
    'kf0.5': ('cv', {}, 0.5),
    'kf0.3': ('cv', {}, 0.3),
    'kf0.2': ('cv', {}, 0.2),
    'imm': ('imm', {}),
    'imm-nohandover': ('imm', {'handover_radius': 0.0}),
    'imm-nohandover-s1.5': ('imm', {'handover_radius': 0.0, 'sigmas': 1.5}),
    'imm-nohandover-s2.5': ('imm', {'handover_radius': 0.0, 'sigmas': 2.5}),
    'imm-handover1.5': ('imm', {'handover_sigmas': 1.5}),
    'imm-handover2': ('imm', {'handover_sigmas': 2.0}),
    'imm-d0.3': ('imm', {'distance': 0.3}),
    'imm-noshield': ('imm', {'distance': 0.0}),
    'kf-noshield': ('cv', {'distance': 0.0}),
    # the chance constraint at several epsilons (SafetyParams.epsilon; no hand-over)
    'imm-cc0.002': ('imm', {'epsilon': 0.002}),
    'imm-cc0.005': ('imm', {'epsilon': 0.005}),
    'imm-cc0.01': ('imm', {'epsilon': 0.01}),
    'imm-cc0.02': ('imm', {'epsilon': 0.02}),
    'kf-cc0.005': ('cv', {'epsilon': 0.005}),
    # the follow credit cut by fewer velocity stds (SafetyParams.credit_scale; 1: as shipped)
    'kf-credit0.5': ('cv', {'credit_scale': 0.5}),
    'kf-credit0': ('cv', {'credit_scale': 0.0}),
    'imm-credit0.5': ('imm', {'credit_scale': 0.5}),
    'imm-credit0': ('imm', {'credit_scale': 0.0}),
}

_WORKER = {}


def parse_times(text):
    """Return the sorted times [s] of a comma-separated ``text`` (argparse type)."""
    try:
        times = sorted(float(t) for t in text.split(','))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f'times must be numbers like 4,6,8, got {text!r}') from None
    if not times or times[0] < 0:
        raise argparse.ArgumentTypeError(f'times must be >= 0, got {text!r}')
    return times


def _init(model):
    import torch

    from swarm_sim.core import perception
    from swarm_sim.tools.plugins import policy_factory

    torch.set_num_threads(1)
    _WORKER['policy'] = policy_factory('gnn')(model)
    _WORKER['accel_sigma'] = perception.ACCEL_SIGMA


def _fly(task):
    from swarm_sim.core import perception
    from swarm_sim.core.episode import fly
    from swarm_sim.core.resources import scenario_path
    from swarm_sim.core.safety import SafetyParams
    from swarm_sim.core.scenario import load_scenario
    from swarm_sim.core.spec import noisy_spec

    variant, sigma, seed, duration, at_times = task
    motion, safety, *process = VARIANTS[variant]
    perception.ACCEL_SIGMA = process[0] if process else _WORKER['accel_sigma']
    overrides = {'seed': seed} | ({'duration_s': duration} if duration else {})
    scenario = load_scenario(scenario_path('deployment'), overrides)
    result = fly(scenario, _WORKER['policy'], noisy_spec(sigma, motion, SafetyParams(**safety)))
    m = result.metrics
    return {'variant': variant, 'seed': seed, 'collisions': int(m['collisions']),
            'drones_at_goal': int(m['drones_at_goal']), 'episode_reward': m['episode_reward'],
            'min_pair_distance_m': m.get('min_pair_distance_m'),
            'first_collision_time_s': m.get('first_collision_time_s'),
            'at_goal_by': at_goal_by(result, scenario, at_times)}


def at_goal_by(result, scenario, at_times):
    """Return {time: drones within the goal tolerance at that time} for the times flown."""
    goal = np.asarray(scenario.goal, dtype=float)[:2]
    inside = (np.linalg.norm(result.position[:, :, :2] - goal, axis=2)
              <= scenario.goal_tolerance).sum(axis=1)
    last = result.t[-1] + 1e-9
    return {f'{t:g}': int(inside[min(np.searchsorted(result.t, t - 1e-9), len(result.t) - 1)])
            for t in at_times if t <= last}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[1].strip(),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--seeds', default='600:640', type=parse_seeds,
                        help='seeds START:STOP (default 600:640, the tune seeds)')
    parser.add_argument('--sigma', type=float, default=0.8, help='noise sigma [m, m/s]')
    parser.add_argument('--model', default='gnn_robust', help='GNN checkpoint name or path')
    parser.add_argument('--variants', default=','.join(VARIANTS),
                        help=f"comma-separated, of: {', '.join(VARIANTS)}")
    parser.add_argument('--workers', type=int, default=2, help='worker processes')
    parser.add_argument('--at-times', default='4,6,8,10,12', type=parse_times,
                        help='times [s] of the arrival timeline (default 4,6,8,10,12)')
    parser.add_argument('--duration', type=float, default=0.0,
                        help="episode length [s] (default 0: the scenario's 12 s)")
    parser.add_argument('--json', type=Path, help='write every trial and the table here')
    args = parser.parse_args(argv)
    variants = args.variants.split(',')
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        sys.exit(f"bench_noise_variants: unknown variant {unknown[0]!r}; "
                 f"choose from {', '.join(VARIANTS)}")
    if args.duration < 0:
        sys.exit(f'bench_noise_variants: --duration must be >= 0, got {args.duration:g}')
    tasks = [(v, args.sigma, s, args.duration, args.at_times)
             for v in variants for s in args.seeds]
    started = time.perf_counter()
    with ProcessPoolExecutor(args.workers, initializer=_init, initargs=(args.model,)) as pool:
        trials = list(tqdm(pool.map(_fly, tasks), total=len(tasks), unit='trial'))
    table = []
    for v in variants:
        rows = [t for t in trials if t['variant'] == v]
        table.append({'variant': v, 'motion': VARIANTS[v][0], 'safety': VARIANTS[v][1],
                      'accel_sigma': VARIANTS[v][2] if len(VARIANTS[v]) > 2 else None,
                      'trials': len(rows),
                      'contact_free': sum(r['collisions'] == 0 for r in rows),
                      'mean_at_goal': float(np.mean([r['drones_at_goal'] for r in rows])),
                      'mean_reward': float(np.mean([r['episode_reward'] for r in rows])),
                      'mean_at_goal_by': {t: float(np.mean([r['at_goal_by'][t] for r in rows]))
                                          for t in rows[0]['at_goal_by']}})
    print(f'{args.model}, sigma {args.sigma:g}, seeds {args.seeds.start}-{args.seeds.stop - 1} '
          f'({time.perf_counter() - started:.0f} s)')
    print('| variant | filter | shield overrides | contact-free | at goal (of 5) | reward |')
    print('|---|---|---|---|---|---|')
    for row in table:
        print(f"| {row['variant']} | {row['motion']} | {row['safety'] or 'defaults'} | "
              f"{row['contact_free']}/{row['trials']} | {row['mean_at_goal']:.2f} | "
              f"{row['mean_reward']:.1f} |")
    print('\nArrival timeline, mean drones within the tolerance (of 5) at t [s]:')
    times = list(table[0]['mean_at_goal_by'])
    print('| variant | ' + ' | '.join(f't = {t}' for t in times) + ' |')
    print('|---|' + '---|' * len(times))
    for row in table:
        print(f"| {row['variant']} | "
              + ' | '.join(f"{row['mean_at_goal_by'][t]:.2f}" for t in times) + ' |')
    if args.json:
        from swarm_sim.tools.run_output import _atomic_write

        args.json.parent.mkdir(parents=True, exist_ok=True)
        out = {'date': time.strftime('%Y-%m-%d'), 'model': args.model, 'sigma': args.sigma,
               'seeds': [args.seeds.start, args.seeds.stop], 'duration_s': args.duration or 12.0,
               'table': table, 'trials': trials}
        _atomic_write(args.json, lambda tmp: Path(tmp).write_text(json.dumps(out, indent=1)))
        print(f'wrote {args.json}')


if __name__ == '__main__':
    main()
