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
from swarm_gnn_controller import dagger, train
from swarm_gnn_controller.checkpoint import load_checkpoint
from swarm_gnn_controller.policy import GnnPolicy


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
    policy = dagger.LabellingPolicy(learner, expert)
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
            samples += dagger.fly_and_label((str(path), 'scaled', seed, 3.0, False, 1, False))[0]
        return dagger.closed_loop_error(samples)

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


def test_shielded_labels_keep_the_shields_margin():
    from swarm_sim.safety import SafetyParams, shield

    expert = make_policy('scaled')
    # A drone flying at a neighbour 0.3 m ahead (inside the shield's 0.25 m margin + room).
    own = np.array([[0.0, 0.0, 0.8, 0.0]])
    others = np.array([[[0.3, 0.0, 0.0, 0.0]]])
    args = (own, others, np.ones((1, 1), bool), np.array([[5.0, 0.0]]), np.zeros((1, 0, 2)),
            np.zeros((1, 0)))
    bare = dagger.LabellingPolicy(expert, expert)
    shielded = dagger.LabellingPolicy(expert, expert, label_safety=SafetyParams())
    bare.command(*args)
    shielded.command(*args)
    label_bare, label_shielded = bare.samples[0][5], shielded.samples[0][5]
    expected = shield(label_bare, 0, own[0], np.arange(2),
                      np.array([[0.0, 0.0, 0.5], [0.3, 0.0, 0.5]]), np.zeros((0, 3)),
                      np.zeros(0), (np.zeros(2), np.zeros(0)), SafetyParams())
    np.testing.assert_allclose(label_shielded, expected, rtol=1e-6)
    assert label_shielded[0] < label_bare[0]   # less closing speed towards the neighbour
