import dataclasses
import math
import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
import yaml

from boids_expert import config, dataset, plot
from boids_expert import generate as gen


COLLISION_DISTANCE = 0.1294  # [m] between drone centres, deployed reward
OBSTACLE_MARGIN = 0.0897  # [m] added to the obstacle radius, deployed reward


def run(capsys, *argv):
    code = gen.main([*map(str, argv), '--quiet'])
    return code, capsys.readouterr().err


def quality(data: dataset.Demonstrations):
    """Per trajectory: no pair collision, no obstacle collision, reached the goal."""
    boids, mask = data.boid_states()
    pos = boids[..., :data.dim].astype(np.float64)  # (B, T, N, dim)
    n = pos.shape[2]
    gaps = np.linalg.norm(pos[:, :, :, None] - pos[:, :, None], axis=-1)
    pairs = mask[:, None, :, None] & mask[:, None, None, :] & ~np.eye(n, dtype=bool)
    no_pair = np.where(pairs, gaps, np.inf).min(axis=(1, 2, 3)) >= COLLISION_DISTANCE
    obstacles = data.states[:, :, data.obstacle_slice, :2].astype(np.float64)
    radii = data.radii[:, data.obstacle_slice]
    planar = np.linalg.norm(pos[:, :, :, None, :2] - obstacles[:, :, None], axis=-1)
    clearance = np.where(mask[:, None, :, None], planar - radii[:, None, None], np.inf)
    no_obstacle = clearance.min(axis=(1, 2, 3)) >= OBSTACLE_MARGIN
    goal = data.states[:, 0, 0, :data.dim]
    to_goal = np.linalg.norm(pos - goal[:, None, None], axis=-1)
    mean = (to_goal * mask[:, None]).sum(-1) / mask.sum(-1)[:, None]  # (B, T)
    reached = (mean[:, -1] <= 0.2 * mean[:, 0]) | (mean[:, -1] < 0.5)
    return no_pair, no_obstacle, reached


# --------------------------------------------------------------------------- dataset quality

def test_default_dataset_quality():
    data = gen.generate(256, gen.DEFAULT_STEPS, 12345, gen.load_config())
    no_pair, no_obstacle, reached = quality(data)
    assert (no_pair & no_obstacle).mean() >= 0.99
    assert reached.mean() >= 0.95


def test_initial_conditions_are_safe_and_cover_the_deployment():
    config = gen.load_config()
    sp = config.sampling
    sc = gen.sample_scenarios(np.random.default_rng(0), 4096, sp)
    gaps = np.linalg.norm(sc.pos[:, :, None] - sc.pos[:, None], axis=-1) + 9 * np.eye(5)
    assert gaps.min() >= sp.formation_min_gap - 1e-9
    clearance = (np.linalg.norm(sc.pos[:, :, None] - sc.obstacles[:, None], axis=-1)
                 - sc.obstacle_radii[:, None])
    assert clearance.min() > OBSTACLE_MARGIN
    assert np.linalg.norm(sc.goal[:, None] - sc.obstacles, axis=-1).min() > (
        sp.obstacle_radius[1] + config.boids.size)
    # docs/design.md scenario: swarm centre (-1, 0.5), goal (3, 3), obstacle (1.5, 1.5) r 0.5.
    centre, goal, obstacle = np.array([-1.0, 0.5]), np.array([3.0, 3.0]), np.array([1.5, 1.5])
    line = goal - centre
    along = (obstacle - centre) @ line / (line @ line)
    side = (line[0] * (obstacle - centre)[1] - line[1] * (obstacle - centre)[0]) / np.hypot(*line)
    angle = math.degrees(math.atan2(line[1], line[0]))
    inside = [(np.all(goal >= sp.goal_low) and np.all(goal <= sp.goal_high)),
              sp.start_distance[0] <= np.hypot(*line) <= sp.start_distance[1],
              sp.approach_angle_deg[0] <= angle <= sp.approach_angle_deg[1],
              sp.obstacle_fraction[0] <= along <= sp.obstacle_fraction[1],
              sp.obstacle_offset[0] <= side <= sp.obstacle_offset[1],
              sp.obstacle_radius[0] <= 0.5 <= sp.obstacle_radius[1]]
    assert all(inside)


def test_chunk_size_does_not_change_the_data():
    config = gen.load_config()
    a = gen.generate(23, 6, 5, config, chunk_size=4)
    b = gen.generate(23, 6, 5, config)
    np.testing.assert_array_equal(a.states, b.states)


def test_3d_and_thesis_presets_generate():
    data3 = gen.generate(8, 4, 0, dataclasses.replace(
        gen.load_config(), sampling=dataclasses.replace(gen.load_config().sampling, dim=3)))
    assert data3.states.shape == (8, 4, 7, 6) and data3.dim == 3
    thesis = gen.generate(64, gen.DEFAULT_STEPS, 0, gen.load_config(gen.preset_path('thesis')))
    _, _, reached = quality(thesis)
    assert reached.mean() >= 0.95 and thesis.radii[0, 1] == 1.5


# --------------------------------------------------------------------------- CLI

def test_cli_writes_the_schema_and_is_deterministic(tmp_path, capsys):
    a, b, c = tmp_path / 'a.npz', tmp_path / 'b.npz', tmp_path / 'c.npz'
    assert run(capsys, '--out', a, '-n', 16, '-t', 4, '--seed', 7) == (0, '')
    assert run(capsys, '--out', b, '-n', 16, '-t', 4, '--seed', 7)[0] == 0
    assert run(capsys, '--out', c, '-n', 16, '-t', 4, '--seed', 8)[0] == 0
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes() != c.read_bytes()
    data = dataset.load(a)
    assert data.states.shape == (16, 4, 7, 4)
    np.testing.assert_array_equal(data.kinds, [0, 1, 2, 2, 2, 2, 2])
    assert data.mask.all() and np.all(data.n_boids == 5)
    assert data.dt == 0.2 and data.seed == 7 and data.dim == 2
    assert data.params['boids'] == gen.load_config().boids.to_dict()
    assert data.params['sampling']['max_agents'] == 5
    np.testing.assert_array_equal(data.states[:, :, :2, 2:], 0.0)  # goal, obstacle static
    assert sorted(p.name for p in tmp_path.iterdir()) == ['a.npz', 'b.npz', 'c.npz']


def test_cli_agent_range_pads_with_mask(tmp_path, capsys):
    out = tmp_path / 'd.npz'
    assert run(capsys, '--out', out, '-n', 200, '-t', 3, '--min-agents', 2,
               '--max-agents', 7)[0] == 0
    data = dataset.load(out)
    assert data.states.shape[2] == 1 + 1 + 7
    assert set(np.unique(data.n_boids)) == set(range(2, 8))
    boids, mask = data.boid_states()
    np.testing.assert_array_equal(mask.sum(1), data.n_boids)
    assert np.all(boids[~mask[:, None, :].repeat(3, 1)] == 0)
    assert np.all(data.radii[:, 2:][~mask] == 0)


def test_cli_progress_and_help(tmp_path, capsys):
    assert gen.main(['--out', str(tmp_path / 'p.npz'), '-n', '4', '-t', '2']) == 0
    assert 'wrote' in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        gen.main(['--help'])
    assert info.value.code == 0
    assert '--trajectories' in capsys.readouterr().out


def write_config(tmp_path, edit):
    doc = yaml.safe_load(gen.preset_path('default').read_text())
    edit(doc)
    path = tmp_path / 'cfg.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.mark.parametrize('args, message', [
    (['-n', 0], '--trajectories must be >= 1'),
    (['-t', 1], '--steps must be >= 2'),
    (['-n', 'many'], "invalid int value: 'many'"),
    (['--min-agents', 6, '--max-agents', 4], 'max_agents'),
    (['--config', 'MISSING'], 'missing boids parameter'),
    (['--config', 'NEGATIVE'], "'max_speed' must be >= 0"),
    (['--config', 'UNKNOWN'], "unknown sampling parameter(s) 'colour'"),
    (['--config', 'nowhere.yaml'], 'cannot read config'),
])
def test_cli_bad_input_gives_one_error_line(tmp_path, capsys, args, message):
    configs = {
        'MISSING': lambda d: d['boids'].pop('size'),
        'NEGATIVE': lambda d: d['boids'].update(max_speed=-1.0),
        'UNKNOWN': lambda d: d['sampling'].update(colour='red'),
    }
    args = [str(write_config(tmp_path, configs[a])) if a in configs else a for a in args]
    out = tmp_path / 'out.npz'
    code, err = run(capsys, '--out', out, '-n', 4, '-t', 3, *args)
    assert code != 0
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: ') and message in lines[0], err
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith('.tmp')]


def test_extends_overrides_only_the_keys_given():
    scaled, default = gen.load_config(gen.preset_path('scaled')), gen.load_config()
    changed = {k for k, v in dataclasses.asdict(scaled.boids).items()
               if dataclasses.asdict(default.boids)[k] != v}
    assert changed == {'alignment_weight', 'goal_slowdown_radius'}
    assert (scaled.boids.alignment_weight, scaled.boids.goal_slowdown_radius) == (3.0, 2.0)
    assert (scaled.sampling.min_agents, scaled.sampling.max_agents) == (3, 15)
    assert dataclasses.replace(scaled.sampling, min_agents=5, max_agents=5) == default.sampling


def test_extends_a_file_next_to_it_and_refuses_loops(tmp_path):
    (tmp_path / 'base.yaml').write_text(gen.preset_path('default').read_text())
    (tmp_path / 'fast.yaml').write_text('extends: base.yaml\nboids: {max_speed: 2.0}\n')
    fast = gen.load_config(tmp_path / 'fast.yaml')
    assert fast.boids.max_speed == 2.0 and fast.boids.size == gen.load_config().boids.size
    (tmp_path / 'a.yaml').write_text('extends: b.yaml\n')
    (tmp_path / 'b.yaml').write_text('extends: a.yaml\n')
    with pytest.raises(ValueError, match='loops back'):
        gen.load_config(tmp_path / 'a.yaml')
    (tmp_path / 'bad.yaml').write_text('extends: default\nboids: 3\n')
    with pytest.raises(ValueError, match="section 'boids' must be a mapping"):
        gen.load_config(tmp_path / 'bad.yaml')


def test_cli_unwritable_output(tmp_path, capsys):
    for out in (tmp_path / 'no' / 'such' / 'dir' / 'd.npz', tmp_path):
        code, err = run(capsys, '--out', out, '-n', 4, '-t', 3)
        assert code != 0 and err.count('\n') == 1 and err.startswith('error: ')
    assert list(tmp_path.iterdir()) == []


def test_interrupted_generation_leaves_nothing(tmp_path, capsys, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(gen, 'generate', interrupted)
    with pytest.raises(KeyboardInterrupt):
        gen.main(['--out', str(tmp_path / 'd.npz'), '--quiet'])
    assert list(tmp_path.iterdir()) == []


def test_module_runs_as_a_program(tmp_path):
    paths = [str(Path(gen.__file__).resolve().parents[1]), os.environ.get('PYTHONPATH', '')]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in paths if p))
    out = tmp_path / 'm.npz'
    result = subprocess.run([sys.executable, '-m', 'boids_expert.generate', '--out', str(out),
                             '-n', '3', '-t', '3', '--quiet'], env=env, capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert dataset.load(out).states.shape == (3, 3, 7, 4)


def test_config_found_from_source_tree():
    assert config.config_dir().joinpath('boids_default.yaml').is_file()
    assert gen.load_config() == gen.load_config(gen.preset_path('default'))
    with pytest.raises(ValueError, match='unknown preset'):
        gen.preset_path('fast')


# --------------------------------------------------------------------------- plot

def test_plot_writes_png(tmp_path, capsys):
    data_path = tmp_path / 'd.npz'
    assert run(capsys, '--out', data_path, '-n', 5, '-t', 8)[0] == 0
    png = tmp_path / 'd.png'
    assert plot.main([str(data_path), '--out', str(png), '--count', '4']) == 0
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    code = plot.main([str(tmp_path / 'missing.npz'), '--out', str(png)])
    err = capsys.readouterr().err
    assert code != 0 and 'error: ' in err and 'no such file' in err


def test_general_preset_draws_zero_to_three_obstacles_from_every_direction(tmp_path):
    config = gen.load_config(gen.preset_path('general'))
    assert config.sampling.obstacle_counts == (0, 3)
    data = gen.generate(400, 3, 7, config)
    obstacles = data.mask[:, 1:4]
    counts = obstacles.sum(axis=1)
    assert set(counts.tolist()) == {0, 1, 2, 3}
    # Absent obstacles come last, have no radius, and the boids ignore them.
    assert not np.any(obstacles[:, 1:] & ~obstacles[:, :-1])
    assert np.all(data.radii[:, 1:4][~obstacles] == 0.0)
    assert set(data.n_boids.tolist()) == set(range(3, 13))
    boids, mask = data.boid_states()
    centre = (boids[:, 0, :, :2] * mask[..., None]).sum(1) / mask.sum(1, keepdims=True)
    towards = data.states[:, 0, 0, :2] - centre
    angles = np.degrees(np.arctan2(towards[:, 1], towards[:, 0]))
    assert np.histogram(angles, bins=4, range=(-180, 180))[0].min() > 50
    dataset.save(tmp_path / 'general.npz', data)
    assert np.array_equal(dataset.load(tmp_path / 'general.npz').mask, data.mask)


def test_general_fast_preset_is_the_general_one_at_the_controllers_speed_limit():
    """The default GNN's expert: only max_speed differs from the general preset."""
    general = gen.load_config(gen.preset_path('general'))
    fast = gen.load_config(gen.preset_path('general_fast'))
    assert fast.sampling == general.sampling
    assert fast.boids.max_speed == 1.5 and general.boids.max_speed == 1.0
    assert dataclasses.replace(fast.boids, max_speed=general.boids.max_speed) == general.boids


def test_obstacle_count_range_is_validated():
    sampling = gen.load_config(gen.preset_path('general')).sampling.to_dict()
    with pytest.raises(ValueError, match="'n_obstacles' must be an integer >= 0 or a range"):
        gen.SamplingParams.from_dict({**sampling, 'n_obstacles': [3, 1]})
    with pytest.raises(ValueError, match="'n_obstacles' must be an integer >= 0 or a range"):
        gen.SamplingParams.from_dict({**sampling, 'n_obstacles': [0, 1.5]})
