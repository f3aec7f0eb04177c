"""The shapes a viewer draws (swarm_sim.core.scene): where they are, trails, margins."""

import numpy as np

from swarm_sim.core.arrays import WorldArrays
from swarm_sim.core.safety import SafetyParams, shield
from swarm_sim.core.scene import Perceived, SceneBuilder, shield_margins
from swarm_sim.core.view import DroneView


def _world():
    return WorldArrays(goal=np.array([3.0, 3.0, 1.0]), goal_tolerance=0.75, altitude=1.0,
                       obstacle_centres=np.array([[1.5, 1.5, 1.0], [0.0, 2.0, 0.5]]),
                       obstacle_radii=np.array([0.5, 0.3]),
                       obstacle_heights=np.array([0.0, 1.0]),
                       obstacle_shapes=np.array([0, 1], np.uint8),
                       arena_min=np.zeros(3), arena_max=np.full(3, 5.0))


def _by_ns(shapes):
    out = {}
    for shape in shapes:
        out.setdefault(shape.namespace, {})[shape.id] = shape
    return out


def test_drones_goal_and_obstacles_are_where_the_world_has_them():
    scene = SceneBuilder(_world())
    position = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]])
    velocity = np.array([[0.5, 0.0, 0.0], [0.0, -0.2, 0.1]])
    shapes = _by_ns(scene.build(0.0, [0, 1], position, velocity, in_contact=[1]))
    for i in (0, 1):
        assert shapes['drones'][i].position == tuple(position[i])
        np.testing.assert_allclose(np.diff(shapes['velocity'][i].points, axis=0)[0], velocity[i])
        assert shapes['labels'][i].text == str(i)
    assert shapes['drones'][1].color[:3] == (0.9, 0.0, 0.0)   # in contact: red
    assert shapes['drones'][0].color[:3] != (0.9, 0.0, 0.0)
    ring = shapes['goal_tolerance'][0].points
    np.testing.assert_allclose(np.linalg.norm(ring[:, :2] - [3.0, 3.0], axis=1), 0.75)
    sphere, cylinder = shapes['obstacles'][0], shapes['obstacles'][1]
    assert (sphere.kind, sphere.scale) == ('sphere', (1.0, 1.0, 1.0))
    assert (cylinder.kind, cylinder.scale) == ('cylinder', (0.6, 0.6, 1.0))
    assert 'perceived' not in shapes


def test_trails_keep_the_last_seconds_and_fade_towards_the_past():
    scene = SceneBuilder(_world(), trail_s=1.0)
    for k in range(11):   # 2 s at 5 Hz
        t = 0.2 * k
        shapes = _by_ns(scene.build(t, [0], [[t, 0.0, 1.0]], [[1.0, 0.0, 0.0]]))
    trail = shapes['trails'][0]
    np.testing.assert_allclose(trail.points[:, 0], [1.0, 1.2, 1.4, 1.6, 1.8, 2.0])
    alpha = trail.colors[:, 3]
    assert np.all(np.diff(alpha) > 0) and alpha[-1] == 1.0 and alpha[0] < 0.2
    scene.build(0.0, [0], [[5.0, 5.0, 1.0]], [[0.0, 0.0, 0.0]])   # time went back: new episode
    assert len(scene.trail(0)) == 1


def test_perceived_view_leaves_out_the_drone_itself_and_draws_its_margins():
    scene = SceneBuilder(_world())
    view = Perceived(drone_id=0, ids=np.array([0, 1, 2]),
                     position=np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]]),
                     margin=np.array([0.0, 0.3, 0.4]),
                     obstacle_centres=np.array([[1.5, 1.5, 1.0]]),
                     obstacle_margin=np.array([0.8]))
    shapes = _by_ns(scene.build(0.0, [0, 1, 2], view.position, np.zeros((3, 3)),
                                perceived=view))
    np.testing.assert_array_equal(shapes['perceived'][0].points, view.position[1:])
    rings = shapes['perceived_margin'][0].points.reshape(2, -1, 3)
    for ring, centre, radius in zip(rings, view.position[1:], (0.3, 0.4), strict=True):
        np.testing.assert_allclose(np.linalg.norm(ring[:, :2] - centre[:2], axis=1), radius)
    ring = shapes['perceived_obstacles'][0].points
    np.testing.assert_allclose(np.linalg.norm(ring[:, :2] - [1.5, 1.5], axis=1), 0.8)


def test_drawn_margin_is_the_one_the_shield_keeps():
    # A drone flying straight at a neighbour whose estimate is 0.1 m uncertain: the shield
    # lets it close in up to the drawn margin and not beyond.
    std = (np.array([0.1]), np.zeros(0))
    goal = np.array([10.0, 0.0, 1.0])
    for params in (SafetyParams(), SafetyParams(handover_radius=0.0, epsilon=0.0)):
        margin, _ = shield_margins(params, [0.0, 0.0], goal, std, np.zeros(0), np.array([0.3]))
        if params.epsilon == 0.0:
            assert margin[0] == params.distance + params.sigmas * 0.1
        for gap, closing in ((margin[0] + 0.2, True), (margin[0], False),
                             (margin[0] - 0.05, False)):
            view = DroneView(np.zeros(4), np.array([1]), np.array([[gap, 0.0, 1.0]]),
                             np.zeros((0, 3)), np.zeros(0), goal=goal, position_std=std[0],
                             velocity_std=np.array([0.3]))
            v = shield([1.0, 0.0], 0, view, params)
            assert (v[0] > 1e-9) == closing, (params, gap, v)
