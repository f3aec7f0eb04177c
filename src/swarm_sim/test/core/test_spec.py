"""The episode spec (no ROS): one YAML form, read back equal; errors name the key."""

import pytest

from swarm_sim.core.noise import NoiseParams
from swarm_sim.core.safety import SafetyParams
from swarm_sim.core.spec import (
    controller_parameters,
    dump_spec,
    EpisodeSpec,
    load_spec,
    PerceptionParams,
    relay_parameters,
    safety_from_parameters,
    SAFETY_PARAMETERS,
    spec_from_dict,
)


SPECS = [
    EpisodeSpec(),
    EpisodeSpec(scenario='two_obstacles', n_drones=8, seed=601, duration_s=4.5,
                clock='realtime', controller='boids', model='general_fast',
                noise=NoiseParams.uniform_sigma(0.8, dropout=0.25, delay_steps=2),
                perception=PerceptionParams(0.8, 'imm'),
                safety=SafetyParams(sigmas=1.5, epsilon=0.005), transport='inproc'),
    EpisodeSpec(noise=NoiseParams(position_sigma=0.3, model='uniform'), safety=SafetyParams()),
]


@pytest.mark.parametrize('spec', SPECS)
def test_a_spec_reads_back_from_its_yaml_equal(spec, tmp_path):
    path = tmp_path / 'spec.yaml'
    path.write_text(dump_spec(spec))
    assert load_spec(path) == spec


def test_a_partial_file_keeps_the_defaults_of_what_it_leaves_out(tmp_path):
    path = tmp_path / 'spec.yaml'
    path.write_text('seed: 3\nnoise: {position_sigma: 0.4}\nsafety: {}\n')
    spec = load_spec(path)
    assert spec == EpisodeSpec(seed=3, noise=NoiseParams(position_sigma=0.4),
                               safety=SafetyParams())
    assert spec.shielded and spec.scenario_overrides() == {'seed': 3}
    # Over another spec, a part replaces only the keys it has.
    over = spec_from_dict({'noise': {'dropout': 0.5}}, base=spec)
    assert over.noise == NoiseParams(position_sigma=0.4, dropout=0.5) and over.seed == 3


@pytest.mark.parametrize('text, message', [
    ('sead: 3\n', 'sead: unknown key (allowed: scenario, n_drones, seed'),
    ('noise: {sigma: 0.4}\n', 'noise.sigma: unknown key (allowed: position_sigma'),
    ('noise: 0.4\n', 'noise: must be a mapping of keys'),
    ('safety: true\n', 'safety: must be a mapping of keys (or null: no shield)'),
    ('seed: -1\n', 'seed must be an integer >= 0'),
    ('seed: 1.5\n', 'seed must be an integer >= 0'),
    ('clock: fast\n', 'clock must be one of lockstep, realtime'),
    ('perception: {filter_motion: kalman}\n', 'perception: filter_motion must be one of cv, imm'),
    ('noise: {dropout: 2}\n', 'noise: dropout must be a probability'),
    ('safety: {gain: 0}\n', 'safety: safety gain must be a finite number > 0'),
    ('- 1\n', 'top level: must be a mapping of keys'),
    ('seed: [1\n', 'not valid YAML'),
])
def test_a_bad_spec_is_one_line_that_names_the_file_and_the_key(text, message, tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ValueError) as error:
        load_spec(path)
    assert str(error.value).startswith(f'{path}: ') and message in str(error.value)
    assert '\n' not in str(error.value)


@pytest.mark.parametrize('safety', [None, SafetyParams(),
                                    SafetyParams(sigmas=1.0, gain=2.0, epsilon=0.01,
                                                 handover_radius=0.0, credit_scale=0.5)])
def test_the_node_parameters_give_the_controller_the_spec_s_shield(safety):
    # What the bring-up sets over the controller node's defaults, read back as the node does.
    defaults = {f'safety_{name}': getattr(SafetyParams(), name) for name in SAFETY_PARAMETERS}
    defaults['safety_distance'] = 0.0   # the node's own default: no shield
    spec = EpisodeSpec(perception=PerceptionParams(0.6, 'imm'), safety=safety)
    given = dict(controller_parameters(spec))
    assert given['filter_sigma'] == 0.6 and given['filter_motion'] == 'imm'
    read = safety_from_parameters({**defaults, **given}, horizon_s=0.2)
    if safety is None:
        assert not read.enabled
    else:
        assert read == safety
    # Settings at their defaults are left to the node (and to a --params-file).
    assert set(given) - {'filter_sigma', 'filter_motion', 'safety_distance'} == (
        set() if safety in (None, SafetyParams()) else
        {'safety_sigmas', 'safety_gain', 'safety_epsilon', 'safety_handover_radius',
         'safety_credit_scale'})


def test_the_relay_parameters_are_the_channel_s():
    noise = NoiseParams.uniform_sigma(0.5, dropout=0.1)
    assert dict(relay_parameters(EpisodeSpec(noise=noise))) == {
        'position_sigma': 0.5, 'velocity_sigma': 0.5, 'goal_sigma': 0.5, 'obstacle_sigma': 0.5,
        'model': 'gaussian', 'dropout': 0.1, 'delay_steps': 0}
