import dataclasses
import json

import numpy as np
import pytest

from boids_expert import dataset
from boids_expert.generate import generate, load_config


@pytest.fixture(scope='module')
def demos():
    config = load_config()
    sampling = dataclasses.replace(config.sampling, min_agents=3, max_agents=5)
    return generate(12, 5, 3, dataclasses.replace(config, sampling=sampling))


def test_round_trip_keeps_schema_dtypes_and_values(tmp_path, demos):
    path = tmp_path / 'd.npz'
    dataset.save(path, demos)
    with np.load(path) as raw:
        assert set(raw.files) >= {'states', 'kinds', 'mask', 'radii', 'n_boids', 'dt', 'seed',
                                  'dim', 'params', 'schema_version'}
        assert raw['states'].dtype == np.float32 and raw['kinds'].dtype == np.int8
        assert raw['mask'].dtype == np.bool_ and raw['radii'].dtype == np.float32
        assert raw['n_boids'].dtype == np.int32 and raw['dt'].dtype == np.float64
        assert raw['seed'].dtype == np.int64 and int(raw['schema_version']) == 1
        assert raw['params'].shape == () and raw['params'].dtype.kind == 'U'
    back = dataset.load(path)
    for key in ('states', 'kinds', 'mask', 'radii', 'n_boids'):
        np.testing.assert_array_equal(getattr(back, key), getattr(demos, key))
    assert (back.dt, back.seed, back.dim) == (0.2, 3, 2)
    assert back.params == json.loads(json.dumps(demos.params))
    assert back.boid_slice == slice(2, 7) and back.obstacle_slice == slice(1, 2)


def test_same_arrays_give_the_same_bytes(tmp_path, demos):
    dataset.save(tmp_path / 'a.npz', demos)
    dataset.save(tmp_path / 'b.npz', demos)
    assert (tmp_path / 'a.npz').read_bytes() == (tmp_path / 'b.npz').read_bytes()


def broken(demos, **changes):
    arrays = {k: np.array(v, copy=True) for k, v in demos.to_arrays().items()}
    for key, value in changes.items():
        if value is None:
            del arrays[key]
        elif callable(value):
            arrays[key] = value(arrays[key])
        else:
            arrays[key] = value
    return arrays


def _pad_nonzero(states):
    states = states.copy()
    states[..., -1, 0] = 1.0  # last boid slot of every trajectory
    return states


@pytest.mark.parametrize('changes, message', [
    (dict(mask=None), 'missing key(s) mask'),
    (dict(schema_version=np.int64(2)), 'schema_version 2 is not supported'),
    (dict(states=lambda s: s.astype(np.float64)), 'states has dtype float64'),
    (dict(kinds=lambda k: k[::-1].copy()), 'kinds must be one goal'),
    (dict(n_boids=lambda n: n + 1), 'n_boids does not match'),
    (dict(dim=np.int64(4)), 'dim must be 2 or 3'),
    (dict(radii=lambda r: r[:, :-1]), 'radii must have shape'),
    (dict(states=lambda s: np.where(np.isfinite(s), np.nan, s)), 'NaN'),
])
def test_validation_names_the_problem(tmp_path, demos, changes, message):
    path = tmp_path / 'bad.npz'
    dataset.write_npz(path, broken(demos, **changes))
    with pytest.raises(dataset.DatasetError) as info:
        dataset.load(path)
    assert message in str(info.value) and str(path) in str(info.value)


def test_padded_states_must_be_zero(tmp_path, demos):
    padded = ~demos.mask[:, -1]
    assert padded.any()
    path = tmp_path / 'bad.npz'
    dataset.write_npz(path, broken(demos, states=_pad_nonzero))
    with pytest.raises(dataset.DatasetError, match='padded boids must be 0'):
        dataset.load(path)


def test_unreadable_files(tmp_path):
    with pytest.raises(dataset.DatasetError, match='no such file'):
        dataset.load(tmp_path / 'missing.npz')
    (tmp_path / 'junk.npz').write_bytes(b'not a zip')
    with pytest.raises(dataset.DatasetError, match='not a readable .npz'):
        dataset.load(tmp_path / 'junk.npz')


def test_failed_write_leaves_nothing_behind(tmp_path, demos, monkeypatch):
    target = tmp_path / 'd.npz'
    target.write_bytes(b'old')

    def explode(*args, **kwargs):
        raise OSError(28, 'No space left on device')

    monkeypatch.setattr(dataset, 'write_npz', explode)
    with pytest.raises(OSError):
        dataset.save(target, demos)
    assert target.read_bytes() == b'old'
    assert [p.name for p in tmp_path.iterdir()] == ['d.npz']
