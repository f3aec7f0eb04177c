"""Commands and missions without ROS: flight plans, the commander's checks, missions, fly()."""

import math

import numpy as np
import pytest

from swarm_sim.core.command import (
    Commander,
    CommandError,
    FlightPlans,
    FLYING,
    GROUND,
    GROUND_Z,
    LANDED,
    LANDING,
    next_tick,
    TAKEOFF,
)
from swarm_sim.core.episode import fly
from swarm_sim.core.mission import LANDED_Z, load_mission, MissionError, parse_mission
from swarm_sim.core.resources import mission_path
from swarm_sim.core.scenario import Scenario
from swarm_sim.core.spec import EpisodeSpec


START = ((-1.0, 1.0), (-1.0, 0.0), (-1.0, -1.0))


def ground_scenario(**changes):
    return Scenario(n_drones=3, start_positions=START, start_on_ground=True, goal=(-1.0, 0.0),
                    **changes)


class ToGoal:
    """A unit-test policy: fly at up to 0.8 m/s straight at the goal, stop 0.6 m short of it
    (no flocking: drones that come from apart stay apart)."""

    uses_uncertainty = False

    def command(self, own, others, others_mask, goal, obstacles, obstacle_radii):
        step = goal - own[:, :2]
        distance = np.linalg.norm(step, axis=1, keepdims=True)
        return step / np.maximum(distance, 1e-9) * np.clip(distance - 0.6, 0.0, 0.8)


def test_a_takeoff_ramps_from_the_ground_and_a_landing_stops_the_rotors_on_it():
    c = Commander(ground_scenario())
    assert (c.plans.phase(0.0) == GROUND).all() and not c.plans.motors_on(0.0).any()
    c.takeoff(None, 0.8, 2.0, t0=1.0)
    plans = c.plans
    assert (plans.phase(0.5) == GROUND).all()           # before its ramp: still on the ground
    assert (plans.phase(1.5) == TAKEOFF).all() and plans.motors_on(1.5).all()
    assert not plans.steers(1.5).any()                  # climbing straight up
    np.testing.assert_allclose(plans.altitude(2.0), GROUND_Z + 0.5 * (0.8 - GROUND_Z))
    assert (plans.phase(3.0) == FLYING).all() and plans.steers(3.0).all()
    c.land([1], 1.0, t0=5.0)
    assert c.plans.phase(5.5).tolist() == [FLYING, LANDING, FLYING]
    assert c.plans.phase(6.0).tolist() == [FLYING, LANDED, FLYING]
    assert c.plans.motors_on(6.0).tolist() == [True, False, True]
    assert c.version == 2 and c.world.plans is c.plans and c.world.version == 2


def test_one_drones_plan_answers_as_its_row_of_the_plans_to_the_bit():
    """DronePlan (a PID node's, in Python numbers) against FlightPlans at many sim times."""
    rng = np.random.default_rng(5)
    n = 60
    t0 = rng.uniform(0.0, 5.0, n)
    plans = FlightPlans(rng.choice([GROUND, TAKEOFF, LANDING], n).astype(np.uint8), t0,
                        t0 + rng.choice([0.0, 0.5, 2.0], n), rng.uniform(0.0, 1.0, n),
                        rng.uniform(0.0, 1.0, n))
    for t_s in np.r_[rng.uniform(-1.0, 9.0, 200), t0, plans.t1]:
        t_s = float(t_s)
        for i in range(n):
            one = plans.drone(i)
            assert one.phase(t_s) == plans.phase(t_s)[i]
            assert one.steers(t_s) == plans.steers(t_s)[i]
            assert one.motors_on(t_s) == plans.motors_on(t_s)[i]
            assert one.altitude(t_s) == plans.altitude(t_s)[i]


def test_next_tick_is_the_first_controller_tick_strictly_after():
    assert next_tick(0.0, 5) == 0.2
    assert next_tick(0.2, 5) == 0.4
    assert math.isclose(next_tick(0.375, 5), 0.4)


@pytest.mark.parametrize('goal, reason', [
    ((math.nan, 1.0), 'finite'),
    ((9.0, 0.0), 'outside the arena'),
    (('a', 1.0), 'numbers'),
])
def test_a_bad_goal_is_rejected_with_the_reason_and_changes_nothing(goal, reason):
    c = Commander(ground_scenario())
    before = c.world
    with pytest.raises(CommandError, match=reason):
        c.go_to(goal)
    assert c.world is before and c.version == 0


def test_an_obstacle_on_a_drone_is_rejected_and_one_beside_it_goes_into_the_world():
    c = Commander(ground_scenario())
    position = np.array([[-1.0, 1.0, 0.5], [-1.0, 0.0, 0.5], [-1.0, -1.0, 0.5]])
    with pytest.raises(CommandError, match='would stand on drone 1'):
        c.add_obstacle('cylinder', [-1.1, 0.0], 0.2, 2.0, position)
    assert len(c.world.obstacle_radii) == 0
    index = c.add_obstacle('cylinder', [1.0, 0.0], 0.3, 2.0, position)
    assert index == 0 and c.world.obstacle_centres.tolist() == [[1.0, 0.0, 1.0]]
    assert c.world.obstacle_heights.tolist() == [2.0] and c.world.obstacle_shapes.tolist() == [1]
    with pytest.raises(CommandError, match='no obstacle 3'):
        c.remove_obstacle(3)
    c.remove_obstacle(0)
    assert len(c.world.obstacle_radii) == 0 and c.version == 2


def test_land_on_the_ground_and_takeoff_in_the_air_are_rejected():
    c = Commander(ground_scenario())
    with pytest.raises(CommandError, match='land needs every drone asked to be in the air'):
        c.land(None, 2.0, 0.0)
    c.takeoff(None, 0.5, 1.0, 0.0)
    with pytest.raises(CommandError, match='not on the ground'):
        c.takeoff([0], 0.5, 1.0, 2.0)
    with pytest.raises(CommandError, match='height must lie between'):
        Commander(ground_scenario()).takeoff(None, 9.0, 1.0, 0.0)
    with pytest.raises(CommandError, match='drones \\[7\\]'):
        c.land([7], 1.0, 2.0)


@pytest.mark.parametrize('text, message', [
    ('mission: [{fly: {goal: [1, 1]}}]',
     "mission\\[0\\]: unknown leg 'fly' \\(allowed: takeoff, land, go_to, hold, add_obstacle, "
     'remove_obstacle\\)'),
    ('mission: [{go_to: {goal: [1, 1], speed: 2}}]',
     "mission\\[0\\].go_to: unknown key 'speed' \\(allowed: goal, tolerance, timeout\\)"),
    ('mission: [{hold: {}}]', "mission\\[0\\].hold: missing 'duration'"),
    ('mission: [{go_to: {goal: [1]}}]', 'mission\\[0\\].go_to.goal: must be 2 finite numbers'),
    ('legs: []', 'needs one top-level key, mission'),
    ('mission: [{takeoff: {height: -1}}]', 'takeoff.height: must be a number > 0'),
])
def test_a_mission_file_that_cannot_fly_is_one_line_naming_the_problem(tmp_path, text, message):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(MissionError, match=message) as error:
        load_mission(path)
    assert '\n' not in str(error.value)


def test_the_shipped_mission_parses_with_its_defaults_filled_in():
    legs = load_mission(mission_path('six_legs'))
    assert [leg.kind for leg in legs] == ['takeoff', 'go_to', 'add_obstacle', 'go_to', 'hold',
                                          'land']
    assert legs[3].args == {'goal': [-1.0, 3.0], 'tolerance': 0.0, 'timeout': 20.0}
    assert parse_mission({'mission': [leg.to_dict() for leg in legs]}) == legs


def test_a_mission_flies_its_legs_in_order_and_lands_every_drone_below_where_it_was():
    legs = parse_mission({'mission': [
        {'takeoff': {'height': 0.6, 'duration': 1.5}},
        {'go_to': {'goal': [1.0, 0.0], 'timeout': 15.0}},
        {'add_obstacle': {'centre': [1.0, 0.0], 'radius': 0.8}},   # on the arrived swarm
        {'add_obstacle': {'centre': [3.0, 3.0], 'radius': 0.3}},
        {'hold': {'duration': 1.0}},
        {'land': {'duration': 2.0}},
    ]})
    result = fly(ground_scenario(), ToGoal(), EpisodeSpec(), mission=legs)
    outcomes = [(leg['kind'], leg['outcome']) for leg in result.legs]
    assert outcomes == [('takeoff', 'arrived'), ('go_to', 'arrived'), ('add_obstacle', 'rejected'),
                        ('add_obstacle', 'done'), ('hold', 'done'), ('land', 'landed')]
    assert 'would stand on drone' in result.legs[2]['reason']
    # On the ground at the start and the end, no ground contact counted, and in the air between.
    assert result.metrics['collisions'] == 0
    np.testing.assert_allclose(result.position[0, :, 2], GROUND_Z, atol=1e-3)
    assert (result.position[:, :, 2].max(axis=0) > 0.55).all()
    assert (result.position[-1, :, 2] <= LANDED_Z).all() and result.legs[-1]['drift_m'] < 0.1
    # The episode ends with the mission: the last leg's end is the last state.
    assert math.isclose(result.t[-1], result.legs[-1]['end_s'])


def test_a_goal_of_a_mission_that_cannot_be_reached_in_time_times_out():
    legs = parse_mission({'mission': [{'takeoff': {'height': 0.5}},
                                      {'go_to': {'goal': [5.0, 5.0], 'timeout': 2.0}}]})
    result = fly(ground_scenario(), ToGoal(), EpisodeSpec(), mission=legs)
    assert result.legs[1]['outcome'] == 'timed_out'
    assert math.isclose(result.legs[1]['duration_s'], 2.0)
