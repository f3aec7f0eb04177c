"""Small runs of the Chapter 4 experiments: both transports agree, reruns resume."""

import csv
import json
import shutil
import subprocess

import pytest


METRICS = ('episode_reward', 'collisions', 'drones_at_goal', 'mean_time_to_goal_s',
           'first_collision_time_s', 'centroid_goal_distance_m')


def experiment(*args, timeout=900):
    return subprocess.run([shutil.which('ros2'), 'run', 'swarm_sim', 'experiment', args[0],
                           '--quiet', *args[1:]], capture_output=True, text=True,
                          timeout=timeout)


def rows(folder):
    with (folder / 'trials.csv').open(newline='') as stream:
        return sorted(csv.DictReader(stream),
                      key=lambda r: (r['controller'], r['model'], float(r['sigma']),
                                     int(r['n_drones']), int(r['trial'])))


@pytest.mark.parametrize('command', [
    # Noisy (the scale run below is noise-free): every filter and the shield, and the relays'
    # noise on an unfiltered controller (boids); two trials so the trial seeds are compared too.
    ['noise-sweep', '--controllers', 'gnn_noise+imm', 'gnn_noise+kf+shield', 'boids',
     '--sigmas', '0.6', '--trials', '2', '--duration', '4'],
    ['scale', '--controllers', 'boids', '--drones', '6', '--scaled', 'gnn_scaled',
     '--scaled-drones', '7', '--trials', '1', '--duration', '4'],
], ids=['noise-sweep', 'scale'])
def test_ros_and_inproc_transports_agree(tmp_path, command):
    inproc, ros = tmp_path / 'inproc', tmp_path / 'ros'
    result = experiment(*command, '--output', str(inproc), '--workers', '2')
    assert result.returncode == 0, result.stderr
    result = experiment(*command, '--output', str(ros), '--transport', 'ros')
    assert result.returncode == 0, result.stderr
    a, b = rows(inproc), rows(ros)
    assert len(a) == len(b) > 0
    for x, y in zip(a, b, strict=True):
        assert {k: x[k] for k in METRICS} == {k: y[k] for k in METRICS}
    summary = json.loads((inproc / 'summary.json').read_text())
    assert summary['points'] and all(p['trials'] >= 1 for p in summary['points'])
    figure = 'noise_sweep.png' if command[0] == 'noise-sweep' else 'scale.png'
    assert (inproc / figure).stat().st_size > 10_000


def test_controller_suffixes_parse_in_either_order():
    import argparse

    from swarm_sim.tools.experiment import controller_spec

    assert controller_spec('gnn_noise+kf+shield') == ('gnn+kf+shield', 'gnn_noise')
    assert controller_spec('gnn_noise+shield+kf') == ('gnn+kf+shield', 'gnn_noise')
    assert controller_spec('boids+shield') == ('boids+shield', 'default')
    assert controller_spec('gnn_robust+shield+imm') == ('gnn+imm+shield', 'gnn_robust')
    for text in ('gnn_noise+kf+kf', 'boids+ekf', 'gnn_noise+kf+imm', 'gnn_noise+imm+kf'):
        with pytest.raises(argparse.ArgumentTypeError, match='unknown or repeated suffix'):
            controller_spec(text)


def test_the_shield_keeps_the_noisy_swarm_apart_at_sigma_0_8(tmp_path):
    """Issues 7 and 18 in small, seeds 0-9 (chosen on by neither): with the filter, gnn_noise
    touches in 5 of these 10 trials; the recommended configuration for noise, gnn_robust with
    the filter and the shield (its hand-over included), in none (2026-12-18; 3 of 40 on the
    held-out seeds of docs/noise.md). gnn_noise+kf+shield touched in 2 of the 10 with the
    hand-over, 1 without (20 trials: 2)."""
    out = tmp_path / 'sweep'
    result = experiment('noise-sweep', '--controllers', 'gnn_noise+kf', 'gnn_robust+kf+shield',
                        '--sigmas', '0.8', '--trials', '10', '--output', str(out))
    assert result.returncode == 0, result.stderr
    collided = {}
    for row in rows(out):
        collided.setdefault(row['controller'], []).append(int(row['collided']))
    assert sum(collided['gnn+kf']) >= 4
    assert sum(collided['gnn+kf+shield']) <= 1


def test_rerun_skips_finished_trials_and_refuses_another_experiment(tmp_path):
    out = str(tmp_path / 'sweep')
    base = ['noise-sweep', '--controllers', 'boids', '--sigmas', '0.3', '--trials', '2',
            '--duration', '2', '--output', out, '--workers', '1']
    assert experiment(*base).returncode == 0
    first = rows(tmp_path / 'sweep')
    assert experiment(*base).returncode == 0
    assert rows(tmp_path / 'sweep') == first          # nothing ran twice
    other = experiment(*base[:-4], '--trials', '3', '--output', out)
    assert other.returncode == 2 and 'different experiment' in other.stderr


def test_noise_hurts_the_expert_in_the_sweep(tmp_path):
    out = tmp_path / 'sweep'
    result = experiment('noise-sweep', '--controllers', 'boids', '--sigmas', '0', '1.0',
                        '--trials', '3', '--output', str(out))
    assert result.returncode == 0, result.stderr
    points = {p['sigma']: p for p in json.loads((out / 'summary.json').read_text())['points']}
    assert points[1.0]['episode_reward']['mean'] < points[0.0]['episode_reward']['mean']


def test_scale_with_models_given_as_paths_plots_each_trajectory(tmp_path):
    from ament_index_python.packages import get_package_share_directory

    from boids_expert.generate import preset_path

    model = f'{get_package_share_directory("swarm_gnn_controller")}/models/gnn_scaled.pt'
    out = tmp_path / 'scale'
    result = experiment('scale', '--controllers', f'boids:{preset_path("default")}',
                        '--drones', '5', '--scaled', f'gnn:{model}', '--scaled-drones', '6',
                        '--trials', '1', '--duration', '2', '--output', str(out))
    assert result.returncode == 0, result.stderr
    plots = sorted(p.name for p in (out / 'trajectories').iterdir())
    assert plots == ['boids_boids_default_n5.png', 'gnn_scaled_n6.png']


def test_generalization_on_the_ros_graph_writes_the_inproc_row(tmp_path):
    command = ['generalization', '--episodes', '1', '--seeds', 'test', '--controllers',
               'boids:general_fast', '--duration', '3']   # the anchor: one controller
    for transport in ('ros', 'inproc'):
        result = experiment(*command, '--transport', transport, '--output',
                            str(tmp_path / transport))
        assert result.returncode == 0, result.stderr
    with (tmp_path / 'ros' / 'trials.csv').open(newline='') as stream:
        ros, = csv.DictReader(stream)
    with (tmp_path / 'inproc' / 'trials.csv').open(newline='') as stream:
        inproc, = csv.DictReader(stream)
    assert (ros['controller'], ros['model']) == ('boids', 'general_fast')
    assert int(ros['n_drones']) >= 3
    assert not list(tmp_path.glob('ros/.trial.*'))   # the scenario file went with its run
    keys = ('seed', 'n_drones', 'n_obstacles', 'collisions', 'drones_at_goal',
            'time_to_goal_s', 'mean_time_to_goal_s', 'episode_reward')
    assert {k: ros[k] for k in keys} == {k: inproc[k] for k in keys}
