"""``ros2 run swarm_sim experiment``: the thesis's Chapter 4 experiments as rerunnable commands.

``noise-sweep``: every controller flies the deployment scenario at every test noise sigma, T
trials each, the noise injected through each drone's relay (thesis Figure 4.3). ``scale``: the
controllers fly N = 5..9 drones (and the scaled model further; Figures 4.1 / 4.2). Trial t uses
seed ``seed + t`` for every controller and sigma, so controllers meet the same noise draws.

``missions``: every controller flies the same generated missions (take-off, goals, obstacles
that appear, holds, landing; :mod:`swarm_sim.tools.experiment.missions`).

``generalization``: every controller flies the same E procedural scenarios
(:mod:`swarm_sim.core.procedural`: 3-12 drones, 0-3 obstacles, any goal and approach direction),
one per seed of a seed range (``heldout`` by default; the seed also seeds the noise), the Boids
expert (``boids:general_fast``, the rules the default GNN imitates) always among them as the
anchor. It reports the shares of contact-free episodes and of
episodes that end with every drone at the goal, with 95 % Wilson score intervals, overall, by
obstacle count and by drone count, the time until the last drone arrived (mean with a Student t
95 % CI, median), and plots the trajectories of a few failed episodes (``failures/``).

Results go to ``trials.csv`` one row per trial as it finishes; a rerun with the same
``--output`` skips the trials already there (resumable), and a folder holding another
experiment is refused. ``summary.json`` has means and 95 % confidence intervals (Student t) per
controller and sigma (or N), or the generalization shares above, and the figures are PNGs.
``--transport inproc`` (default) runs the cores without ROS on ``--workers`` processes, or with
``--ray ADDRESS`` on a running Ray cluster (docs/cluster.md; the same rows either way);
``--transport ros`` starts the real graph (``swarm_up --compose``) for every trial.

This module: the command line, its checks, and the experiments it runs.
"""

import argparse
import hashlib
import json
import math
import os
from pathlib import Path
import sys

from swarm_sim.tools.experiment.plots import (
    _FailurePlots,
    _plot_scale_trajectories,
    plot_generalization,
    plot_metric_lines,
)
from swarm_sim.tools.experiment.rows import (
    _print_table,
    aggregate,
    FIELDS,
    GENERALIZATION_FIELDS,
    NEAR_MISS_M,
    summarize_generalization,
)
from swarm_sim.tools.experiment.runner import (
    _read_done,
    _run_tasks,
    _upgrade_columns,
    Episode,
    generalization_table,
    procedural_scenario,
    run_trials,
    Trial,
)
from swarm_sim.tools.experiment.specs import (
    ANCHOR,
    controller_spec,
    DEFAULT_GNN,
    SHIELDED,
    split_suffixes,
)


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
    common = argparse.ArgumentParser(add_help=False)   # the experiments on one scenario file
    common.add_argument('--scenario', default='deployment', help='scenario name or YAML path')
    common.add_argument('--trials', type=int, default=20, help='trials per point')
    common.add_argument('--seed', type=int, default=0, help='seed of trial 0 (trial t: +t)')
    running = argparse.ArgumentParser(add_help=False)   # every experiment
    running.add_argument('--duration', type=float, default=None,
                         help="episode length [s]; default the scenario's")
    running.add_argument('--transport', choices=('inproc', 'ros'), default='inproc',
                         help='inproc: cores without ROS (fast); ros: the real graph per trial')
    running.add_argument('--workers', type=int, default=os.cpu_count() or 1,
                         help='parallel trials (inproc)')
    running.add_argument('--ray', metavar='ADDRESS', default=None,
                         help='run the inproc trials on this running Ray cluster instead of '
                              '--workers processes: HOST:PORT of its head (ray start --head '
                              'prints it) or auto (the one started on this machine); see '
                              'docs/cluster.md')
    running.add_argument('--batched', action='store_true',
                         help='inproc: one policy call for every drone of a trial per tick '
                              'instead of one per drone as on the ROS graph (several times '
                              'faster for the GNN; its commands equal the per-drone ones to '
                              'float rounding, so trajectories can part in the last digits)')
    running.add_argument('--quiet', action='store_true', help='no progress bar')
    sweep = sub.add_parser('noise-sweep', parents=[common, running], help='thesis Figure 4.3',
                           formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    sweep.add_argument('--controllers', nargs='+', type=controller_spec,
                       default=[controller_spec(c) for c in ('gnn_clean', 'gnn_noise', 'boids')],
                       help='boids, boids:PRESET, gnn_NAME or gnn:PATH; a +kf suffix '
                            "(gnn_noise+kf) Kalman-filters the controller's observations, "
                            "assuming the trial's sigma (+imm: with the interacting multiple "
                            'model filter); +shield (gnn_noise+kf+shield) checks '
                            'its commands with the safety shield')
    sweep.add_argument('--sigmas', nargs='+', type=float,
                       default=[round(0.1 * i, 1) for i in range(11)], help='test noise sigmas')
    sweep.add_argument('--drones', type=int, default=5, help='drones per episode')
    sweep.add_argument('--output', default='results/noise_sweep', help='output folder')
    scale = sub.add_parser('scale', parents=[common, running], help='thesis Figures 4.1 / 4.2',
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
    general = sub.add_parser(
        'generalization', parents=[running],
        help='procedural scenarios: contact-free and at-goal shares',
        description='Every controller flies the same procedural scenarios '
                    '(swarm_sim.core.procedural), '
                    "one per seed of --seeds, for the scenarios' 15 s unless --duration; the "
                    f'Boids expert ({ANCHOR}) is always flown as the anchor.',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    general.add_argument('--episodes', type=int, default=200,
                         help='procedural scenarios (episode k: seed k of the range)')
    general.add_argument('--seeds', choices=('heldout', 'tune', 'train', 'test'),
                         default='heldout',
                         help='seed range of the scenarios: training (DAgger) used train, '
                              'models and settings were chosen on tune, reports use heldout '
                              '(test: the test suite)')
    general.add_argument('--offset', type=int, default=0,
                         help='first seed: this far into the range')
    general.add_argument('--sigma', type=float, default=0.0,
                         help='test noise sigma (+kf filters assume it)')
    general.add_argument('--controllers', nargs='+', type=controller_spec,
                         default=[controller_spec(c) for c in
                                  (DEFAULT_GNN + SHIELDED, DEFAULT_GNN, ANCHOR)],
                         help='boids, boids:PRESET, gnn_NAME or gnn:PATH, with +kf (or +imm) '
                              f'and/or +shield as for noise-sweep; {ANCHOR} is always flown as '
                              'the anchor (added if not given)')
    general.add_argument('--failure-plots', type=int, default=4, metavar='K',
                         help='trajectory plots of up to K failed episodes per controller '
                              '(failures/)')
    general.add_argument('--output', default='results/generalization', help='output folder')
    missions = sub.add_parser(
        'missions', parents=[running],
        help='generated missions: legs arrived, contact-free and landed shares',
        description='Every controller flies the same generated missions '
                    '(swarm_sim.core.procedural.generate_mission: take-off, 3-6 legs of goals '
                    'anywhere, obstacles appearing and holds, landing), one per seed of --seeds '
                    '(from 500000 into the range); the Boids expert '
                    f'({ANCHOR}) is always flown as the anchor.',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    missions.add_argument('--episodes', type=int, default=100, help='generated missions')
    missions.add_argument('--seeds', choices=('heldout', 'tune', 'train', 'test'),
                          default='heldout', help='seed range of the missions')
    missions.add_argument('--offset', type=int, default=0,
                          help='first mission: this far into the missions of the range')
    missions.add_argument('--sigma', type=float, default=0.0,
                          help='test noise sigma (+kf filters assume it)')
    missions.add_argument('--controllers', nargs='+', type=controller_spec,
                          default=[controller_spec(c) for c in (DEFAULT_GNN + SHIELDED, ANCHOR)],
                          help='as for generalization; the default GNN shielded, as swarm_up '
                               'flies it')
    missions.add_argument('--output', default='results/missions', help='output folder')
    return parser


def _check_controllers(controllers):
    from swarm_sim.tools.plugins import policy_factory

    for controller, model in controllers:
        try:
            policy_factory(split_suffixes(controller)[0])(model)
        except Exception as error:  # noqa: BLE001 - each policy has its own error types
            raise ValueError(f'controller {controller} ({model}): {error}') from None


def _check_running(args):
    """Check the options of how the episodes fly (--transport, --ray, --batched)."""
    if args.batched and args.transport == 'ros':
        raise ValueError('--batched batches the policy calls of inproc episodes; on --transport '
                         'ros every controller node calls its own (drop one of them)')
    if args.ray is None:
        return
    if not args.ray.strip():
        raise ValueError('--ray: give the address of a Ray cluster (HOST:PORT) or auto')
    if args.transport == 'ros':
        raise ValueError('--ray runs the inproc episodes on a Ray cluster; it does not go with '
                         '--transport ros (drop one of them)')


def _validate(args):
    _check_running(args)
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
    _check_controllers(list(args.controllers)
                       + ([args.scaled] if args.command == 'scale' else []))


def _validate_generalization(args, base=0):
    """Check the generalization options (the controllers last: loading them takes a while).

    ``base``: where in the seed range ``--offset`` counts from (the missions' seeds).
    """
    from swarm_sim.core.procedural import SEED_RANGES

    size = SEED_RANGES[args.seeds][1] - base
    _check_running(args)
    if args.episodes < 1:
        raise ValueError(f'--episodes {args.episodes}: give at least 1')
    if not 0 <= args.offset < size:
        raise ValueError(f'--offset {args.offset}: the {args.seeds} range holds {size} seeds; '
                         f'give 0 .. {size - 1}')
    if args.offset + args.episodes > size:
        raise ValueError(f'--offset {args.offset} + --episodes {args.episodes} run past the '
                         f'{size} seeds of the {args.seeds} range')
    if not math.isfinite(args.sigma) or args.sigma < 0:
        raise ValueError(f'--sigma {args.sigma}: a sigma must be a finite number >= 0')
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise ValueError(f'--duration {args.duration}: give a positive number of seconds')
    if args.workers < 1:
        raise ValueError(f'--workers {args.workers}: give at least 1')
    if args.failure_plots < 0:
        raise ValueError(f'--failure-plots {args.failure_plots}: give 0 or more')
    _check_controllers(args.controllers)


_NOT_IDENTITY = ('workers', 'ray', 'quiet', 'output', 'transport', 'failure_plots')


def _prepare_output(args, fields, **identity):
    """Create the output folder; refuse one holding another experiment (ValueError).

    A ``trials.csv`` of this experiment with other columns than ``fields`` (an older version's)
    gets them (see :func:`_upgrade_columns`).
    """
    out_dir = Path(args.output)
    out_dir.mkdir(parents=True, exist_ok=True)
    # --batched is part of what an experiment is (its rows differ in the last digits); off,
    # it is left out, so folders from before the option resume.
    _experiment_identity(out_dir, {**{k: v for k, v in vars(args).items()
                                      if k not in _NOT_IDENTITY
                                      and not (k == 'batched' and not v)}, **identity})
    csv_path = out_dir / 'trials.csv'
    _upgrade_columns(csv_path, _read_done(csv_path), fields)
    return out_dir


def _usage_error(error):
    print(f'error: {error}', file=sys.stderr)
    return 2


def main(argv=None):
    """Entry point; returns the exit status."""
    from swarm_sim.runs.cluster import ClusterError

    args = build_parser().parse_args(argv)
    try:
        if args.command == 'generalization':
            return generalization(args)
        if args.command == 'missions':
            from swarm_sim.tools.experiment.missions import missions

            return missions(args)
        return scenario_experiment(args)
    except ClusterError as error:   # --ray: no Ray, or no cluster at that address
        print(f'error: {error}', file=sys.stderr)
        return 1


def scenario_experiment(args):
    """Run ``experiment noise-sweep`` or ``scale`` (parsed ``args``); return the exit status."""
    from swarm_sim.core.resources import scenario_path
    from swarm_sim.core.scenario import load_scenario

    try:
        _validate(args)
        scenario_file = scenario_path(args.scenario)
        scenario = load_scenario(scenario_file)
        out_dir = _prepare_output(args, FIELDS, scenario_text=Path(scenario_file).read_text())
    except (ValueError, FileNotFoundError, OSError) as error:
        return _usage_error(error)
    duration = args.duration
    seeds = [args.seed + t for t in range(args.trials)]
    if args.command == 'noise-sweep':
        tasks = [Trial(c, m, s, args.drones, t, seed, duration) for c, m in args.controllers
                 for s in args.sigmas for t, seed in enumerate(seeds)]
        rows, _ = run_trials(tasks, args, scenario_file, out_dir, scenario.goal)
        stats = aggregate(rows, 'sigma')
        plot_metric_lines(out_dir / 'noise_sweep.png', stats, 'sigma',
                          [('episode_reward', 'episode reward (Eq. 4.2, / N)'),
                           ('collided', 'trials with a collision'),
                           ('near_miss', f'trials with a pair under {NEAR_MISS_M:g} m'),
                           ('mean_time_to_goal_s', 'mean time to goal [s]')],
                          'test noise sigma [m, m/s]',
                          f'{scenario.name}, {args.drones} drones, {args.trials} trials per '
                          'point (95 % CI)')
        figure = out_dir / 'noise_sweep.png'
    else:
        points = [(c, m, n) for c, m in args.controllers for n in args.drones]
        points += [(*args.scaled, n) for n in args.scaled_drones]
        tasks = [Trial(c, m, args.sigma, n, t, seed, duration) for c, m, n in points
                 for t, seed in enumerate(seeds)]
        rows, positions = run_trials(tasks, args, scenario_file, out_dir, scenario.goal,
                                     keep_positions=set(points))
        stats = aggregate(rows, 'n_drones')
        plot_metric_lines(out_dir / 'scale.png', stats, 'n_drones',
                          [('episode_reward', 'episode reward (Eq. 4.2, / N)'),
                           ('collisions', 'collisions per episode'),
                           ('near_miss', f'trials with a pair under {NEAR_MISS_M:g} m'),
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


def generalization(args):
    """Run ``experiment generalization`` (parsed ``args``); return the exit status."""
    from swarm_sim.core.procedural import DURATION_S, seed_range
    from swarm_sim.tools.run_output import _atomic_write

    anchor = controller_spec(ANCHOR)
    args.controllers = list(dict.fromkeys(map(tuple, args.controllers)))   # once each
    if anchor not in args.controllers:
        args.controllers.append(anchor)
    try:
        _validate_generalization(args)
        seeds = seed_range(args.seeds, args.episodes, args.offset)
        scenarios = json.dumps([procedural_scenario(s).to_dict() for s in seeds], sort_keys=True)
        out_dir = _prepare_output(
            args, GENERALIZATION_FIELDS,
            scenarios_digest=hashlib.sha256(scenarios.encode()).hexdigest())
    except (ValueError, FileNotFoundError, OSError) as error:
        return _usage_error(error)
    tasks = [Episode(c, m, args.sigma, k, seed, args.duration) for c, m in args.controllers
             for k, seed in enumerate(seeds)]
    rows = _run_tasks(tasks, args, out_dir, generalization_table(out_dir),
                      _FailurePlots(out_dir / 'failures', args.failure_plots, args.duration))
    stats = summarize_generalization(rows, args.controllers)
    title = (f'generalization: {args.episodes} procedural scenarios, {args.seeds} seeds '
             f'{seeds[0]}-{seeds[-1]}, noise sigma {args.sigma:g} (95 % Wilson CI)')
    figure = out_dir / 'generalization.png'
    _atomic_write(figure, lambda tmp: plot_generalization(tmp, stats, title, rows))
    summary = {'experiment': args.command, 'transport': args.transport,
               'seeds': {'range': args.seeds, 'first': seeds[0], 'count': len(seeds),
                         'offset': args.offset},
               'sigma': args.sigma, 'duration_s': args.duration or DURATION_S,
               'episodes': args.episodes, 'controllers': stats}
    _atomic_write(out_dir / 'summary.json',
                  lambda tmp: Path(tmp).write_text(json.dumps(summary, indent=2) + '\n'))
    _print_table(stats)
    print(f'{len(rows)} episodes; results in {out_dir} (trials.csv, summary.json, '
          f'{figure.name})')
    return 0
