"""DAgger: labels come from the expert on the learner's own flights, and a round helps."""

import json

import numpy as np
import pytest

from boids_expert import dataset
from boids_expert.generate import (
    generate,
    GeneratorConfig,
    load_config,
    preset_path,
    SamplingParams,
)
from boids_expert.policy import make_policy
from swarm_gnn_controller.checkpoint import load_checkpoint
from swarm_gnn_controller.policy import GnnPolicy
from swarm_gnn_controller.training import dagger, labelling, train


@pytest.fixture(scope='module')
def tiny_problem(tmp_path_factory):
    """96 short Boids demonstrations of 3-5 boids and a small learner trained on them briefly."""
    folder = tmp_path_factory.mktemp('dagger')
    config = load_config(preset_path('general'))
    sampling = SamplingParams.from_dict({**config.sampling.to_dict(), 'min_agents': 3,
                                         'max_agents': 5})
    demos = folder / 'demos.npz'
    dataset.save(demos, generate(96, 20, 5, GeneratorConfig(config.boids, sampling)))
    out = folder / 'tiny.pt'
    train.train(train.TrainConfig(
        data=str(demos), out=str(out), curriculum=[[1, 4]], batch_size=16, lr=3e-3,
        threads=1, progress=False, frame='goal', edge_hidden=[32, 32], node_hidden=[16, 16]))
    return out, demos


def test_labelling_policy_flies_the_learner_and_keeps_the_experts_command():
    learner, expert = make_policy('default'), make_policy('scaled')
    policy = labelling.LabellingPolicy(learner, expert)
    own = np.array([[0.0, 0.0, 0.2, 0.0]])
    others = np.array([[[0.6, 0.1, 0.0, 0.0], [9.0, 9.0, 0.0, 0.0]]])
    mask = np.array([[True, False]])
    args = (own, others, mask, np.array([[3.0, 1.0]]), np.zeros((1, 1, 2)) + 1.5,
            np.array([[0.4]]))
    cmd = policy.command(*args)
    np.testing.assert_array_equal(cmd, learner.command(*args))
    (view_own, view_others, _, _, _, label, flown), = policy.samples
    np.testing.assert_allclose(label, expert.command(*args)[0], rtol=1e-6)
    np.testing.assert_allclose(flown, cmd[0], rtol=1e-6)
    assert view_others.shape == (1, 4)   # the masked row is not kept
    assert not np.allclose(label, flown)  # two different presets: a real label


def test_under_noise_the_learner_flies_its_noisy_view_and_is_labelled_from_the_truth():
    """Privileged imitation, the data path: inputs are what the learner saw, labels the truth's."""
    from swarm_sim.core.episode import fly
    from swarm_sim.core.pipeline import policy_inputs
    from swarm_sim.core.procedural import generate_scenario
    from swarm_sim.core.safety import SafetyParams
    from swarm_sim.core.spec import noisy_spec
    from swarm_sim.core.view import DroneView
    from swarm_sim.core.world import world_arrays

    learner, expert = make_policy('default'), make_policy('general_fast')
    policy = labelling.LabellingPolicy(learner, expert)
    scenario = generate_scenario(2_000_000).replace(duration_s=3.0)
    sigma = 0.8
    result = fly(scenario, policy, noisy_spec(sigma, 'cv', SafetyParams()))
    n, every = scenario.n_drones, scenario.pid_steps_per_ctrl
    ids, world = np.arange(n), world_arrays(scenario)
    assert len(policy.samples) == n * (round(3.0 * scenario.ctrl_hz))
    view_error, label_change, stds = [], [], []
    for j, (own, others, goal, obstacles, radii, label, flown) in enumerate(policy.samples):
        tick, i = divmod(j, n)
        position, velocity = result.position[tick * every], result.velocity[tick * every]
        truth = policy_inputs(i, DroneView.exact(
            np.r_[position[i, :2], velocity[i, :2]], ids, position, world.obstacle_centres,
            world.obstacle_radii, velocity=velocity, goal=world.goal))
        np.testing.assert_allclose(own, truth['own'][0], atol=1e-6)      # own state: exact
        # The label is the expert's command from the truth ...
        np.testing.assert_allclose(label, expert.command(**truth)[0], atol=1e-5)
        # ... the input the learner's noisy, filtered view, which it flew on.
        view_error.append(np.abs(others[:, :2] - truth['others'][0][:, :2]).mean())
        # The learner's input keeps the filter's uncertainty about each neighbour.
        assert others.shape[1] == 6 and np.all(others[:, 4:] > 0)
        stds.append(others[:, 4].mean())
        seen = {'own': own[None], 'others': others[None, :, :4],
                'others_std': others[None, :, 4:],
                'others_mask': np.ones((1, len(others)), bool), 'goal': goal[None],
                'obstacles': obstacles[None], 'obstacle_radii': radii[None]}
        np.testing.assert_allclose(flown, learner.command(**seen)[0], atol=1e-5)
        label_change.append(np.linalg.norm(label - expert.command(**seen)[0]))
    assert 0.1 < np.mean(view_error) < sigma       # filtered: off, but less than the noise
    assert 0.1 < np.mean(stds) < sigma             # and the filter says by about how much
    assert np.mean(label_change) > 0.05            # a label from the view would differ


def test_noise_sigmas_take_turns_and_bad_ones_are_refused(capsys):
    cfg = dagger.DaggerConfig.from_sources(None, {'model': 'm', 'out': 'o.pt',
                                                  'noise_sigmas': [0, 0.8]})
    assert cfg.noise_sigmas == [0.0, 0.8] and all(isinstance(x, float) for x in cfg.noise_sigmas)
    assert dagger.main(['--model', 'gnn_clean', '--out', '/tmp/x.pt', '--noise-sigmas',
                        '-0.1']) == 1
    assert 'noise_sigmas must be a list of numbers >= 0' in capsys.readouterr().err
    with pytest.raises(ValueError, match='safety: .*unexpected keyword'):
        dagger.DaggerConfig.from_sources(None, {'model': 'm', 'out': 'o.pt',
                                                'safety': {'handover': 1.0}})


def test_a_dagger_round_lowers_the_closed_loop_error(tiny_problem, tmp_path):
    learner, demos = tiny_problem
    out = tmp_path / 'after.pt'
    report = dagger.dagger(dagger.DaggerConfig(
        model=str(learner), out=str(out), demos=str(demos), demo_batch_size=64, rounds=1,
        episodes_per_round=2, duration_s=3.0, epochs_per_round=10, batch_size=64, lr=1e-3,
        lr_final=1e-3, workers=1, threads=1, progress=False))
    first = report['rounds'][0]
    assert first['labels_this_round'] > 100
    # The same two scenarios flown before and after the round: the learner's command error
    # against the expert on the states it visits itself must fall.
    seeds = list(range(first['seeds'][0], first['seeds'][1] + 1))

    def error(path):
        samples = []
        for seed in seeds:
            samples += labelling.fly_and_label(
                (str(path), dagger.DaggerConfig(expert='scaled', duration_s=3.0), seed, 0.0))[0]
        return labelling.closed_loop_error(samples)

    before, after = error(learner), error(out)
    assert before == pytest.approx(first['closed_loop_error'], rel=1e-6)
    assert after < 0.75 * before   # measured: 0.042 -> 0.022 (m/s)^2
    saved = load_checkpoint(out)
    assert saved.train_config['dagger']['rounds'] == 1
    assert len(saved.metrics['dagger_rounds']) == 2
    assert GnnPolicy.from_checkpoint(out).dynamics.features.frame == 'goal'
    assert json.loads((tmp_path / 'after_report.json').read_text())['labels'] == \
        first['labels_this_round']
    assert (tmp_path / 'after_dagger.png').stat().st_size > 0


def test_bad_configs_are_refused_with_one_line(capsys):
    assert dagger.main(['--model', 'gnn_clean', '--out', '/tmp/x.pt', '--rounds', '0']) == 1
    assert 'rounds must be >= 1' in capsys.readouterr().err
    assert dagger.main(['--model', 'no_such_model', '--out', '/tmp/x.pt']) == 1
    assert "checkpoint 'no_such_model' not found" in capsys.readouterr().err
    with pytest.raises(ValueError, match="filter_motion must be one of cv, imm, got 'ca'"):
        dagger.DaggerConfig.from_sources(None, {'model': 'm', 'out': 'o.pt',
                                                'filter_motion': 'ca'})
    cfg = dagger.DaggerConfig.from_sources(None, {'model': 'm', 'out': 'o.pt',
                                                  'filter_motion': 'imm'})
    assert cfg.filter_motion == 'imm'
    with pytest.raises(ValueError, match='size_handover_radius and goal_size_per_sigma must be'):
        dagger.DaggerConfig.from_sources(None, {'model': 'm', 'out': 'o.pt',
                                                'size_handover_radius': -1.0})


def test_shielded_labels_keep_the_shields_margin():
    from swarm_sim.core.safety import SafetyParams, shield
    from swarm_sim.core.view import DroneView

    expert = make_policy('scaled')
    # A drone flying at a neighbour 0.3 m ahead (inside the shield's 0.25 m margin + room).
    own = np.array([[0.0, 0.0, 0.8, 0.0]])
    others = np.array([[[0.3, 0.0, 0.0, 0.0]]])
    args = (own, others, np.ones((1, 1), bool), np.array([[5.0, 0.0]]), np.zeros((1, 0, 2)),
            np.zeros((1, 0)))
    bare = labelling.LabellingPolicy(expert, expert)
    shielded = labelling.LabellingPolicy(expert, expert, label_safety=SafetyParams())
    bare.command(*args)
    shielded.command(*args)
    label_bare, label_shielded = bare.samples[0][5], shielded.samples[0][5]
    view = DroneView.exact(own[0], np.arange(2), np.array([[0.0, 0.0, 0.5], [0.3, 0.0, 0.5]]),
                           np.zeros((0, 3)), np.zeros(0))
    expected = shield(label_bare, 0, view, SafetyParams())
    np.testing.assert_allclose(label_shielded, expected, rtol=1e-6)
    assert label_shielded[0] < label_bare[0]   # less closing speed towards the neighbour


def test_a_batched_labelling_flight_keeps_every_drones_samples_in_order():
    """DAgger with ``batched``: one learner and one expert call per tick for the swarm; the
    samples are the per-drone flight's, drone by drone, to float rounding."""
    from swarm_sim.core.episode import fly, LoopParams
    from swarm_sim.core.procedural import generate_scenario
    from swarm_sim.core.safety import SafetyParams
    from swarm_sim.core.spec import noisy_spec

    scenario = generate_scenario(2_000_001).replace(duration_s=2.0)
    spec = noisy_spec(0.4, 'cv', SafetyParams())
    flights = []
    for batched in (False, True):
        policy = labelling.LabellingPolicy(GnnPolicy.from_checkpoint('gnn_robust'),
                                           make_policy('general_fast'))
        fly(scenario, policy, spec, loop=LoopParams(batched=batched))
        flights.append(policy.samples)
    one, batch = flights
    assert len(batch) == len(one) == scenario.n_drones * round(2.0 * scenario.ctrl_hz)
    for a, b in zip(one, batch, strict=True):
        for part_a, part_b in zip(a, b, strict=True):   # own, others, ..., label, command
            np.testing.assert_allclose(part_b, part_a, rtol=0, atol=1e-3)


def test_the_noisy_expert_widens_the_swarm_on_the_way_and_packs_it_at_the_goal():
    """expert_at with a hand-over: the wide expert far out, the noise-free size at the goal."""
    from dataclasses import replace

    from boids_expert.boids import BoidsPolicy

    base = make_policy('general_fast')
    cfg = dagger.DaggerConfig(model='m', out='o', size_per_sigma=0.3, size_handover_radius=1.0)
    expert = labelling.expert_at(base, 0.8, cfg)
    wide = BoidsPolicy(replace(base.params, size=base.params.size + 0.24))
    goal = np.array([[0.0, 0.0]])
    obstacles, radii = np.zeros((1, 0, 2)), np.zeros((1, 0))

    def commands(x):   # a drone at (x, 0), a neighbour 0.55 m to its side
        own = np.array([[x, 0.0, 0.0, 0.0]])
        others = np.array([[[x, 0.55, 0.0, 0.0]]])
        args = (own, others, np.array([[True]]), goal, obstacles, radii)
        return expert.command(*args), wide.command(*args), base.command(*args)

    far, far_wide, _ = commands(3.0)      # beyond twice the radius: the wide expert
    np.testing.assert_array_equal(far, far_wide)
    near, near_wide, near_base = commands(0.8)   # within the radius: the noise-free one
    np.testing.assert_array_equal(near, near_base)
    assert near_wide[0, 1] < near_base[0, 1] - 1e-3   # the wide one would push it away more
    half, half_wide, half_base = commands(1.5)   # half way: half of each
    np.testing.assert_allclose(half, 0.5 * (half_wide + half_base), rtol=1e-12)
    assert labelling.expert_at(base, 0.0, cfg) is base   # no noise: the expert itself
    with pytest.raises(ValueError, match='hand-over radius'):
        labelling.HandoverExpert(wide, base, 0.0)
