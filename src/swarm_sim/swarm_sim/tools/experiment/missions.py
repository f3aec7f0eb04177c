"""``experiment missions``: every controller flies the same generated missions.

A mission (:func:`swarm_sim.core.procedural.generate_mission`) takes off from the ground, flies
3 to 6 legs (goals anywhere, obstacles that appear on the way to the next goal, holds) and lands;
one per seed of a seed range, the Boids expert always among the controllers as the anchor. The
figures: the share of go_to legs every drone of which arrived, the share of contact-free
missions and of missions that landed, with 95 % Wilson intervals, and the mean time per go_to
leg. ``trials.csv`` has a row per mission, ``legs.csv`` a row per leg.
"""

import csv
import hashlib
import json
from pathlib import Path
import tempfile
from typing import NamedTuple

import numpy as np

from swarm_sim.runs.stats import mean_ci, share


MISSION_FIELDS = ('controller', 'model', 'sigma', 'episode', 'seed', 'n_drones', 'legs',
                  'go_to_legs', 'arrived_legs', 'obstacles_added', 'obstacles_rejected',
                  'contacts', 'contact_free', 'landed', 'mission_time_s', 'mean_go_to_s',
                  'legs_json', 'wall_time_s')
#: Missions seeds: the generalization benchmark's ranges, this far into each (another draw
#: from the same numbers would not be independent of the scenarios' choices otherwise).
MISSION_OFFSET = 500_000


class MissionEpisode(NamedTuple):
    """One generated mission flown by one controller."""

    controller: str
    model: str
    sigma: float
    episode: int
    seed: int


def mission_row(task, scenario, legs, summary):
    """Return the CSV row of one flown mission (``legs``: its per-leg results)."""
    go = [leg for leg in legs if leg['kind'] == 'go_to']
    added = [leg for leg in legs if leg['kind'] == 'add_obstacle']
    arrived = [leg['duration_s'] for leg in go if leg['outcome'] == 'arrived']
    return {
        'controller': task.controller, 'model': task.model, 'sigma': task.sigma,
        'episode': task.episode, 'seed': task.seed, 'n_drones': scenario.n_drones,
        'legs': len(legs), 'go_to_legs': len(go), 'arrived_legs': len(arrived),
        'obstacles_added': sum(leg['outcome'] == 'done' for leg in added),
        'obstacles_rejected': sum(leg['outcome'] == 'rejected' for leg in added),
        'contacts': summary['collisions'], 'contact_free': int(summary['collisions'] == 0),
        'landed': int(bool(legs) and legs[-1]['kind'] == 'land'
                      and legs[-1]['outcome'] == 'landed'),
        'mission_time_s': legs[-1]['end_s'] if legs else None,
        'mean_go_to_s': float(np.mean(arrived)) if arrived else None,
        'legs_json': json.dumps(legs, separators=(',', ':')),
        'wall_time_s': summary['wall_time_s'],
    }


def _run_inproc(task):
    """Fly one mission in a worker process; return its row (no trajectory is kept)."""
    from swarm_sim.core.procedural import generate_mission
    from swarm_sim.tools.experiment.runner import _fly_inproc

    scenario, legs = generate_mission(task.seed)
    summary, _ = _fly_inproc(task, scenario, legs)
    return mission_row(task, scenario, summary['legs'], summary), None


def _run_ros(task, out_dir):
    """Fly one mission on the ROS graph (``swarm_up --compose --mission``)."""
    from dataclasses import replace

    import yaml

    from swarm_sim.core.procedural import generate_mission
    from swarm_sim.tools.experiment.runner import _swarm_up
    from swarm_sim.tools.experiment.specs import trial_spec

    scenario, legs = generate_mission(task.seed)
    with tempfile.TemporaryDirectory(dir=out_dir, prefix='.trial.') as run_dir:
        scenario_file, mission_file = Path(run_dir) / 'scenario.yaml', Path(run_dir) / 'm.yaml'
        scenario_file.write_text(yaml.safe_dump(scenario.to_dict(), sort_keys=False))
        mission_file.write_text(yaml.safe_dump({'mission': [leg.to_dict() for leg in legs]}))
        spec = replace(trial_spec(task.controller, task.model, task.sigma, scenario.seed,
                                  transport='ros'), scenario=str(scenario_file),
                       mission=str(mission_file))
        summary, _ = _swarm_up(task, spec, run_dir)
    return mission_row(task, scenario, summary['legs'], summary), None


def missions_table(out_dir):
    """Return the runner's Table of generated missions flown into ``out_dir``."""
    from swarm_sim.tools.experiment.runner import Table

    return Table(MISSION_FIELDS, lambda r: (r['controller'], r['model'], int(r['seed'])),
                 lambda t: (t.controller, t.model, t.seed), _run_inproc, None,
                 lambda task: _run_ros(task, out_dir), unit='mission')


def summarize_missions(rows, controllers):
    """Return per controller (in ``controllers`` order) the shares and the leg times."""
    out = []
    for controller, model in controllers:
        members = [r for r in rows if (r['controller'], r['model']) == (controller, model)]
        if not members:
            continue
        legs = [leg for m in members for leg in json.loads(m['legs_json'])
                if leg['kind'] == 'go_to']
        times = [leg['duration_s'] for leg in legs if leg['outcome'] == 'arrived']
        mean, ci = mean_ci(times)
        from swarm_sim.tools.experiment.rows import _label

        out.append({
            'controller': controller, 'model': model, 'label': _label(controller, model),
            'missions': len(members),
            'legs_arrived': share(leg['outcome'] == 'arrived' for leg in legs),
            'contact_free': share(int(m['contact_free']) for m in members),
            'landed': share(int(m['landed']) for m in members),
            'every_leg_arrived': share(int(m['arrived_legs']) == int(m['go_to_legs'])
                                       for m in members),
            'go_to_time_s': {'mean': mean, 'ci95': ci,
                             'median': float(np.median(times)) if times else None},
            'obstacles_rejected': int(sum(int(m['obstacles_rejected']) for m in members)),
        })
    return out


def write_legs_csv(path, rows):
    """Write every leg of every mission as a row of ``path`` (controller, seed, leg fields)."""
    fields = ('controller', 'model', 'seed', 'leg', 'kind', 'outcome', 'start_s', 'end_s',
              'duration_s', 'contacts', 'at_goal', 'farthest_m', 'reason')
    with Path(path).open('w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=fields, extrasaction='ignore')
        writer.writeheader()
        for row in rows:
            for leg in json.loads(row['legs_json']):
                writer.writerow({'controller': row['controller'], 'model': row['model'],
                                 'seed': row['seed'], **leg})


def print_missions_table(stats):
    """Print one line per controller."""
    def percent(entry):
        return '-' if entry['share'] is None else f'{100 * entry["share"]:.1f} %'

    width = max([len('controller')] + [len(s['label']) for s in stats])
    print(f'{"controller":<{width}}  missions  legs arrived  contact-free  landed  '
          'mean go_to time')
    for s in stats:
        mean = s['go_to_time_s']['mean']
        print(f'{s["label"]:<{width}}  {s["missions"]:>8}  {percent(s["legs_arrived"]):>12}  '
              f'{percent(s["contact_free"]):>12}  {percent(s["landed"]):>6}  '
              f'{"-" if mean is None else f"{mean:.1f} s":>15}')


def plot_missions(path, stats, title):
    """Bar chart of the three shares per controller, with their Wilson intervals."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from swarm_sim.tools.experiment.rows import _interval

    panels = (('legs_arrived', 'go_to legs: every drone arrived', 'tab:green'),
              ('contact_free', 'missions without contact', 'tab:blue'),
              ('landed', 'missions that landed', 'tab:gray'))
    fig, axis = plt.subplots(figsize=(8.5, 4.2), dpi=110)
    x = np.arange(len(stats))
    width = 0.27
    for j, (metric, name, color) in enumerate(panels):
        value, low, high = np.array([_interval(s[metric]) for s in stats]).T.reshape(3, -1)
        bars = axis.bar(x + (j - 1) * width, value, width, yerr=[low, high], capsize=3,
                        color=color, alpha=0.85, label=name)
        axis.bar_label(bars, [f'{100 * v:.1f}' for v in value], fontsize=7,
                       label_type='center')
    axis.set_xticks(x, [s['label'] for s in stats], fontsize=8)
    axis.set_ylim(0.0, 1.25)
    axis.set_ylabel('share (95 % Wilson CI)')
    axis.grid(axis='y', alpha=0.3)
    axis.legend(fontsize=8, loc='upper center', ncol=3)
    axis.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, format='png')
    plt.close(fig)


def missions(args):
    """Run ``experiment missions`` (parsed ``args``); return the exit status."""
    from swarm_sim.core.procedural import generate_mission, seed_range
    from swarm_sim.tools.experiment.cli import (
        _prepare_output,
        _usage_error,
        _validate_generalization,
    )
    from swarm_sim.tools.experiment.runner import _run_tasks
    from swarm_sim.tools.experiment.specs import ANCHOR, controller_spec
    from swarm_sim.tools.run_output import _atomic_write

    anchor = controller_spec(ANCHOR)
    args.controllers = list(dict.fromkeys(map(tuple, args.controllers)))
    if anchor not in args.controllers:
        args.controllers.append(anchor)
    if args.duration is not None:
        return _usage_error('--duration: a mission lasts until its last leg ends (each go_to '
                            'has its timeout); drop --duration')
    args.failure_plots = 0
    try:
        _validate_generalization(args, MISSION_OFFSET)
        seeds = seed_range(args.seeds, args.episodes, MISSION_OFFSET + args.offset)
        drawn = json.dumps([[generate_mission(s)[0].to_dict(),
                             [leg.to_dict() for leg in generate_mission(s)[1]]]
                            for s in seeds], sort_keys=True)
        out_dir = _prepare_output(args, MISSION_FIELDS,
                                  missions_digest=hashlib.sha256(drawn.encode()).hexdigest())
    except (ValueError, FileNotFoundError, OSError) as error:
        return _usage_error(error)
    tasks = [MissionEpisode(c, m, args.sigma, k, seed) for c, m in args.controllers
             for k, seed in enumerate(seeds)]
    rows = _run_tasks(tasks, args, out_dir, missions_table(out_dir), lambda row, _: None)
    stats = summarize_missions(rows, args.controllers)
    title = (f'missions: {args.episodes} generated missions, {args.seeds} seeds '
             f'{seeds[0]}-{seeds[-1]}, noise sigma {args.sigma:g}')
    figure = out_dir / 'missions.png'
    _atomic_write(figure, lambda tmp: plot_missions(tmp, stats, title))
    _atomic_write(out_dir / 'legs.csv', lambda tmp: write_legs_csv(tmp, rows))
    summary = {'experiment': 'missions', 'transport': args.transport,
               'seeds': {'range': args.seeds, 'first': seeds[0], 'count': len(seeds),
                         'offset': MISSION_OFFSET + args.offset},
               'sigma': args.sigma, 'missions': args.episodes, 'controllers': stats}
    _atomic_write(out_dir / 'summary.json',
                  lambda tmp: Path(tmp).write_text(json.dumps(summary, indent=2) + '\n'))
    print_missions_table(stats)
    print(f'{len(rows)} missions; results in {out_dir} (trials.csv, legs.csv, summary.json, '
          f'{figure.name})')
    return 0
