"""``ros2 run swarm_sim experiment``: the thesis's Chapter 4 experiments as rerunnable commands.

``noise-sweep``: every controller flies the deployment scenario at every test noise sigma, T
trials each, the noise injected through each drone's relay (thesis Figure 4.3). ``scale``: the
controllers fly N = 5..9 drones (and the scaled model further; Figures 4.1 / 4.2). Trial t uses
seed ``seed + t`` for every controller and sigma, so controllers meet the same noise draws.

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
"""

import argparse
from collections import Counter
import csv
from dataclasses import replace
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

from swarm_sim.runs.stats import mean_ci, share


FIELDS = ('controller', 'model', 'sigma', 'n_drones', 'trial', 'seed', 'episode_reward',
          'collisions', 'collided', 'first_collision_time_s', 'drones_at_goal',
          'all_at_goal', 'mean_time_to_goal_s', 'centroid_goal_distance_m',
          'max_goal_distance_m', 'min_pair_distance_m', 'wall_time_s')
#: Two drones touch when their centres come within twice the CF2X's collision radius (0.06 m,
#: swarm_sim.core.cf2x); an episode whose closest pair came within NEAR_MISS_M was contact-free
#: by less than 3 cm.
CONTACT_M = 0.12
NEAR_MISS_M = 0.15


#: The GNN that ``generalization`` flies by default (shielded, as swarm_up flies it, and bare),
#: beside the anchor.
DEFAULT_GNN = 'gnn_general_fast'
#: The expert every ``generalization`` run flies: the Boids rules the default GNN imitates
#: (boids_expert's ``general_fast`` preset: the ``scaled`` rules at 1.5 m/s with the
#: benchmark's sampling).
ANCHOR = 'boids:general_fast'
GENERALIZATION_FIELDS = (
    'controller', 'model', 'sigma', 'episode', 'seed', 'n_drones', 'n_obstacles',
    'goal_tolerance_m', 'collisions', 'contact_free', 'first_collision_time_s', 'drones_at_goal',
    'all_at_goal', 'time_to_goal_s', 'mean_time_to_goal_s', 'episode_reward',
    'min_pair_distance_m', 'min_obstacle_clearance_m', 'wall_time_s')
DRONE_BUCKETS = ((3, 5), (6, 8), (9, 12))   # drone counts of the generalization breakdown


FILTERED = '+kf'       # suffix: the observations go through the Kalman filter
FILTERED_IMM = '+imm'  # suffix: ... through the interacting multiple model filter
SHIELDED = '+shield'   # suffix: the commands go through the safety shield
_FILTER_SUFFIXES = {FILTERED: 'cv', FILTERED_IMM: 'imm'}   # suffix -> filter motion


def controller_spec(text):
    """Return (controller, model) of ``boids``, ``boids:PRESET``, ``gnn_NAME``, ``gnn:PATH``.

    A ``+kf`` suffix (``gnn_noise+kf``) filters the controller's observations with
    :class:`swarm_sim.core.perception.ObservationFilter` tuned to each trial's sigma; a ``+shield``
    suffix checks its commands with the safety shield (:mod:`swarm_sim.core.safety`, default
    parameters); ``gnn_noise+kf+shield`` does both. ``+imm`` in place of ``+kf`` filters with
    the interacting multiple model filter (``ObservationFilter(motion='imm')``). The suffixes
    stay on the controller (``gnn+kf+shield``), so the rows and plots keep the variants apart.
    """
    base, filtered, shielded = split_suffixes(text)
    if re.search(r'\+[A-Za-z]+$', base):   # not in a path: gnn:/runs/a+b/model.pt
        raise argparse.ArgumentTypeError(
            f'controller {text!r}: unknown or repeated suffix; use +kf or +imm and/or +shield, '
            'once each')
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
        'with +kf (or +imm) to filter the observations and/or +shield for the safety shield')


def split_suffixes(text):
    """Return (text without its suffixes, filter motion, +shield given), in either order.

    The filter motion is ``'cv'`` for ``+kf``, ``'imm'`` for ``+imm`` and None without a
    filter: ``gnn+kf+shield`` -> ``('gnn', 'cv', True)``. Both filters at once stay in the text
    (:func:`controller_spec` refuses it).
    """
    found = {FILTERED: False, FILTERED_IMM: False, SHIELDED: False}
    while True:
        suffix = next((s for s in found if text.endswith(s) and not found[s]
                       and not (s in _FILTER_SUFFIXES and _filter_of(found))), None)
        if suffix is None:
            return text, _filter_of(found), found[SHIELDED]
        text, found[suffix] = text[:-len(suffix)], True


def _filter_of(found):
    return next((motion for s, motion in _FILTER_SUFFIXES.items() if found[s]), None)


def suffixes(filtered, shielded):
    """Return the canonical suffix text: ``+kf``, ``+imm``, ``+shield``, ``+kf+shield``, ...

    ``filtered`` is a filter motion (``'cv'``, ``'imm'``; True: ``'cv'``) or None/False.
    """
    motion = 'cv' if filtered is True else filtered
    text = next((s for s, m in _FILTER_SUFFIXES.items() if m == motion), '') if motion else ''
    return text + (SHIELDED if shielded else '')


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
        'min_pair_distance_m': summary.get('min_pair_distance_m'),
        'wall_time_s': summary['wall_time_s'],
    }


def generalization_row(controller, model, sigma, episode, seed, scenario, summary):
    """Return the CSV row of one finished generalization episode.

    ``time_to_goal_s`` is when the last drone first came within the goal tolerance, None
    unless every drone did; ``all_at_goal`` counts the drones at the goal at the end.
    """
    n = scenario.n_drones
    reached = [d['time_to_goal_s'] for d in summary['per_drone'] if d['reached_goal']]
    return {
        'controller': controller, 'model': model, 'sigma': sigma, 'episode': episode,
        'seed': seed, 'n_drones': n, 'n_obstacles': len(scenario.obstacles),
        'goal_tolerance_m': scenario.goal_tolerance, 'collisions': summary['collisions'],
        'contact_free': int(summary['collisions'] == 0),
        'first_collision_time_s': summary.get('first_collision_time_s'),
        'drones_at_goal': summary['drones_at_goal'],
        'all_at_goal': int(summary['drones_at_goal'] == n),
        'time_to_goal_s': float(max(reached)) if len(reached) == n else None,
        'mean_time_to_goal_s': float(np.mean(reached)) if reached else None,
        'episode_reward': summary['episode_reward'],
        'min_pair_distance_m': summary.get('min_pair_distance_m'),
        'min_obstacle_clearance_m': summary.get('min_obstacle_clearance_m'),
        'wall_time_s': summary['wall_time_s'],
    }


def failed(row):
    """Whether a generalization episode failed: a contact, or a drone not at the goal."""
    return int(row['contact_free']) == 0 or int(row['all_at_goal']) == 0


_WORKER = {}   # per worker process: the scenario file (if any) and the policies loaded so far


def _init_worker(scenario_file=None):
    import torch

    torch.set_num_threads(1)
    _WORKER['scenario_file'] = scenario_file
    _WORKER['policies'] = {}


def trial_spec(controller, model, sigma, seed=None, n_drones=None, duration=None,
               transport='inproc'):
    """Return the EpisodeSpec of one trial: ``controller`` with its suffixes and ``model``.

    The relays' ``sigma`` is on positions, velocities, goal and obstacles; ``+kf`` or ``+imm``
    filters assuming it, ``+shield`` shields with the shield's defaults.
    """
    from swarm_sim.core.noise import NoiseParams
    from swarm_sim.core.safety import SafetyParams
    from swarm_sim.core.spec import EpisodeSpec, PerceptionParams

    kind, filtered, shielded = split_suffixes(controller)
    return EpisodeSpec(
        controller=kind, model=model, seed=seed, n_drones=n_drones or 0, duration_s=duration,
        noise=NoiseParams.uniform_sigma(sigma),
        perception=PerceptionParams(sigma if filtered else 0.0, filtered or 'cv'),
        safety=SafetyParams() if shielded else None, transport=transport)


def _fly_inproc(controller, model, sigma, scenario):
    """Fly one episode of ``scenario`` in this process; return (summary, position)."""
    from swarm_sim.core.episode import fly
    from swarm_sim.tools.plugins import policy_factory

    spec = trial_spec(controller, model, sigma)
    key = (spec.controller, model)
    if key not in _WORKER['policies']:
        _WORKER['policies'][key] = policy_factory(spec.controller)(model)
    result = fly(scenario, _WORKER['policies'][key], spec)
    return {**result.metrics, 'wall_time_s': result.wall_time_s}, result.position


def _run_inproc(task):
    """Run one trial in a worker process; return its CSV row and trajectory."""
    from swarm_sim.core.scenario import load_scenario

    controller, model, sigma, n_drones, trial, seed, duration = task
    overrides = {'n_drones': n_drones, 'seed': seed}
    if duration:
        overrides['duration_s'] = duration
    scenario = load_scenario(_WORKER['scenario_file'], overrides)
    summary, position = _fly_inproc(controller, model, sigma, scenario)
    row = trial_row(controller, model, sigma, n_drones, trial, seed, summary, position[-1],
                    scenario.goal)
    return row, position


def procedural_scenario(seed, duration=None):
    """Return the procedural scenario of ``seed``, ``duration`` [s] replacing its length."""
    from swarm_sim.core.procedural import generate_scenario

    scenario = generate_scenario(seed)
    return scenario.replace(duration_s=float(duration)) if duration else scenario


def _run_procedural_inproc(task):
    """Run one generalization episode in a worker; return its row and trajectory.

    The trajectory only of a failed episode (None otherwise): the parent plots only failures.
    """
    controller, model, sigma, episode, seed, duration = task
    scenario = procedural_scenario(seed, duration)
    summary, position = _fly_inproc(controller, model, sigma, scenario)
    row = generalization_row(controller, model, sigma, episode, seed, scenario, summary)
    return row, position if failed(row) else None


def _swarm_up(task, run_dir, scenario_file, controller, model, sigma, seed, n_drones=None,
              duration=None):
    """Fly one episode with ``swarm_up --compose`` into ``run_dir``; return (summary, position)."""
    from swarm_sim.core.spec import dump_spec

    spec = replace(trial_spec(controller, model, sigma, seed, n_drones, duration, 'ros'),
                   scenario=str(scenario_file))
    spec_file = Path(run_dir) / 'trial_spec.yaml'   # run_dir: the trial's temporary folder
    spec_file.write_text(dump_spec(spec), encoding='utf-8')
    command = [sys.executable, '-m', 'swarm_sim.tools.swarm_up', '--quiet', '--compose',
               '--spec', str(spec_file), '--output', str(run_dir)]
    result = subprocess.run(command, capture_output=True, text=True, timeout=1800)
    if result.returncode != 0:
        raise RuntimeError(f'swarm_up failed for {task}: {result.stderr.strip()[-500:]}')
    summary = json.loads((Path(run_dir) / 'summary.json').read_text())
    position = np.load(Path(run_dir) / 'states.npz')['position']
    return summary, position


def _run_ros(task, scenario_file, out_dir, goal):
    controller, model, sigma, n_drones, trial, seed, duration = task
    with tempfile.TemporaryDirectory(dir=out_dir, prefix='.trial.') as run_dir:
        summary, position = _swarm_up(task, run_dir, scenario_file, controller, model, sigma,
                                      seed, n_drones=n_drones, duration=duration)
    return trial_row(controller, model, sigma, n_drones, trial, seed, summary,
                     position[-1], goal), position


def _run_procedural_ros(task, out_dir):
    """Fly one generalization episode on the ROS graph, its scenario written to a YAML file."""
    import yaml

    controller, model, sigma, episode, seed, duration = task
    scenario = procedural_scenario(seed, duration)
    with tempfile.TemporaryDirectory(dir=out_dir, prefix='.trial.') as run_dir:
        scenario_file = Path(run_dir) / 'scenario.yaml'
        scenario_file.write_text(yaml.safe_dump(scenario.to_dict(), sort_keys=False))
        summary, position = _swarm_up(task, run_dir, scenario_file, controller, model, sigma,
                                      scenario.seed)
    return generalization_row(controller, model, sigma, episode, seed, scenario,
                              summary), position


def _read_done(csv_path):
    if not csv_path.exists():
        return []
    with csv_path.open(newline='') as stream:
        return list(csv.DictReader(stream))


def _upgrade_columns(csv_path, rows, fields):
    """Rewrite ``csv_path`` (atomically) with the columns ``fields`` if it has others.

    A folder an older version started (before a column was added) resumes: its rows keep their
    values, a column they lack is left empty.
    """
    if not rows or list(rows[0]) == list(fields):
        return
    unknown = set(rows[0]) - set(fields)
    if unknown:
        raise ValueError(f'{csv_path} has columns this version does not write '
                         f'({", ".join(sorted(unknown))}); give a new --output')
    partial = csv_path.with_name(f'.{csv_path.name}.part')
    with partial.open('w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=fields, restval='')
        writer.writeheader()
        writer.writerows(rows)
    os.replace(partial, csv_path)
    for row in rows:
        for name in fields:
            row.setdefault(name, '')


def _key(row):
    return (row['controller'], row['model'], f'{float(row["sigma"]):.6g}',
            int(row['n_drones']), int(row['trial']))


def _task_key(task):
    return _key({'controller': task[0], 'model': task[1], 'sigma': task[2],
                 'n_drones': task[3], 'trial': task[4]})


def _generalization_key(row):
    return row['controller'], row['model'], int(row['seed'])


def _run_tasks(tasks, args, out_dir, *, fields, key, task_key, worker, worker_arg, run_ros,
               keep, unit='trial'):
    """Run the tasks whose key is not in ``trials.csv`` yet, appending each row as it finishes.

    ``key(row)`` is the key of a CSV row, ``task_key(task)`` that of a task; ``worker(task)``
    returns (row, trajectory) in a worker process set up by ``_init_worker(worker_arg)``,
    ``run_ros(task)`` the same on the ROS graph; ``keep(row, trajectory)`` sees every new row.
    Returns every row of the file, as text (None as '').
    """
    from tqdm import tqdm

    csv_path = out_dir / 'trials.csv'
    done = _read_done(csv_path)
    finished = {key(r) for r in done}
    todo = [t for t in tasks if task_key(t) not in finished]
    new_file = not csv_path.exists()
    with csv_path.open('a', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=fields)
        if new_file:
            writer.writeheader()
        bar = tqdm(total=len(tasks), initial=len(tasks) - len(todo), unit=unit,
                   desc=args.command, disable=args.quiet, file=sys.stderr)

        def record(row, position):
            writer.writerow(row)
            stream.flush()
            done.append({k: '' if v is None else str(v) for k, v in row.items()})
            keep(row, position)
            bar.update()

        if args.transport == 'ros':
            for task in todo:
                record(*run_ros(task))
        elif args.ray and todo:
            from swarm_sim.runs.cluster import RayPool

            with RayPool(args.ray, _init_worker, (worker_arg,)) as pool:
                for row, position in pool.imap(worker, todo):   # in the order of the tasks
                    record(row, position)
        elif args.workers > 1 and len(todo) > 1:
            import multiprocessing

            ctx = multiprocessing.get_context('spawn')
            with ctx.Pool(args.workers, _init_worker, (worker_arg,)) as pool:
                for row, position in pool.imap_unordered(worker, todo):
                    record(row, position)
        else:
            _init_worker(worker_arg)
            for task in todo:
                record(*worker(task))
        bar.close()
    return done


def run_trials(tasks, args, scenario_file, out_dir, goal, keep_positions=()):
    """Run the tasks not in ``trials.csv`` yet; return all rows and kept trajectories."""
    positions = {}

    def keep(row, position):
        key = (row['controller'], row['model'], row['n_drones'])
        if key in keep_positions and key not in positions:
            positions[key] = position

    done = _run_tasks(tasks, args, out_dir, fields=FIELDS, key=_key, task_key=_task_key,
                      worker=_run_inproc, worker_arg=str(scenario_file),
                      run_ros=lambda task: _run_ros(task, scenario_file, out_dir, goal),
                      keep=keep)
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
        for m in members:   # 0/1: the closest pair of the trial came within NEAR_MISS_M
            closest = _number(m.get('min_pair_distance_m'))
            m['near_miss'] = '' if closest is None else int(closest < NEAR_MISS_M)
        for metric in ('episode_reward', 'collisions', 'collided', 'first_collision_time_s',
                       'drones_at_goal', 'all_at_goal', 'mean_time_to_goal_s',
                       'centroid_goal_distance_m', 'max_goal_distance_m', 'near_miss'):
            values = [float(m[metric]) for m in members if m[metric] not in ('', 'None', None)]
            mean, ci = mean_ci(values)
            entry[metric] = {'mean': mean, 'ci95': ci, 'n': len(values)}
        entry['closest_approach'] = closest_approach(members)
        out.append(entry)
    return out


def _label(controller, model):
    """Return the name a controller goes by in plots: a model given as a file by its stem."""
    kind, filtered, shielded = split_suffixes(controller)
    if kind == 'gnn' and model.endswith('.pt'):
        model = Path(model).stem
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


def _number(value):
    return None if value in ('', 'None', None) else float(value)


def closest_approach(rows):
    """Return the distribution of the episodes' closest approach of two drones [m].

    ``min``, the 1st and 5th percentiles (linear interpolation) over the episodes of ``rows``
    that have one (a single drone has none), and the share of episodes under
    :data:`NEAR_MISS_M` with its Wilson interval: "contact-free" counts an episode whose pair
    came within 1 mm of :data:`CONTACT_M` as a success, this says how many did.
    """
    values = np.array([v for v in (_number(r.get('min_pair_distance_m')) for r in rows)
                       if v is not None])
    if not len(values):
        return {'n': 0, 'min_m': None, 'p1_m': None, 'p5_m': None,
                'under_near_miss': share([])}
    return {'n': int(len(values)), 'min_m': float(values.min()),
            'p1_m': float(np.percentile(values, 1)), 'p5_m': float(np.percentile(values, 5)),
            'near_miss_m': NEAR_MISS_M,
            'under_near_miss': share(values < NEAR_MISS_M)}


def _shares(members):
    return {'episodes': len(members),
            'contact_free': share(m['contact_free'] for m in members),
            'all_at_goal': share(m['all_at_goal'] for m in members),
            'closest_approach': closest_approach(members)}


def summarize_generalization(rows, controllers):
    """Return per controller (in ``controllers`` order) the shares, times and breakdowns."""
    from swarm_sim.core.procedural import MAX_OBSTACLES

    out = []
    for controller, model in controllers:
        members = [r for r in rows if (r['controller'], r['model']) == (controller, model)]
        if not members:
            continue
        times = [t for t in (_number(m['time_to_goal_s']) for m in members) if t is not None]
        mean, ci = mean_ci(times)
        out.append({
            'controller': controller, 'model': model, 'label': _label(controller, model),
            **_shares(members),
            'time_to_goal_s': {'mean': mean, 'ci95': ci,
                               'median': float(np.median(times)) if times else None,
                               'n': len(times)},
            'by_obstacles': {str(k): _shares([m for m in members if int(m['n_obstacles']) == k])
                             for k in range(MAX_OBSTACLES + 1)},
            'by_drones': {f'{low}-{high}': _shares(
                [m for m in members if low <= int(m['n_drones']) <= high])
                for low, high in DRONE_BUCKETS},
        })
    return out


def _interval(entry):
    """Return (share, lower error, upper error) of a share entry, NaN where it has none."""
    if entry['share'] is None:
        return math.nan, math.nan, math.nan
    low, high = entry['wilson95']
    return entry['share'], entry['share'] - low, high - entry['share']


_SHARE_PANELS = (('contact_free', 'contact-free', 'tab:blue'),
                 ('all_at_goal', 'all drones at the goal', 'tab:green'))


def plot_closest_approach(ax, groups):
    """Draw each group's episodes' closest approach as a cumulative share (``{label: [m]}``).

    The contact distance and the near-miss line are marked: a curve that starts left of the
    near-miss line has episodes that were contact-free by less than 3 cm.
    """
    for label, values in groups.items():
        values = np.sort([v for v in values if v is not None])
        if len(values):
            ax.step(values, np.arange(1, len(values) + 1) / len(values), where='post',
                    label=label)
    ax.axvline(CONTACT_M, color='tab:red', lw=1.0, ls='--', label=f'contact, {CONTACT_M:g} m')
    ax.axvline(NEAR_MISS_M, color='tab:orange', lw=1.0, ls=':',
               label=f'near miss, {NEAR_MISS_M:g} m')
    ax.set_xlim(0.0, 0.6)
    ax.set_ylim(0.0, 1.02)
    ax.set_xlabel("episode's closest approach of two drones [m]")
    ax.set_ylabel('share of episodes at or below')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc='lower right')


def plot_generalization(path, stats, title, rows=()):
    """Plot the shares per controller, by obstacle count (Wilson CIs), and the closest approaches.

    The third panel is the distribution of each controller's closest approaches (``rows``).
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (bars, lines, closest) = plt.subplots(1, 3, figsize=(17.0, 4.4), dpi=110)
    x = np.arange(len(stats))
    width = 0.38
    for j, (metric, name, color) in enumerate(_SHARE_PANELS):
        value, low, high = np.array([_interval(s[metric]) for s in stats]).T.reshape(3, -1)
        drawn = bars.bar(x + (j - 0.5) * width, value, width, yerr=[low, high], capsize=3,
                         color=color, alpha=0.85, label=name)
        bars.bar_label(drawn, [f'{100 * v:.0f} %' if math.isfinite(v) else '' for v in value],
                       fontsize=7, label_type='center')
    bars.set_xticks(x, [s['label'] for s in stats], fontsize=8,
                    rotation=20 if len(stats) > 3 else 0)
    bars.set_ylim(0.0, 1.2)
    bars.set_ylabel('share of episodes (95 % Wilson CI)')
    bars.grid(axis='y', alpha=0.3)
    bars.legend(fontsize=8, loc='upper center', ncol=2)
    colors = plt.cm.tab10(np.arange(len(stats)) % 10)
    offsets = 0.06 * (np.arange(len(stats)) - (len(stats) - 1) / 2)
    for i, s in enumerate(stats):   # contact-free only: the bars have both shares overall
        counts = np.array(sorted(int(k) for k in s['by_obstacles']))
        value, low, high = np.array([_interval(s['by_obstacles'][str(k)]['contact_free'])
                                     for k in counts]).T.reshape(3, -1)
        lines.errorbar(counts + offsets[i], value, yerr=[low, high], fmt='-o', ms=4,
                       capsize=2, color=colors[i], label=s['label'])
        lines.set_xticks(counts)
    lines.set_xlabel('obstacles in the scenario')
    lines.set_ylabel('contact-free share (95 % Wilson CI)')
    lines.set_ylim(0.0, 1.25)
    lines.grid(alpha=0.3)
    lines.legend(fontsize=7, loc='upper center', ncol=3)
    plot_closest_approach(closest, {
        s['label']: [_number(r['min_pair_distance_m']) for r in rows
                     if (r['controller'], r['model']) == (s['controller'], s['model'])]
        for s in stats})
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, format='png')
    plt.close(fig)


def _plot_failure(path, row, position, duration):
    from swarm_sim.core.world import world_arrays
    from swarm_sim.tools.run_output import plot_trajectories

    scenario = procedural_scenario(int(row['seed']), duration)
    n = scenario.n_drones
    what = []
    if not int(row['contact_free']):
        plural = 's' if int(row['collisions']) != 1 else ''
        what.append(f'{row["collisions"]} contact{plural} (first at '
                    f'{float(row["first_collision_time_s"]):g} s)')
    if not int(row['all_at_goal']):
        what.append(f'{row["drones_at_goal"]}/{n} at the goal')
    title = (f'{_label(row["controller"], row["model"])}, seed {row["seed"]} ({n} drones, '
             f'{len(scenario.obstacles)} obstacles): {", ".join(what)}')
    plot_trajectories(path, np.asarray(position), world_arrays(scenario), title=title)


class _FailurePlots:
    """Plot the first ``limit`` failed episodes per controller into ``folder`` as they finish.

    Plots an earlier run of the same experiment left there count towards the limit.
    """

    def __init__(self, folder, limit, duration):
        self.folder, self.limit, self.duration = folder, limit, duration
        self.count = Counter()
        if limit > 0:
            folder.mkdir(exist_ok=True)
            for plot in folder.glob('*.png'):
                label, _, seed = plot.stem.rpartition('_')
                if seed.isdigit():
                    self.count[label] += 1

    def __call__(self, row, position):
        label = _file_label(row['controller'], row['model'])
        if position is None or not failed(row) or self.count[label] >= self.limit:
            return
        _plot_failure(self.folder / f'{label}_{row["seed"]}.png', row, position,
                      self.duration)
        self.count[label] += 1


def _print_table(stats):
    def percent(entry):
        return '-' if entry['share'] is None else f'{100 * entry["share"]:.1f} %'

    def metres(value):
        return '-' if value is None else f'{value:.3f} m'

    width = max([len('controller')] + [len(s['label']) for s in stats])
    print(f'{"controller":<{width}}  episodes  contact-free  all at goal  median time to goal'
          f'  closest: min       p5  under {NEAR_MISS_M:g} m')
    for s in stats:
        median = s['time_to_goal_s']['median']
        closest = s['closest_approach']
        print(f'{s["label"]:<{width}}  {s["episodes"]:>8}  {percent(s["contact_free"]):>12}  '
              f'{percent(s["all_at_goal"]):>11}  '
              f'{"-" if median is None else f"{median:.1f} s":>19}  '
              f'{metres(closest["min_m"]):>12}  {metres(closest["p5_m"]):>7}  '
              f'{percent(closest["under_near_miss"]):>12}')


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
    return parser


def _check_controllers(controllers):
    from swarm_sim.tools.plugins import policy_factory

    for controller, model in controllers:
        try:
            policy_factory(split_suffixes(controller)[0])(model)
        except Exception as error:  # noqa: BLE001 - each policy has its own error types
            raise ValueError(f'controller {controller} ({model}): {error}') from None


def _check_ray(args):
    if args.ray is None:
        return
    if not args.ray.strip():
        raise ValueError('--ray: give the address of a Ray cluster (HOST:PORT) or auto')
    if args.transport == 'ros':
        raise ValueError('--ray runs the inproc episodes on a Ray cluster; it does not go with '
                         '--transport ros (drop one of them)')


def _validate(args):
    _check_ray(args)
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


def _validate_generalization(args):
    """Check the generalization options (the controllers last: loading them takes a while)."""
    from swarm_sim.core.procedural import SEED_RANGES

    size = SEED_RANGES[args.seeds][1]
    _check_ray(args)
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
    _experiment_identity(out_dir, {**{k: v for k, v in vars(args).items()
                                      if k not in _NOT_IDENTITY}, **identity})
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
        tasks = [(c, m, s, args.drones, t, seed, duration) for c, m in args.controllers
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
        tasks = [(c, m, args.sigma, n, t, seed, duration) for c, m, n in points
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
    tasks = [(c, m, args.sigma, k, seed, args.duration) for c, m in args.controllers
             for k, seed in enumerate(seeds)]
    rows = _run_tasks(
        tasks, args, out_dir, fields=GENERALIZATION_FIELDS, key=_generalization_key,
        task_key=lambda t: (t[0], t[1], t[4]), worker=_run_procedural_inproc, worker_arg=None,
        run_ros=lambda task: _run_procedural_ros(task, out_dir),
        keep=_FailurePlots(out_dir / 'failures', args.failure_plots, args.duration),
        unit='episode')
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


def _plot_scale_trajectories(out_dir, positions, scenario):
    from swarm_sim.core.world import world_arrays
    from swarm_sim.tools.run_output import plot_trajectories

    world = world_arrays(scenario)
    folder = out_dir / 'trajectories'
    folder.mkdir(exist_ok=True)
    for (controller, model, n), position in positions.items():
        plot_trajectories(folder / f'{_file_label(controller, model)}_n{n}.png', position,
                          world, title=f'{_label(controller, model)}, N = {n}')


if __name__ == '__main__':
    sys.exit(main())
