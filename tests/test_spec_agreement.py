"""swarm_up, experiment and DAgger describe an episode with the same EpisodeSpec.

For the same settings (a GNN at noise 0.8, filtered at it with the IMM filter, shielded, seed
5), the command line, an experiment's controller spec and a DAgger configuration build equal
specs; the run folder's spec.yaml is what swarm_up flew (tests/test_graph.py flies it again).
"""

from dataclasses import replace

from swarm_gnn_controller.training.dagger import DaggerConfig
from swarm_sim.core.noise import NoiseParams
from swarm_sim.core.safety import SafetyParams
from swarm_sim.core.spec import EpisodeSpec, PerceptionParams
from swarm_sim.tools.experiment import controller_spec, trial_spec
from swarm_sim.tools.swarm_up_cli import build_parser, episode_from_args


EXPECTED = EpisodeSpec(controller='gnn', model='gnn_robust', seed=5,
                       noise=NoiseParams.uniform_sigma(0.8),
                       perception=PerceptionParams(0.8, 'imm'), safety=SafetyParams(),
                       transport='inproc')


def test_swarm_up_experiment_and_dagger_build_the_same_spec():
    args = build_parser().parse_args(['--transport', 'inproc', '--noise', '0.8', '--seed', '5',
                                      '--model', 'gnn_robust', '--filter-motion', 'imm'])
    assert episode_from_args(args) == EXPECTED
    # experiment's --controllers text, as its parser reads it
    assert trial_spec(*controller_spec('gnn_robust+imm+shield'), 0.8, seed=5) == EXPECTED
    dagger = DaggerConfig(filter=True, filter_motion='imm', shield=True).episode_spec(0.8)
    assert replace(dagger, model='gnn_robust', seed=5) == EXPECTED   # the learner has no name


def test_the_suffixes_and_flags_that_turn_things_off_agree():
    args = build_parser().parse_args(['--transport', 'inproc', '--noise', '0.4', '--filter-sigma',
                                      '0', '--no-shield', '--model', 'gnn_noise'])
    bare = replace(EXPECTED, model='gnn_noise', seed=None, noise=NoiseParams.uniform_sigma(0.4),
                   perception=PerceptionParams(), safety=None)
    assert episode_from_args(args) == bare
    assert trial_spec(*controller_spec('gnn_noise'), 0.4) == bare
    dagger = DaggerConfig(filter=False, shield=False).episode_spec(0.4)
    assert replace(dagger, model='gnn_noise') == bare
