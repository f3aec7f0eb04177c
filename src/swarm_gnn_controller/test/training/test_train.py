import json
from pathlib import Path

from conftest import simple_boids
import numpy as np
import pytest
import torch

from swarm_gnn_controller.checkpoint import load_checkpoint
from swarm_gnn_controller.graph import World
from swarm_gnn_controller.training import evaluate, train
from swarm_gnn_controller.training.train import (
    epoch_batches,
    rotate_windows,
    TABLE_3_1,
    TrainConfig,
)


CONFIG_DIR = Path(__file__).resolve().parents[2] / 'config'


def test_tiny_training_run_learns_and_writes_its_report(tiny_npz, tmp_path, capsys):
    out = tmp_path / 'tiny.pt'
    rc = train.main(['--data', tiny_npz, '--out', str(out), '--curriculum', '1:6,3:2,1:4',
                     '--no-progress', '--threads', '1', '--batch-size', '8', '--lr', '3e-3'])
    assert rc == 0
    report = json.loads((tmp_path / 'tiny_report.json').read_text())
    history = report['history']
    assert len(history) == 12 and [h['horizon'] for h in history[5:8]] == [1, 3, 3]
    assert history[-1]['train_loss'] < 0.5 * history[0]['train_loss']
    assert history[-1]['val_single_step'] < history[0]['val_single_step']
    assert (tmp_path / 'tiny_loss.png').stat().st_size > 0
    assert 'train_time_s' in json.loads(capsys.readouterr().out.strip().splitlines()[-1])

    ckpt = load_checkpoint(out)
    assert ckpt.train_config['curriculum'] == [[1, 6], [3, 2], [1, 4]]
    assert ckpt.metrics['stages'][0]['horizon'] == 1

    assert evaluate.main(['--model', str(out), '--data', tiny_npz, '--horizons', '1', '4',
                          '--threads', '1']) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result['normalized_error']) == {'1', '4'}
    assert result['normalized_error']['1'] < result['normalized_error']['4']
    assert set(result['per_agent_count']) == {'3', '4', '5'}


def test_evaluate_warns_when_the_expert_differs(tiny_npz, tmp_path, capsys):
    out = str(tmp_path / 'm.pt')
    assert train.main(['--data', tiny_npz, '--out', out, '--curriculum', '1:1',
                       '--no-progress']) == 0
    assert load_checkpoint(out).data['params'] == {'boids': {'size': 0.3}}
    other = tmp_path / 'other.npz'
    np.savez(other, **simple_boids(params={'boids': {'size': 0.5}}))
    capsys.readouterr()
    assert evaluate.main(['--model', out, '--data', str(other), '--horizons', '1']) == 0
    captured = capsys.readouterr()
    assert 'size 0.5 (trained on 0.3)' in json.loads(captured.out)['warning']
    assert 'warning' in captured.err


def test_same_seed_same_model(tiny_npz, tmp_path):
    args = ['--data', tiny_npz, '--curriculum', '1:2,2:1', '--no-progress', '--threads', '1']
    for name in ('a', 'b'):
        assert train.main(args + ['--out', str(tmp_path / f'{name}.pt')]) == 0
    a = load_checkpoint(tmp_path / 'a.pt').dynamics.state_dict()
    b = load_checkpoint(tmp_path / 'b.pt').dynamics.state_dict()
    assert all((a[k] == b[k]).all() for k in a)


def test_noise_augmentation_runs(tiny_npz, tmp_path):
    assert train.main(['--data', tiny_npz, '--out', str(tmp_path / 'n.pt'), '--curriculum',
                       '2:1', '--noise-sigma', '0.1', '--no-progress', '--threads', '1']) == 0


def test_default_schedule_is_table_3_1():
    assert TrainConfig().curriculum == TABLE_3_1 == [[1, 80], [2, 40], [4, 20], [8, 10],
                                                     [16, 5], [1, 160]]


def test_yaml_then_flags(tmp_path):
    path = tmp_path / 'c.yaml'
    path.write_text('seed: 4\nbatch_size: 32\nnoise_sigma: 0.1\n')
    cfg = TrainConfig.from_sources(str(path), {'seed': 9, 'lr': None})
    assert (cfg.seed, cfg.batch_size, cfg.noise_sigma, cfg.lr) == (9, 32, 0.1, 1e-3)
    path.write_text('batch_sise: 32\n')
    with pytest.raises(ValueError, match='batch_sise'):
        TrainConfig.from_sources(str(path), {})


@pytest.mark.parametrize('name', ['train_clean', 'train_noise', 'train_scaled'])
def test_shipped_configs_are_valid(name):
    cfg = TrainConfig.from_sources(str(CONFIG_DIR / f'{name}.yaml'), {})
    assert cfg.curriculum == TABLE_3_1
    assert (cfg.noise_sigma > 0) == (name == 'train_noise')


def test_defaults_are_the_gnn_clean_recipe():
    assert TrainConfig.from_sources(str(CONFIG_DIR / 'train_clean.yaml'), {}) == TrainConfig()


def test_bad_data_is_one_clear_error(tmp_path, capsys):
    bad = tmp_path / 'bad.npz'
    bad.write_bytes(b'nope')
    assert train.main(['--data', str(bad), '--out', str(tmp_path / 'x.pt')]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith('train:') and '\n' not in err


def test_rotation_augmentation_is_a_rigid_rotation():
    states = torch.randn(3, 4, 5, 4)
    world = World(torch.randn(3, 2), torch.randn(3, 2, 2), torch.rand(3, 2),
                  torch.ones(3, 2, dtype=torch.bool))
    angle = torch.tensor([0.0, np.pi / 2, 1.0])
    rs, rw = rotate_windows(states, world, angle)
    torch.testing.assert_close(rs[0], states[0])
    torch.testing.assert_close(rs[1, ..., 0], -states[1, ..., 1])  # x' = -y for 90 degrees
    torch.testing.assert_close(rs[1, ..., 3], states[1, ..., 2])   # vy' = vx
    rel = rs[..., :2] - rw.goal[:, None, None]
    torch.testing.assert_close(rel.norm(dim=-1),
                               (states[..., :2] - world.goal[:, None, None]).norm(dim=-1))


def test_epoch_batches_cover_every_trajectory_and_never_mix_counts():
    n_boids = np.array([3, 5, 3, 12, 5, 5, 3])
    batches = epoch_batches(n_boids, 2, steps=10, horizon=4, batch_size=2,
                            rng=np.random.default_rng(0))
    seen = np.concatenate([t for t, _, _ in batches])
    assert sorted(seen.tolist()) == sorted(list(range(7)) * 2)
    for traj, start, n in batches:
        assert (n_boids[traj] == n).all() and len(traj) <= 2
        assert ((start >= 0) & (start + 4 <= 9)).all()
