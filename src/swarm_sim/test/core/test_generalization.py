"""The generalization benchmark: procedural scenarios, the experiment's files, Wilson intervals."""

import csv
import json
import math

import numpy as np
import pytest

from swarm_sim.core.procedural import (
    generate_scenario,
    goal_tolerance,
    seed_kind,
    seed_range,
    SEED_RANGES,
)
from swarm_sim.runs import stats
from swarm_sim.tools import experiment


def test_the_same_seed_gives_the_same_scenario():
    seed = seed_range('test', 1)[0]
    assert generate_scenario(seed).to_dict() == generate_scenario(seed).to_dict()
    assert generate_scenario(seed).to_dict() != generate_scenario(seed + 1).to_dict()


def _planar(obstacle):
    return np.asarray(obstacle.centre[:2], float)


def test_tune_scenarios_vary_and_keep_their_clearances():
    counts, shapes, quadrants, sizes = set(), set(), set(), set()
    for seed in seed_range('tune', 200):
        s = generate_scenario(seed)
        assert 3 <= s.n_drones <= 12
        sizes.add(s.n_drones)
        assert s.goal_tolerance == pytest.approx(goal_tolerance(s.n_drones))
        counts.add(len(s.obstacles))
        starts = np.asarray(s.start_positions, float)
        goal = np.asarray(s.goal, float)
        for i, o in enumerate(s.obstacles):
            shapes.add(o.shape)
            centre = _planar(o)
            assert np.linalg.norm(starts - centre, axis=1).min() - o.radius >= 1.0 - 1e-9
            assert np.linalg.norm(goal - centre) - o.radius >= s.goal_tolerance + 0.5 - 1e-9
            for other in s.obstacles[i + 1:]:
                gap = np.linalg.norm(centre - _planar(other)) - o.radius - other.radius
                assert gap >= 1.5 - 1e-9
        dx, dy = goal - starts.mean(axis=0)
        quadrants.add((dx >= 0, dy >= 0))
    assert counts == {0, 1, 2, 3}
    assert shapes == {'sphere', 'cylinder'}
    assert len(quadrants) == 4
    assert {3, 12} <= sizes


def test_goal_tolerance_keeps_the_area_per_drone():
    assert goal_tolerance(3) == 0.75
    assert goal_tolerance(5) == 0.75
    assert goal_tolerance(12) == pytest.approx(1.162, abs=1e-3)


def test_seed_ranges_are_apart_and_named_back():
    spans = sorted((start, start + size, name) for name, (start, size) in SEED_RANGES.items())
    for (_, end, _), (start, _, _) in zip(spans, spans[1:], strict=False):
        assert end <= start
    for start, end, name in spans:
        assert seed_kind(start) == name and seed_kind(end - 1) == name
        assert seed_range(name, 3, 5) == [start + 5, start + 6, start + 7]
    assert seed_kind(0) == 'other'
    assert seed_kind(spans[-1][1]) == 'other'
    with pytest.raises(ValueError):
        seed_range('tune', 2, SEED_RANGES['tune'][1] - 1)


def test_wilson_interval_known_values():
    low, high = stats.wilson_interval(0, 10)
    assert low == 0.0 and high == pytest.approx(0.2775, abs=1e-4)
    low, high = stats.wilson_interval(10, 10)
    assert low == pytest.approx(0.7225, abs=1e-4) and high == 1.0
    low, high = stats.wilson_interval(5, 10)
    assert (low, high) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert stats.wilson_interval(0, 0) == (None, None)


def test_time_to_goal_is_the_last_arrival_and_only_when_all_arrived():
    scenario = generate_scenario(seed_range('test', 1)[0], n_drones=3)
    summary = {'collisions': 0, 'drones_at_goal': 3, 'episode_reward': 1.0, 'wall_time_s': 0.1,
               'per_drone': [{'reached_goal': True, 'time_to_goal_s': t} for t in (4, 6, 5)]}
    row = experiment.generalization_row(
        experiment.Episode('boids', 'default', 0.0, 0, 1, None), scenario, summary)
    assert row['time_to_goal_s'] == 6.0 and row['mean_time_to_goal_s'] == 5.0
    assert row['contact_free'] == 1 and row['all_at_goal'] == 1 and not experiment.failed(row)
    summary['per_drone'][1] = {'reached_goal': False, 'time_to_goal_s': None}
    summary.update(drones_at_goal=2, collisions=1)
    row = experiment.generalization_row(
        experiment.Episode('boids', 'default', 0.0, 0, 1, None), scenario, summary)
    assert row['time_to_goal_s'] is None and row['mean_time_to_goal_s'] == 4.5
    assert row['contact_free'] == 0 and row['all_at_goal'] == 0 and experiment.failed(row)


def test_boids_is_always_the_anchor():
    parser = experiment.build_parser()
    args = parser.parse_args(['generalization'])
    assert args.controllers == [experiment.controller_spec(experiment.DEFAULT_GNN + '+shield'),
                                experiment.controller_spec(experiment.DEFAULT_GNN),
                                ('boids', 'general_fast')]
    assert experiment.DEFAULT_GNN == 'gnn_general_fast'   # whose expert general_fast is
    assert args.seeds == 'heldout' and args.episodes == 200 and args.sigma == 0.0


def _rows(folder):
    with (folder / 'trials.csv').open(newline='') as stream:
        return list(csv.DictReader(stream))


def test_generalization_writes_resumes_and_refuses_bad_input(tmp_path, capsys):
    out = tmp_path / 'gen'
    argv = ['generalization', '--episodes', '2', '--seeds', 'test', '--workers', '1',
            '--controllers', 'boids:general_fast', '--duration', '3', '--output', str(out),
            '--quiet']
    assert experiment.main(argv) == 0
    assert capsys.readouterr().out.splitlines()[-1] == (
        f'2 episodes; results in {out} (trials.csv, summary.json, generalization.png)')
    rows = _rows(out)
    assert [(r['controller'], int(r['seed'])) for r in rows] == [
        ('boids', s) for s in seed_range('test', 2)]
    for row in rows:
        assert int(row['n_drones']) == generate_scenario(int(row['seed'])).n_drones
        assert row['contact_free'] in ('0', '1') and row['all_at_goal'] in ('0', '1')
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['seeds'] == {'range': 'test', 'first': seed_range('test', 1)[0], 'count': 2,
                                'offset': 0}
    assert summary['sigma'] == 0.0
    entry, = summary['controllers']
    assert entry['episodes'] == 2
    for metric in ('contact_free', 'all_at_goal'):
        low, high = entry[metric]['wilson95']
        assert 0.0 <= low <= entry[metric]['share'] <= high <= 1.0
    assert set(entry['by_obstacles']) == {'0', '1', '2', '3'}
    assert set(entry['by_drones']) == {'3-5', '6-8', '9-12'}
    assert sum(b['episodes'] for b in entry['by_drones'].values()) == 2
    assert set(entry['time_to_goal_s']) == {'mean', 'ci95', 'median', 'n'}
    assert (out / 'generalization.png').stat().st_size > 10_000
    failures = sorted(p.name for p in (out / 'failures').iterdir())
    assert len(failures) == sum(experiment.failed(r) for r in rows)
    assert all(name.startswith('boids_') and name.endswith('.png') for name in failures)

    assert experiment.main(argv) == 0          # resumed: nothing runs twice
    assert _rows(out) == rows
    capsys.readouterr()

    assert experiment.main([*argv, '--sigma', '0.1']) == 2
    assert 'different experiment' in capsys.readouterr().err

    empty = tmp_path / 'none'
    for bad in (['--episodes', '0'], ['--offset', '-1'], ['--sigma', '-1'],
                ['--controllers', 'gnn_no_such_model'], ['--batched', '--transport', 'ros']):
        assert experiment.main(['generalization', '--output', str(empty), '--quiet',
                                *bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith('error: ')
        assert not empty.exists()


def test_summary_breakdowns_table_and_figure(tmp_path, capsys):
    rows = [
        {'controller': 'boids', 'model': 'default', 'contact_free': '1', 'all_at_goal': '1',
         'time_to_goal_s': '7.5', 'n_obstacles': '0', 'n_drones': '4',
         'min_pair_distance_m': '0.14'},
        {'controller': 'boids', 'model': 'default', 'contact_free': '0', 'all_at_goal': '0',
         'time_to_goal_s': '', 'n_obstacles': '3', 'n_drones': '12',
         'min_pair_distance_m': '0.05'},
    ]
    stats = experiment.summarize_generalization(rows, [('boids', 'default')])
    assert stats[0]['contact_free']['share'] == 0.5
    assert stats[0]['by_obstacles']['3']['contact_free']['share'] == 0.0
    assert stats[0]['by_obstacles']['1']['contact_free']['share'] is None
    assert stats[0]['time_to_goal_s']['median'] == 7.5
    closest = stats[0]['closest_approach']   # both under 0.15 m; the contact one is the min
    assert closest['min_m'] == 0.05 and closest['under_near_miss']['successes'] == 2
    assert math.isfinite(stats[0]['time_to_goal_s']['mean'])
    experiment.rows._print_table(stats)
    line = capsys.readouterr().out.splitlines()[1]
    assert line.split()[:4] == ['boids', '2', '50.0', '%']
    assert '0.050 m' in line and line.endswith('100.0 %')   # the closest, and both < 0.15 m
    experiment.plots.plot_generalization(tmp_path / 'g.png', stats, 'title', rows)
    assert (tmp_path / 'g.png').stat().st_size > 10_000


def test_closest_approach_reports_the_tail_and_the_near_misses():
    # 100 episodes: closest approaches 0.10, 0.11, ..., 1.09 m (one had a contact, 0.10 m).
    rows = [{'min_pair_distance_m': f'{0.10 + 0.01 * k:.2f}'} for k in range(100)]
    rows.append({'min_pair_distance_m': ''})   # one drone: no pair, not counted
    closest = experiment.closest_approach(rows)
    assert closest['n'] == 100 and closest['min_m'] == 0.10
    assert math.isclose(closest['p1_m'], 0.1099, abs_tol=1e-9)   # linear interpolation
    assert math.isclose(closest['p5_m'], 0.1495, abs_tol=1e-9)
    assert closest['under_near_miss']['successes'] == 5          # 0.10 .. 0.14
    assert experiment.closest_approach([])['min_m'] is None


def test_an_older_trials_file_gets_the_new_columns_and_keeps_its_rows(tmp_path):
    path = tmp_path / 'trials.csv'
    path.write_text('controller,seed\nboids,3\n')
    runner = experiment.runner
    rows = runner._read_done(path)
    runner._upgrade_columns(path, rows, ('controller', 'seed', 'min_pair_distance_m'))
    assert path.read_text().splitlines() == ['controller,seed,min_pair_distance_m', 'boids,3,']
    path.write_text('controller,colour\nboids,red\n')
    with pytest.raises(ValueError, match='colour'):
        runner._upgrade_columns(path, runner._read_done(path), ('controller',))
