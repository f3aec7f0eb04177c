"""Flying the trials: worker processes, the ROS graph or Ray; resumable from trials.csv.

In-process trials fly :func:`swarm_sim.core.episode.fly`; ROS trials ``swarm_up --compose
--spec`` with the trial's EpisodeSpec.
"""

import csv
from dataclasses import replace
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile

import numpy as np

from swarm_sim.tools.experiment.rows import failed, FIELDS, generalization_row, trial_row
from swarm_sim.tools.experiment.specs import trial_spec


_WORKER = {}   # per worker process: the scenario file (if any) and the policies loaded so far


def _init_worker(scenario_file=None):
    import torch

    torch.set_num_threads(1)
    _WORKER['scenario_file'] = scenario_file
    _WORKER['policies'] = {}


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
