"""``ros2 run swarm_sim experiment``: the thesis's Chapter 4 experiments as rerunnable commands.

``noise-sweep``: every controller flies the deployment scenario at every test noise sigma, T
trials each, the noise injected through each drone's relay (thesis Figure 4.3). ``scale``: the
controllers fly N = 5..9 drones (and the scaled model further; Figures 4.1 / 4.2).

Trial t uses seed ``seed + t`` for every controller and sigma, so controllers meet the same
noise draws. Results go to ``trials.csv`` one row per trial as it finishes; a rerun with the
same ``--output`` skips the trials already there (resumable). ``summary.json`` has means and
95 % confidence intervals (Student t) per controller and sigma (or N), and the figures are PNGs.
``--transport inproc`` (default) runs the cores without ROS on ``--workers`` processes;
``--transport ros`` starts the real graph (``swarm_up --compose``) for every trial.
"""

import argparse
import csv
import hashlib
import json
import math
import os
from pathlib import Path
import re
import subprocess
import sys
import tempfile

import numpy as np


FIELDS = ('controller', 'model', 'sigma', 'n_drones', 'trial', 'seed', 'episode_reward',
          'collisions', 'collided', 'first_collision_time_s', 'drones_at_goal',
          'all_at_goal', 'mean_time_to_goal_s', 'centroid_goal_distance_m',
          'max_goal_distance_m', 'wall_time_s')
# Two-sided 95 % Student t quantiles by degrees of freedom (1..30); beyond, the normal 1.96.
_T95 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
        2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
        2.060, 2.056, 2.052, 2.048, 2.045, 2.042)


FILTERED = '+kf'       # suffix: the observations go through the Kalman filter
SHIELDED = '+shield'   # suffix: the commands go through the safety shield


def controller_spec(text):
    """Return (controller, model) of ``boids``, ``boids:PRESET``, ``gnn_NAME``, ``gnn:PATH``.

    A ``+kf`` suffix (``gnn_noise+kf``) filters the controller's observations with
    :class:`swarm_sim.perception.ObservationFilter` tuned to each trial's sigma; a ``+shield``
    suffix checks its commands with the safety shield (:mod:`swarm_sim.safety`, default
    parameters); ``gnn_noise+kf+shield`` does both. The suffixes stay on the controller
    (``gnn+kf+shield``), so the rows and plots keep the variants apart.
    """
    base, filtered, shielded = split_suffixes(text)
    if re.search(r'\+[A-Za-z]+$', base):   # not in a path: gnn:/runs/a+b/model.pt
        raise argparse.ArgumentTypeError(
            f'controller {text!r}: unknown or repeated suffix; use +kf and/or +shield, once each')
    if filtered or shielded:
        controller, model = controller_spec(base)
        return controller + suffixes(filtered, shielded), model
    if text == 'boids':
        return 'boids', 'default'
    if text.startswith('boids:'):
        return 'boids', text.split(':', 1)[1]
    if text.startswith('gnn:'):
        return 'gnn', text.split(':', 1)[1]
    if text.startswith('gnn_'):
        return 'gnn', text
    raise argparse.ArgumentTypeError(
        f'controller {text!r}: use boids, boids:PRESET, gnn_NAME (a shipped model) or gnn:PATH, '
        'with +kf to filter the observations and/or +shield for the safety shield')


def split_suffixes(text):
    """Return (text without its suffixes, +kf given, +shield given), in either order.

    ``gnn+kf+shield`` -> ``('gnn', True, True)``.
    """
    found = {FILTERED: False, SHIELDED: False}
    while True:
        suffix = next((s for s in found if text.endswith(s) and not found[s]), None)
        if suffix is None:
            return text, found[FILTERED], found[SHIELDED]
        text, found[suffix] = text[:-len(suffix)], True


def suffixes(filtered, shielded):
    """Return the canonical suffix text: ``+kf``, ``+shield``, ``+kf+shield`` or ``''``."""
    return (FILTERED if filtered else '') + (SHIELDED if shielded else '')


def mean_ci(values):
    """Return (mean, half-width of the 95 % confidence interval) of ``values``."""
    values = np.asarray([v for v in values if v is not None and math.isfinite(v)], float)
    if len(values) == 0:
        return None, None
    if len(values) == 1:
        return float(values[0]), 0.0
    df = len(values) - 1
    t = _T95[df - 1] if df <= len(_T95) else 1.96
    return float(values.mean()), float(t * values.std(ddof=1) / math.sqrt(len(values)))


def trial_row(controller, model, sigma, n_drones, trial, seed, summary, final_position,
              goal):
    """Return the CSV row of one finished episode."""
    goal_distance = np.asarray(summary['final_goal_distance_m'], float)
    reached = [d['time_to_goal_s'] for d in summary['per_drone'] if d['reached_goal']]
    centroid = np.linalg.norm(final_position[:, :2].mean(axis=0) - np.asarray(goal)[:2])
    return {
        'controller': controller, 'model': model, 'sigma': sigma, 'n_drones': n_drones,
        'trial': trial, 'seed': seed, 'episode_reward': summary['episode_reward'],
        'collisions': summary['collisions'], 'collided': int(summary['collisions'] > 0),
        'first_collision_time_s': summary.get('first_collision_time_s'),
        'drones_at_goal': summary['drones_at_goal'],
        'all_at_goal': int(summary['drones_at_goal'] == n_drones),
        'mean_time_to_goal_s': float(np.mean(reached)) if reached else None,
        'centroid_goal_distance_m': float(centroid),
        'max_goal_distance_m': float(goal_distance.max()),
        'wall_time_s': summary['wall_time_s'],
    }


_WORKER = {}   # per worker process: the scenario file and the policies loaded so far


def _init_worker(scenario_file):
    import torch

    torch.set_num_threads(1)
    _WORKER['scenario_file'] = scenario_file
    _WORKER['policies'] = {}


def _run_inproc(task):
    """Run one trial in a worker process; return its CSV row."""
    from swarm_sim.bringup import policy_factory
    from swarm_sim.episode import run_episode
    from swarm_sim.noise import NoiseParams
    from swarm_sim.safety import SafetyParams
    from swarm_sim.scenario import load_scenario

    controller, model, sigma, n_drones, trial, seed, duration = task
    kind, filtered, shielded = split_suffixes(controller)
    key = (kind, model)
    if key not in _WORKER['policies']:
        _WORKER['policies'][key] = policy_factory(kind)(model)
    overrides = {'n_drones': n_drones, 'seed': seed}
    if duration:
        overrides['duration_s'] = duration
    scenario = load_scenario(_WORKER['scenario_file'], overrides)
    result = run_episode(scenario, _WORKER['policies'][key], NoiseParams.uniform_sigma(sigma),
                         filter_sigma=sigma if filtered else 0.0,
                         safety=SafetyParams() if shielded else None)
    summary = {**result.metrics, 'wall_time_s': result.wall_time_s}
    row = trial_row(controller, model, sigma, n_drones, trial, seed, summary,
                    result.position[-1], scenario.goal)
    return row, result.position


def _run_ros(task, scenario_file, out_dir, goal):
    controller, model, sigma, n_drones, trial, seed, duration = task
    kind, filtered, shielded = split_suffixes(controller)
    with tempfile.TemporaryDirectory(dir=out_dir, prefix='.trial.') as run_dir:
        command = [sys.executable, '-m', 'swarm_sim.swarm_up', '--quiet', '--compose',
                   '--scenario', str(scenario_file), '--drones', str(n_drones), '--controller',
                   kind, '--model', model, '--noise', repr(sigma), '--seed', str(seed),
                   '--output', run_dir]
        if filtered:
            command += ['--filter-sigma', repr(sigma)]
        if shielded:
            command += ['--shield']
        if duration:
            command += ['--duration', repr(duration)]
        result = subprocess.run(command, capture_output=True, text=True, timeout=1800)
        if result.returncode != 0:
            raise RuntimeError(f'swarm_up failed for {task}: {result.stderr.strip()[-500:]}')
        summary = json.loads((Path(run_dir) / 'summary.json').read_text())
        position = np.load(Path(run_dir) / 'states.npz')['position']
    return trial_row(controller, model, sigma, n_drones, trial, seed, summary,
                     position[-1], goal), position


def _read_done(csv_path):
    if not csv_path.exists():
        return []
    with csv_path.open(newline='') as stream:
        return list(csv.DictReader(stream))


def _key(row):
    return (row['controller'], row['model'], f'{float(row["sigma"]):.6g}',
            int(row['n_drones']), int(row['trial']))


def run_trials(tasks, args, scenario_file, out_dir, goal, keep_positions=()):
    """Run the tasks not in ``trials.csv`` yet; return all rows and kept trajectories."""
    from tqdm import tqdm

    csv_path = out_dir / 'trials.csv'
    done = _read_done(csv_path)
    finished = {_key(r) for r in done}
    todo = [t for t in tasks if _key({'controller': t[0], 'model': t[1], 'sigma': t[2],
                                      'n_drones': t[3], 'trial': t[4]}) not in finished]
    positions = {}
    new_file = not csv_path.exists()
    with csv_path.open('a', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=FIELDS)
        if new_file:
            writer.writeheader()
        bar = tqdm(total=len(tasks), initial=len(tasks) - len(todo), unit='trial',
                   desc=args.command, disable=args.quiet, file=sys.stderr)

        def record(row, position):
            writer.writerow(row)
            stream.flush()
            done.append({k: str(v) for k, v in row.items()})
            key = (row['controller'], row['model'], row['n_drones'])
            if key in keep_positions and key not in positions:
                positions[key] = position
            bar.update()

        if args.transport == 'ros':
            for task in todo:
                record(*_run_ros(task, scenario_file, out_dir, goal))
        elif args.workers > 1 and len(todo) > 1:
            import multiprocessing

            ctx = multiprocessing.get_context('spawn')
            with ctx.Pool(args.workers, _init_worker, (str(scenario_file),)) as pool:
                for row, position in pool.imap_unordered(_run_inproc, todo):
                    record(row, position)
        else:
            _init_worker(str(scenario_file))
            for task in todo:
                record(*_run_inproc(task))
        bar.close()
    return done, positions


def aggregate(rows, group_by):
    """Return per-group means and 95 % CIs of the trial metrics."""
    groups = {}
    for row in rows:
        key = (row['controller'], row['model'], float(row[group_by]))
        groups.setdefault(key, []).append(row)
    out = []
    for (controller, model, value), members in sorted(groups.items()):
        entry = {'controller': controller, 'model': model, group_by: value,
                 'trials': len(members)}
        for metric in ('episode_reward', 'collisions', 'collided', 'first_collision_time_s',
                       'drones_at_goal', 'all_at_goal', 'mean_time_to_goal_s',
                       'centroid_goal_distance_m', 'max_goal_distance_m'):
            values = [float(m[metric]) for m in members if m[metric] not in ('', 'None', None)]
            mean, ci = mean_ci(values)
            entry[metric] = {'mean': mean, 'ci95': ci, 'n': len(values)}
        out.append(entry)
    return out


def _label(controller, model):
    kind, filtered, shielded = split_suffixes(controller)
    label = 'boids' if kind == 'boids' and model == 'default' else \
        (model if kind == 'gnn' else f'boids:{model}')
    return label + suffixes(filtered, shielded)


def _file_label(controller, model):
    """Return the label as a file name, a model given as a path named by its file stem."""
    if os.sep in model:
        model = Path(model).stem
    return re.sub(r'[^\w.+-]', '_', _label(controller, model))


def plot_metric_lines(path, stats, x_key, panels, xlabel, title):
    """Plot one panel per (metric, ylabel) against ``x_key``, a line per controller + CI."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.0), dpi=110)
    controllers = sorted({(s['controller'], s['model']) for s in stats})
    for ax, (metric, ylabel) in zip(np.atleast_1d(axes), panels, strict=True):
        for controller, model in controllers:
            rows = sorted((s for s in stats if (s['controller'], s['model']) ==
                           (controller, model)), key=lambda s: s[x_key])
            x = np.array([s[x_key] for s in rows])
            mean = np.array([np.nan if s[metric]['mean'] is None else s[metric]['mean']
                             for s in rows])
            ci = np.array([0.0 if s[metric]['ci95'] is None else s[metric]['ci95']
                           for s in rows])
            line, = ax.plot(x, mean, marker='o', ms=3, label=_label(controller, model))
            ax.fill_between(x, mean - ci, mean + ci, color=line.get_color(), alpha=0.2)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _experiment_identity(out_dir, identity):
    """Refuse to mix two different experiments in one output folder."""
    path = out_dir / 'experiment.json'
    digest = hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:16]
    if path.exists():
        known = json.loads(path.read_text())
        if known.get('digest') != digest:
            raise ValueError(f'{out_dir} holds results of a different experiment ({path}); '
                             'give a new --output or remove the folder')
    else:
        path.write_text(json.dumps({**identity, 'digest': digest}, indent=2) + '\n')


def build_parser():
    """Return the command-line parser of the experiments."""
    parser = argparse.ArgumentParser(prog='ros2 run swarm_sim experiment',
                                     description=__doc__.split('\n\n')[0])
    sub = parser.add_subparsers(dest='command', required=True, metavar='EXPERIMENT')
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument('--scenario', default='deployment', help='scenario name or YAML path')
    common.add_argument('--trials', type=int, default=20, help='trials per point')
    common.add_argument('--seed', type=int, default=0, help='seed of trial 0 (trial t: +t)')
    common.add_argument('--duration', type=float, default=None,
                        help="episode length [s]; default the scenario's")
    common.add_argument('--transport', choices=('inproc', 'ros'), default='inproc',
                        help='inproc: cores without ROS (fast); ros: the real graph per trial')
    common.add_argument('--workers', type=int, default=os.cpu_count() or 1,
                        help='parallel trials (inproc)')
    common.add_argument('--quiet', action='store_true', help='no progress bar')
    sweep = sub.add_parser('noise-sweep', parents=[common], help='thesis Figure 4.3',
                           formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    sweep.add_argument('--controllers', nargs='+', type=controller_spec,
                       default=[controller_spec(c) for c in ('gnn_clean', 'gnn_noise', 'boids')],
                       help='boids, boids:PRESET, gnn_NAME or gnn:PATH; a +kf suffix '
                            "(gnn_noise+kf) Kalman-filters the controller's observations, "
                            "assuming the trial's sigma; +shield (gnn_noise+kf+shield) checks "
                            'its commands with the safety shield')
    sweep.add_argument('--sigmas', nargs='+', type=float,
                       default=[round(0.1 * i, 1) for i in range(11)], help='test noise sigmas')
    sweep.add_argument('--drones', type=int, default=5, help='drones per episode')
    sweep.add_argument('--output', default='results/noise_sweep', help='output folder')
    scale = sub.add_parser('scale', parents=[common], help='thesis Figures 4.1 / 4.2',
                           formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    scale.add_argument('--controllers', nargs='+', type=controller_spec,
                       default=[controller_spec(c) for c in ('gnn_clean', 'gnn_noise', 'boids')],
                       help='controllers flown at --drones')
    scale.add_argument('--drones', nargs='+', type=int, default=[5, 6, 7, 8, 9],
                       help='drone counts')
    scale.add_argument('--scaled', type=controller_spec, default=controller_spec('gnn_scaled'),
                       help='the controller trained on several drone counts')
    scale.add_argument('--scaled-drones', nargs='+', type=int,
                       default=[5, 6, 7, 8, 9, 10, 12, 15, 20], help='drone counts for --scaled')
    scale.add_argument('--sigma', type=float, default=0.0, help='test noise sigma')
    scale.add_argument('--output', default='results/scale', help='output folder')
    return parser


def _validate(args):
    if args.trials < 1:
        raise ValueError(f'--trials {args.trials}: give at least 1')
    if args.workers < 1:
        raise ValueError(f'--workers {args.workers}: give at least 1')
    sigmas = args.sigmas if args.command == 'noise-sweep' else [args.sigma]
    if any(not math.isfinite(s) or s < 0 for s in sigmas):
        raise ValueError('sigmas must be finite numbers >= 0')
    counts = args.drones if args.command == 'scale' else [args.drones]
    if args.command == 'scale':
        counts = counts + args.scaled_drones
    if any(n < 1 for n in counts):
        raise ValueError('drone counts must be >= 1')
    from swarm_sim.bringup import policy_factory

    controllers = list(args.controllers) + ([args.scaled] if args.command == 'scale' else [])
    for controller, model in controllers:
        try:
            policy_factory(split_suffixes(controller)[0])(model)
        except Exception as error:  # noqa: BLE001 - each policy has its own error types
            raise ValueError(f'controller {controller} ({model}): {error}') from None


def main(argv=None):
    """Entry point; returns the exit status."""
    args = build_parser().parse_args(argv)
    from swarm_sim.resources import scenario_path
    from swarm_sim.scenario import load_scenario

    try:
        _validate(args)
        scenario_file = scenario_path(args.scenario)
        scenario = load_scenario(scenario_file)
        out_dir = Path(args.output)
        out_dir.mkdir(parents=True, exist_ok=True)
        identity = {k: v for k, v in vars(args).items()
                    if k not in ('workers', 'quiet', 'output', 'transport')}
        identity['scenario_text'] = Path(scenario_file).read_text()
        _experiment_identity(out_dir, identity)
    except (ValueError, FileNotFoundError, OSError) as error:
        print(f'error: {error}', file=sys.stderr)
        return 2
    duration = args.duration
    seeds = [args.seed + t for t in range(args.trials)]
    if args.command == 'noise-sweep':
        tasks = [(c, m, s, args.drones, t, seed, duration) for c, m in args.controllers
                 for s in args.sigmas for t, seed in enumerate(seeds)]
        rows, _ = run_trials(tasks, args, scenario_file, out_dir, scenario.goal)
        stats = aggregate(rows, 'sigma')
        plot_metric_lines(out_dir / 'noise_sweep.png', stats, 'sigma',
                          [('episode_reward', 'episode reward (Eq. 4.2, / N)'),
                           ('collided', 'trials with a collision'),
                           ('mean_time_to_goal_s', 'mean time to goal [s]')],
                          'test noise sigma [m, m/s]',
                          f'{scenario.name}, {args.drones} drones, {args.trials} trials per '
                          'point (95 % CI)')
        figure = out_dir / 'noise_sweep.png'
    else:
        points = [(c, m, n) for c, m in args.controllers for n in args.drones]
        points += [(*args.scaled, n) for n in args.scaled_drones]
        tasks = [(c, m, args.sigma, n, t, seed, duration) for c, m, n in points
                 for t, seed in enumerate(seeds)]
        rows, positions = run_trials(tasks, args, scenario_file, out_dir, scenario.goal,
                                     keep_positions=set(points))
        stats = aggregate(rows, 'n_drones')
        plot_metric_lines(out_dir / 'scale.png', stats, 'n_drones',
                          [('episode_reward', 'episode reward (Eq. 4.2, / N)'),
                           ('collisions', 'collisions per episode'),
                           ('centroid_goal_distance_m', 'final centroid-goal distance [m]')],
                          'drones N', f'{scenario.name}, noise {args.sigma:g}, '
                          f'{args.trials} trials per point (95 % CI)')
        _plot_scale_trajectories(out_dir, positions, scenario)
        figure = out_dir / 'scale.png'
    summary = {'experiment': args.command, 'scenario': scenario.name, 'trials': args.trials,
               'transport': args.transport, 'points': stats}
    (out_dir / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    print(f'{len(rows)} trials; results in {out_dir} (trials.csv, summary.json, {figure.name})')
    return 0


def _plot_scale_trajectories(out_dir, positions, scenario):
    from swarm_sim.run_output import plot_trajectories
    from swarm_sim.world import world_arrays

    world = world_arrays(scenario)
    folder = out_dir / 'trajectories'
    folder.mkdir(exist_ok=True)
    for (controller, model, n), position in positions.items():
        plot_trajectories(folder / f'{_file_label(controller, model)}_n{n}.png', position,
                          world, title=f'{_label(controller, model)}, N = {n}')


if __name__ == '__main__':
    sys.exit(main())
