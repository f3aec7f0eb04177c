"""What a trial leaves: its row, the aggregates, the generalization shares, the table."""

import math
import os
from pathlib import Path
import re

import numpy as np

from swarm_sim.runs.stats import mean_ci, share
from swarm_sim.tools.experiment.specs import split_suffixes, suffixes


FIELDS = ('controller', 'model', 'sigma', 'n_drones', 'trial', 'seed', 'episode_reward',
          'collisions', 'collided', 'first_collision_time_s', 'drones_at_goal',
          'all_at_goal', 'mean_time_to_goal_s', 'centroid_goal_distance_m',
          'max_goal_distance_m', 'min_pair_distance_m', 'wall_time_s')
#: Two drones touch when their centres come within twice the CF2X's collision radius (0.06 m,
#: swarm_sim.core.cf2x); an episode whose closest pair came within NEAR_MISS_M was contact-free
#: by less than 3 cm.
CONTACT_M = 0.12
NEAR_MISS_M = 0.15
GENERALIZATION_FIELDS = (
    'controller', 'model', 'sigma', 'episode', 'seed', 'n_drones', 'n_obstacles',
    'goal_tolerance_m', 'collisions', 'contact_free', 'first_collision_time_s', 'drones_at_goal',
    'all_at_goal', 'time_to_goal_s', 'mean_time_to_goal_s', 'episode_reward',
    'min_pair_distance_m', 'min_obstacle_clearance_m', 'wall_time_s')
DRONE_BUCKETS = ((3, 5), (6, 8), (9, 12))   # drone counts of the generalization breakdown


def trial_row(task, summary, final_position, goal):
    """Return the CSV row of one finished trial (``task``: its ``runner.Trial``)."""
    controller, model, sigma, n_drones, trial, seed, _ = task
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


def generalization_row(task, scenario, summary):
    """Return the CSV row of one finished generalization episode.

    ``task`` is its ``runner.Episode``. ``time_to_goal_s`` is when the last drone first came
    within the goal tolerance, None unless every drone did; ``all_at_goal`` counts the drones
    at the goal at the end.
    """
    controller, model, sigma, episode, seed, _ = task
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
