"""Flying the trials: worker processes, the ROS graph or Ray; resumable from trials.csv.

In-process trials fly :func:`swarm_sim.core.episode.fly`; ROS trials ``swarm_up --compose
--spec`` with the trial's EpisodeSpec.
"""

from collections.abc import Callable
import csv
from dataclasses import dataclass, replace
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
from typing import NamedTuple

import numpy as np

from swarm_sim.tools.experiment.rows import (
    failed,
    FIELDS,
    GENERALIZATION_FIELDS,
    generalization_row,
    trial_row,
)
from swarm_sim.tools.experiment.specs import trial_spec


class Trial(NamedTuple):
    """One trial of a noise sweep or a scale study, on the experiment's scenario file."""

    controller: str          # with its suffixes (``gnn+kf+shield``)
    model: str
    sigma: float             # [m, m/s] the relays' noise
    n_drones: int
    trial: int               # its index at this point of the sweep
    seed: int
    duration: float | None   # [s]; None: the scenario's

    def spec(self, transport='inproc'):
        """Return the trial's EpisodeSpec (``specs.trial_spec``)."""
        return trial_spec(self.controller, self.model, self.sigma, self.seed, self.n_drones,
                          self.duration, transport)


class Episode(NamedTuple):
    """One episode of the generalization benchmark, on the procedural scenario of ``seed``."""

    controller: str
    model: str
    sigma: float
    episode: int             # its index in the seed range
    seed: int
    duration: float | None   # [s]; None: the scenario's


@dataclass(frozen=True)
class Table:
    """How one kind of task is flown and recorded in ``trials.csv``.

    ``fields`` are the CSV's columns, ``key(row)`` the key of a CSV row and ``task_key(task)``
    that of a task; ``worker(task)`` returns (row, trajectory) in a worker process set up by
    ``_init_worker(worker_arg)``, ``run_ros(task)`` the same on the ROS graph.
    """

    fields: tuple
    key: Callable
    task_key: Callable
    worker: Callable
    worker_arg: object
    run_ros: Callable
    unit: str = 'trial'


_WORKER = {}   # per worker process: the scenario file (if any) and the policies loaded so far


def _init_worker(scenario_file=None, batched=False):
    import torch

    from swarm_sim.core.episode import LoopParams

    torch.set_num_threads(1)
    _WORKER['scenario_file'] = scenario_file
    _WORKER['loop'] = LoopParams(batched=batched)
    _WORKER['policies'] = {}


def _fly_inproc(task, scenario, mission=None):
    """Fly one episode of ``scenario`` (and ``mission``) in this process.

    Returns (summary, position); the summary's ``legs`` are the mission's leg results.
    """
    from swarm_sim.core.episode import fly
    from swarm_sim.tools.plugins import policy_factory

    spec = trial_spec(task.controller, task.model, task.sigma)
    key = (spec.controller, task.model)
    if key not in _WORKER['policies']:
        _WORKER['policies'][key] = policy_factory(spec.controller)(task.model)
    result = fly(scenario, _WORKER['policies'][key], spec, loop=_WORKER['loop'], mission=mission)
    return ({**result.metrics, 'wall_time_s': result.wall_time_s, 'legs': result.legs},
            result.position)


def _run_inproc(task):
    """Run one trial in a worker process; return its CSV row and trajectory."""
    from swarm_sim.core.scenario import load_scenario

    overrides = {'n_drones': task.n_drones, 'seed': task.seed}
    if task.duration:
        overrides['duration_s'] = task.duration
    scenario = load_scenario(_WORKER['scenario_file'], overrides)
    summary, position = _fly_inproc(task, scenario)
    return trial_row(task, summary, position[-1], scenario.goal), position


def procedural_scenario(seed, duration=None):
    """Return the procedural scenario of ``seed``, ``duration`` [s] replacing its length."""
    from swarm_sim.core.procedural import generate_scenario

    scenario = generate_scenario(seed)
    return scenario.replace(duration_s=float(duration)) if duration else scenario


def _run_procedural_inproc(task):
    """Run one generalization episode in a worker; return its row and trajectory.

    The trajectory only of a failed episode (None otherwise): the parent plots only failures.
    """
    scenario = procedural_scenario(task.seed, task.duration)
    summary, position = _fly_inproc(task, scenario)
    row = generalization_row(task, scenario, summary)
    return row, position if failed(row) else None


def _swarm_up(task, spec, run_dir):
    """Fly ``spec`` with ``swarm_up --compose`` into ``run_dir``; return (summary, position)."""
    from swarm_sim.core.spec import dump_spec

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
    spec = replace(task.spec('ros'), scenario=str(scenario_file))
    with tempfile.TemporaryDirectory(dir=out_dir, prefix='.trial.') as run_dir:
        summary, position = _swarm_up(task, spec, run_dir)
    return trial_row(task, summary, position[-1], goal), position


def _run_procedural_ros(task, out_dir):
    """Fly one generalization episode on the ROS graph, its scenario written to a YAML file."""
    import yaml

    scenario = procedural_scenario(task.seed, task.duration)
    with tempfile.TemporaryDirectory(dir=out_dir, prefix='.trial.') as run_dir:
        scenario_file = Path(run_dir) / 'scenario.yaml'
        scenario_file.write_text(yaml.safe_dump(scenario.to_dict(), sort_keys=False))
        spec = replace(trial_spec(task.controller, task.model, task.sigma, scenario.seed,
                                  transport='ros'), scenario=str(scenario_file))
        summary, position = _swarm_up(task, spec, run_dir)
    return generalization_row(task, scenario, summary), position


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
    return _key(task._asdict())


def _generalization_key(row):
    return row['controller'], row['model'], int(row['seed'])


def generalization_table(out_dir):
    """Return the :class:`Table` of generalization episodes flown into ``out_dir``."""
    return Table(GENERALIZATION_FIELDS, _generalization_key,
                 lambda task: (task.controller, task.model, task.seed),
                 _run_procedural_inproc, None, lambda task: _run_procedural_ros(task, out_dir),
                 unit='episode')


def _run_tasks(tasks, args, out_dir, table, keep):
    """Run the tasks whose key is not in ``trials.csv`` yet, appending each row as it finishes.

    ``table`` (:class:`Table`) says how they fly and what their rows hold;
    ``keep(row, trajectory)`` sees every new row. Returns every row of the file, as text (None
    as '').
    """
    from tqdm import tqdm

    csv_path = out_dir / 'trials.csv'
    done = _read_done(csv_path)
    finished = {table.key(r) for r in done}
    todo = [t for t in tasks if table.task_key(t) not in finished]
    worker, initargs = table.worker, (table.worker_arg, bool(getattr(args, 'batched', False)))
    new_file = not csv_path.exists()
    with csv_path.open('a', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=table.fields)
        if new_file:
            writer.writeheader()
        bar = tqdm(total=len(tasks), initial=len(tasks) - len(todo), unit=table.unit,
                   desc=args.command, disable=args.quiet, file=sys.stderr)

        def record(row, position):
            writer.writerow(row)
            stream.flush()
            done.append({k: '' if v is None else str(v) for k, v in row.items()})
            keep(row, position)
            bar.update()

        if args.transport == 'ros':
            for task in todo:
                record(*table.run_ros(task))
        elif todo:
            from swarm_sim.runs.cluster import worker_pool

            pool = worker_pool(args.workers if len(todo) > 1 else 1, args.ray, _init_worker,
                               initargs)
            if pool is None:
                _init_worker(*initargs)
                for task in todo:
                    record(*worker(task))
            else:
                with pool:   # on a Ray cluster in the order of the tasks, else as they end
                    for row, position in pool.imap_unordered(worker, todo):
                        record(row, position)
        bar.close()
    return done


def run_trials(tasks, args, scenario_file, out_dir, goal, keep_positions=()):
    """Run the tasks not in ``trials.csv`` yet; return all rows and kept trajectories."""
    positions = {}

    def keep(row, position):
        key = (row['controller'], row['model'], row['n_drones'])
        if key in keep_positions and key not in positions:
            positions[key] = position

    table = Table(FIELDS, _key, _task_key, _run_inproc, str(scenario_file),
                  lambda task: _run_ros(task, scenario_file, out_dir, goal))
    done = _run_tasks(tasks, args, out_dir, table, keep)
    return done, positions
