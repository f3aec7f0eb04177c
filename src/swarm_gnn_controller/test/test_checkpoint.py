import os
from pathlib import Path
import subprocess
import sys

from conftest import make_dynamics, random_swarm
import pytest
import torch

from swarm_gnn_controller import checkpoint
from swarm_gnn_controller.checkpoint import CheckpointError, load_checkpoint, save_checkpoint


SHIPPED = ('gnn_clean', 'gnn_noise', 'gnn_scaled')


def test_round_trip_reproduces_outputs_exactly(tmp_path):
    dyn = make_dynamics(output_kind='delta_velocity', sensing_radius=1.5)
    path = tmp_path / 'm.pt'
    save_checkpoint(path, dyn, dt=0.2, train_config={'seed': 3}, metrics={'val': 0.5})
    ckpt = load_checkpoint(path)
    boids, mask, world = random_swarm(batch=4, n=6, m=2)
    with torch.no_grad():
        assert torch.equal(ckpt.dynamics.delta(boids, mask, world), dyn.delta(boids, mask, world))
    assert ckpt.dynamics.features == dyn.features
    assert ckpt.dynamics.model_config == dyn.model_config
    assert ckpt.dt == 0.2 and ckpt.train_config == {'seed': 3} and ckpt.metrics == {'val': 0.5}
    # Plain containers only: loadable without allowing arbitrary pickles.
    raw = torch.load(path, weights_only=True)
    assert raw['normalization']['delta']['std'] == dyn.delta_norm.std.tolist()


def test_names_resolve_to_the_models_directory(tmp_path, monkeypatch):
    save_checkpoint(tmp_path / 'my_model.pt', make_dynamics(), dt=0.2)
    monkeypatch.setattr(checkpoint, 'model_dirs', lambda: [tmp_path / 'none', tmp_path])
    assert load_checkpoint('my_model').source == str(tmp_path / 'my_model.pt')
    assert load_checkpoint('my_model.pt').source == str(tmp_path / 'my_model.pt')


def _one_line_error(arg) -> str:
    with pytest.raises(CheckpointError) as info:
        load_checkpoint(arg)
    message = str(info.value)
    assert '\n' not in message and len(message) <= 300
    return message


def test_missing_checkpoint_is_one_clear_error(tmp_path):
    assert 'not found' in _one_line_error('no_such_model')
    assert 'not found' in _one_line_error(str(tmp_path / 'missing.pt'))


def test_incompatible_files_are_one_clear_error(tmp_path):
    garbage = tmp_path / 'garbage.pt'
    garbage.write_bytes(b'not a checkpoint at all')
    assert 'cannot read' in _one_line_error(garbage)

    other = tmp_path / 'other.pt'
    torch.save({'weights': torch.zeros(3)}, other)
    assert 'not a swarm_gnn_controller checkpoint' in _one_line_error(other)

    good = tmp_path / 'good.pt'
    save_checkpoint(good, make_dynamics(), dt=0.2)
    raw = torch.load(good, weights_only=True)
    torch.save({**raw, 'feature_schema_version': 99}, tmp_path / 'future.pt')
    assert 'feature schema version 99' in _one_line_error(tmp_path / 'future.pt')
    raw['state_dict'].pop('net.node.0.weight')
    torch.save(raw, tmp_path / 'broken.pt')
    assert 'incompatible' in _one_line_error(tmp_path / 'broken.pt')


def test_loading_a_policy_imports_no_training_code():
    src = str(Path(__file__).resolve().parents[1])
    code = ('import sys; from swarm_gnn_controller.policy import GnnPolicy; '
            "bad = {'swarm_gnn_controller.training.train', "
            "'swarm_gnn_controller.training.evaluate', 'matplotlib', "
            "'rclpy', 'yaml'}; "
            'print(sorted(bad & set(sys.modules)))')
    env = {**os.environ, 'PYTHONPATH': src}
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == '[]'


# Single-step normalised error on the held-out split of the training data: gnn_clean meets the
# thesis's 0.06 (Table 3.1); gnn_noise was trained on noisy inputs and is scored on clean ones.
BOUND = {'gnn_clean': 0.06, 'gnn_noise': 0.2, 'gnn_scaled': 0.1}


@pytest.mark.parametrize('name', SHIPPED)
def test_shipped_models_load_by_name(name):
    ckpt = load_checkpoint(name)
    assert Path(ckpt.source).name == f'{name}.pt'
    assert ckpt.dt == pytest.approx(0.2)
    assert ckpt.metrics['test_split']['normalized_error']['1'] < BOUND[name]
    assert os.path.getsize(ckpt.source) < 1_000_000


@pytest.mark.parametrize('name, preset', [('gnn_general_fast', 'general_fast'),
                                          ('gnn_general', 'general')])
def test_general_models_predict_held_out_demonstrations_of_their_expert(tmp_path, name, preset):
    """The single-step normalised error of the general models (gnn_general_fast is the default
    controller) on 12 s demonstrations of their expert drawn with a seed no training used (the
    issue's bound: 0.03; the 512-trajectory held-out sets of models/README.md give 0.0156 and
    0.0196), from every direction, with 0-3 obstacles."""
    from boids_expert import dataset
    from boids_expert.generate import generate, load_config, preset_path
    from swarm_gnn_controller.training.data import load_npz, persistence_mse
    from swarm_gnn_controller.training.evaluate import rollout_error

    path = tmp_path / 'heldout.npz'
    dataset.save(path, generate(128, 60, 20_261_218, load_config(preset_path(preset))))
    data = load_npz(str(path))
    dyn = load_checkpoint(name).dynamics
    assert dyn.features.frame == 'goal'
    error = rollout_error(dyn, data, 1) / persistence_mse(data)
    assert error <= 0.03, error
