"""``ros2 run swarm_sim experiment``: the thesis's Chapter 4 experiments as rerunnable commands.

What each experiment does and writes: :mod:`.cli` (``experiment --help``). The package:
:mod:`.specs` (the controller grammar, a trial's EpisodeSpec), :mod:`.runner` (flying the
trials), :mod:`.rows` (rows, aggregates, tables), :mod:`.plots`, :mod:`.cli` (the command line
and the experiments). The statistics are :mod:`swarm_sim.runs.stats`.
"""

from swarm_sim.tools.experiment.cli import build_parser, generalization, main, scenario_experiment
from swarm_sim.tools.experiment.rows import (
    aggregate,
    closest_approach,
    CONTACT_M,
    failed,
    FIELDS,
    GENERALIZATION_FIELDS,
    generalization_row,
    NEAR_MISS_M,
    summarize_generalization,
    trial_row,
)
from swarm_sim.tools.experiment.runner import Episode, procedural_scenario, run_trials, Trial
from swarm_sim.tools.experiment.specs import (
    ANCHOR,
    controller_spec,
    DEFAULT_GNN,
    split_suffixes,
    suffixes,
    trial_spec,
)


__all__ = [
    'aggregate', 'ANCHOR', 'build_parser', 'closest_approach', 'CONTACT_M', 'controller_spec',
    'DEFAULT_GNN', 'Episode', 'failed', 'FIELDS', 'generalization', 'GENERALIZATION_FIELDS',
    'generalization_row', 'main', 'NEAR_MISS_M', 'procedural_scenario', 'run_trials',
    'scenario_experiment', 'split_suffixes', 'suffixes', 'summarize_generalization',
    'Trial', 'trial_row', 'trial_spec',
]
