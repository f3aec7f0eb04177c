"""Scenario loading and validation: good files load, bad input gives one clear ValueError."""

from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
import yaml

from swarm_sim.core.scenario import (
    default_start_positions,
    load_scenario,
    MAX_DRONES,
    Obstacle,
    PhysicsOptions,
    Scenario,
)


SCENARIOS = Path(__file__).resolve().parents[2] / 'config' / 'scenarios'
DEPLOYMENT = SCENARIOS / 'deployment.yaml'


def test_deployment_scenario_is_the_thesis_setup():
    s = load_scenario(DEPLOYMENT)
    assert s.name == 'deployment' and s.n_drones == 5
    assert s.start_positions == ((-1, 1.5), (-1, 1), (-1, 0.5), (-1, 0), (-1, -0.5))
    assert s.altitude == 0.5 and s.goal == (3.0, 3.0) and s.goal_tolerance == 0.75
    assert s.obstacles == (Obstacle('sphere', (1.5, 1.5, 0.5), 0.5),)
    assert (s.physics_hz, s.pid_hz, s.ctrl_hz) == (240, 40, 5)
    assert s.physics_steps_per_pid == 6 and s.pid_steps_per_ctrl == 8
    assert s.clock == 'lockstep' and s.seed == 0 and s.duration_s == 12.0
    assert s.n_ctrl_steps == 60 and s.n_physics_steps == 12 * 240
    assert s.physics == PhysicsOptions()
    np.testing.assert_allclose(s.start_positions_3d[:, 2], 0.5)


def test_every_shipped_scenario_loads():
    files = sorted(SCENARIOS.glob('*.yaml'))
    assert len(files) >= 2
    for path in files:
        s = load_scenario(path)
        assert s.name == path.stem


def test_obstacle_centre_defaults():
    s = load_scenario(SCENARIOS / 'two_obstacles.yaml')
    sphere, cylinder = s.obstacles
    assert sphere.centre[2] == s.altitude  # a sphere without z sits at flight altitude
    assert cylinder.centre[2] == cylinder.height / 2  # a cylinder stands on the ground


def test_default_layout_follows_design():
    assert default_start_positions(8) == (
        (-1, 1.5), (-1, 1), (-1, 0.5), (-1, 0), (-1, -0.5), (-1, 2), (-1, -2.5), (-1, 3))
    layout = default_start_positions(13)
    assert layout[8:12] == ((-1, 2.5), (-1, -1), (-1, -1.5), (-1, -2))
    assert layout[12] == (-1.5, 1.5)  # the next column, same y order


@settings(max_examples=25, deadline=None)
@given(st.integers(min_value=1, max_value=MAX_DRONES))
def test_default_layout_is_valid_for_any_count(n):
    xy = np.array(default_start_positions(n))
    assert xy.shape == (n, 2)
    if n > 1:
        d = np.linalg.norm(xy[:, None] - xy[None], axis=-1) + np.eye(n) * 1e9
        assert d.min() >= 0.5 - 1e-9
    assert Scenario(n_drones=n).n_drones == n


def test_drone_count_override_uses_the_default_layout():
    s = load_scenario(DEPLOYMENT, n_drones=9)
    assert s.n_drones == 9 and s.start_positions == default_start_positions(9)
    same = load_scenario(DEPLOYMENT, n_drones=5)
    assert same.start_positions == load_scenario(DEPLOYMENT).start_positions


def test_an_auto_goal_tolerance_is_what_the_drone_count_can_fill():
    """``goal_tolerance: auto`` (the shipped scenarios): 0.75 m up to 5 drones, beyond the
    radius N drones fill at five drones' density, rescaled with the count; a number stays."""
    assert load_scenario(DEPLOYMENT).goal_tolerance == 0.75
    twenty = load_scenario(DEPLOYMENT, n_drones=20)
    assert twenty.goal_tolerance_auto and twenty.goal_tolerance == pytest.approx(1.5)
    assert load_scenario(DEPLOYMENT, n_drones=3).goal_tolerance == 0.75
    assert twenty.replace(n_drones=45, start_positions=()).goal_tolerance == pytest.approx(2.25)
    assert twenty.to_dict()['goal_tolerance'] == 'auto'
    assert Scenario.from_dict(twenty.to_dict()) == twenty
    assert load_scenario(DEPLOYMENT, n_drones=20, goal_tolerance=0.75).goal_tolerance == 0.75
    with pytest.raises(ValueError, match="goal_tolerance: must be a radius .m. or auto, got "
                                         "'autoo'"):
        load_scenario(DEPLOYMENT, goal_tolerance='autoo')


def test_dotted_overrides():
    s = load_scenario(DEPLOYMENT, {'physics.drag': True, 'seed': 7}, clock='realtime')
    assert s.physics.drag and not s.physics.downwash and s.seed == 7 and s.clock == 'realtime'


def test_round_trip_through_yaml():
    s = load_scenario(SCENARIOS / 'two_obstacles.yaml')
    again = Scenario.from_dict(yaml.safe_load(yaml.safe_dump(s.to_dict())))
    assert again == s


def write(tmp_path, text):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    return path


BAD = {
    'unknown top key': ('n_drone: 5', 'n_drone'),
    'unknown physics key': ('physics: {dragg: true}', 'physics.dragg'),
    'unknown obstacle key': ('obstacles: [{shape: sphere, centre: [1, 1], radius: 0.5, '
                             'center: [1, 1]}]', 'obstacles[0].center'),
    'unknown arena key': ('arena: {w: [0, 1]}', 'arena.w'),
    'overlapping starts': ('start_positions: [[0, 0], [0.1, 0]]', 'start_positions'),
    'physics rate': ('physics_hz: 250', 'pid_hz'),
    'controller rate': ('ctrl_hz: 3', 'ctrl_hz'),
    'zero drones': ('n_drones: 0', 'n_drones'),
    'too many drones': (f'n_drones: {MAX_DRONES + 1}', 'n_drones'),
    'empty start list': ('start_positions: []', 'n_drones'),
    'negative radius': ('obstacles: [{shape: sphere, centre: [1, 1], radius: -0.5}]',
                        'obstacles[0].radius'),
    'cylinder without height': ('obstacles: [{shape: cylinder, centre: [1, 1], radius: 0.5}]',
                                'obstacles[0].height'),
    'unknown shape': ('obstacles: [{shape: cube, centre: [1, 1], radius: 0.5}]',
                      'obstacles[0].shape'),
    'start inside obstacle': ('obstacles: [{shape: sphere, centre: [-1, 0], radius: 0.3}]',
                              'start_positions[3]'),
    'count mismatch': ('n_drones: 3\nstart_positions: [[0, 0], [1, 0]]', 'start_positions'),
    'bad clock': ('clock: fast', 'clock'),
    'string number': ('altitude: high', 'altitude'),
    'bool rate': ('pid_hz: true', 'pid_hz'),
    'goal outside arena': ('goal: [30, 0]', 'goal'),
    'not a mapping': ('- 1\n- 2', 'top level'),
    'bad yaml': ('name: [unclosed', 'YAML'),
}


@pytest.mark.parametrize('text, key', BAD.values(), ids=BAD.keys())
def test_bad_input_gives_one_line_naming_the_key(tmp_path, text, key):
    path = write(tmp_path, text)
    with pytest.raises(ValueError) as info:
        load_scenario(path)
    message = str(info.value)
    assert '\n' not in message
    assert message.startswith(f'{path}: ')
    assert key in message


def test_unknown_key_suggests_the_right_one(tmp_path):
    with pytest.raises(ValueError, match="did you mean 'centre'"):
        load_scenario(write(tmp_path, 'obstacles: [{shape: sphere, center: [1, 1], radius: 1}]'))


def test_unknown_override_key_is_rejected():
    with pytest.raises(ValueError, match='physics.dragg'):
        load_scenario(DEPLOYMENT, {'physics.dragg': True})


def test_direct_construction_is_validated():
    with pytest.raises(ValueError, match='pid_hz'):
        Scenario(physics_hz=100, pid_hz=40)
    with pytest.raises(ValueError, match='n_drones'):
        Scenario(n_drones=0)
    with pytest.raises(ValueError, match='n_drones'):
        default_start_positions(MAX_DRONES + 1)
    assert Scenario().replace(seed=3).seed == 3


def test_missing_file_is_a_value_error(tmp_path):
    with pytest.raises(ValueError, match='cannot read'):
        load_scenario(tmp_path / 'nope.yaml')
