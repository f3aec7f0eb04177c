import dataclasses

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from boids_expert.boids import acceleration, BoidsParams, BoidsPolicy, rollout, step
from boids_expert.generate import load_config, preset_path


DEFAULT = load_config().boids
NO_OBSTACLE = (np.zeros((0, 2)), np.zeros(0))


def only(**weights):
    """Return default parameters with every behaviour switched off except the given ones."""
    off = dict(separation_weight=0.0, alignment_weight=0.0, cohesion_weight=0.0,
               goal_weight=0.0, obstacle_weight=0.0)
    off.update(weights)
    return dataclasses.replace(DEFAULT, **off)


def accel(pos, vel, params, goal=(0.0, 0.0), obstacles=NO_OBSTACLE, mask=None):
    pos, vel = np.asarray(pos, float), np.asarray(vel, float)
    mask = np.ones(pos.shape[:-1], bool) if mask is None else mask
    return acceleration(pos, vel, mask, np.asarray(goal, float), *obstacles, params)


def random_swarms(seed, batch=(16,), n=6, m=2, dim=2, padded=True):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-1.5, 1.5, batch + (n, dim))
    vel = rng.uniform(-1.0, 1.0, batch + (n, dim))
    mask = rng.random(batch + (n,)) > 0.25 if padded else np.ones(batch + (n,), bool)
    goal = rng.uniform(-3, 3, batch + (dim,))
    obstacles = rng.uniform(-1.5, 1.5, batch + (m, dim))
    radii = rng.uniform(0.2, 0.6, batch + (m,))
    return pos, vel, mask, goal, obstacles, radii


# --------------------------------------------------------------------------- parameters

def test_params_from_dict_round_trip():
    assert BoidsParams.from_dict(DEFAULT.to_dict()) == DEFAULT


@pytest.mark.parametrize('edit, message', [
    (lambda d: d.pop('size'), "missing boids parameter(s) 'size'"),
    (lambda d: d.update(sise=1.0), "unknown boids parameter(s) 'sise'"),
    (lambda d: d.update(max_speed=-1.0), "'max_speed' must be >= 0"),
    (lambda d: d.update(dt=0.0), "'dt' must be > 0"),
    (lambda d: d.update(size='big'), "'size' must be a number"),
    (lambda d: d.update(alignment_weight=float('nan')), 'must be finite'),
    (lambda d: d.update(separation_taper=2.0), 'must lie in [0, 1]'),
])
def test_params_validation(edit, message):
    data = DEFAULT.to_dict()
    edit(data)
    with pytest.raises(ValueError) as info:
        BoidsParams.from_dict(data)
    assert message in str(info.value)


def test_presets_load_and_thesis_matches_table_3_2():
    thesis = BoidsParams.from_yaml(preset_path('thesis'))
    assert (thesis.size, thesis.max_speed, thesis.max_acceleration, thesis.dt) == (1, 10, 5, 0.2)
    assert load_config(preset_path('thesis')).sampling.obstacle_radius == (1.5, 1.5)
    default = BoidsParams.from_yaml(preset_path('default'))
    assert default.dt == 0.2
    assert default.size > 4 * 0.06  # comfort distance well above the CF2X radius


# --------------------------------------------------------------------------- behaviours

def test_separation_pushes_apart_and_only_inside_comfort_distance():
    params = only(separation_weight=1.0)
    a = accel([[0.0, 0.0], [0.2, 0.0]], np.zeros((2, 2)), params)
    assert a[0, 0] < 0 < a[1, 0]
    np.testing.assert_allclose(a[0], -a[1])
    assert np.allclose(a[:, 1], 0.0)
    thesis_law = dataclasses.replace(params, separation_taper=0.0, max_acceleration=100.0)
    a = accel([[0.0, 0.0], [0.2, 0.0]], np.zeros((2, 2)), thesis_law)
    np.testing.assert_allclose(a[0], [-1.0 / 0.2, 0.0])  # (p - p_j) / d^2
    far = accel([[0.0, 0.0], [params.size * 1.01, 0.0]], np.zeros((2, 2)), params)
    assert np.all(far == 0.0)


def test_separation_keeps_a_pair_apart_over_time():
    params = only(separation_weight=1.0)
    pos, _ = rollout([[0.0, 0.0], [0.1, 0.0]], np.zeros((2, 2)), np.ones(2, bool), [0.0, 0.0],
                     *NO_OBSTACLE, params, steps=20)
    gap = np.linalg.norm(pos[:, 0] - pos[:, 1], axis=-1)
    assert np.all(np.diff(gap) >= 0) and gap[-1] > 0.8 * params.size


def test_cohesion_pulls_towards_neighbour_centroid():
    params = only(cohesion_weight=1.0)
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    a = accel(pos, np.zeros((3, 2)), params)
    np.testing.assert_allclose(a[0], [0.5, 0.5])  # centroid of the two others - own position
    out_of_range = accel([[0.0, 0.0], [params.neighbor_radius + 0.1, 0.0]], np.zeros((2, 2)),
                         params)
    assert np.all(out_of_range == 0.0)


def test_alignment_matches_velocities():
    params = only(alignment_weight=1.0)
    vel = np.array([[1.0, 0.0], [0.0, 1.0], [-0.2, 0.4]])
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    a = accel(pos, vel, params)
    np.testing.assert_allclose(a[0], vel[1:].mean(0) - vel[0])
    _, v = rollout(pos, vel, np.ones(3, bool), [0.0, 0.0], *NO_OBSTACLE, params, steps=30)
    spread = np.linalg.norm(v - v.mean(axis=1, keepdims=True), axis=-1).max(-1)
    assert spread[-1] < 0.05 * spread[0]


def test_goal_attracts_at_full_speed_and_slows_down_near_it():
    params = only(goal_weight=DEFAULT.goal_weight)
    a = accel([[-5.0, 0.0]], [[0.0, 0.0]], params)
    np.testing.assert_allclose(a[0] / np.linalg.norm(a[0]), [1.0, 0.0])
    pos, vel = rollout([[-5.0, 0.0]], [[0.0, 0.0]], np.ones(1, bool), [0.0, 0.0], *NO_OBSTACLE,
                       params, steps=60)
    dist = np.linalg.norm(pos[:, 0], axis=-1)
    speed = np.linalg.norm(vel[:, 0], axis=-1)
    assert speed.max() == pytest.approx(params.max_speed, rel=1e-3)
    crossed = np.argmax(pos[:, 0, 0] > 0.0)
    assert np.all(np.diff(dist[:crossed]) < 0) and pos[:, 0, 0].max() < 0.05  # small overshoot
    near = dist < 0.5 * params.goal_slowdown_radius
    assert speed[near].max() < 0.75 * params.max_speed  # slows down near the goal
    assert dist[-1] < 0.01 and speed[-1] < 0.01  # and stops on it


def test_obstacle_ahead_deflects_the_boid():
    params = only(goal_weight=DEFAULT.goal_weight, obstacle_weight=DEFAULT.obstacle_weight,
                  separation_weight=DEFAULT.separation_weight)
    centre, radius = np.array([[0.0, 0.0]]), np.array([0.5])
    start, goal = [[-4.0, 0.0]], [4.0, 0.0]  # obstacle dead ahead on the straight line
    pos, _ = rollout(start, [[1.0, 0.0]], np.ones(1, bool), goal, centre, radius, params, 60)
    clearance = np.linalg.norm(pos[:, 0], axis=-1) - radius[0]
    assert clearance.min() > 0.0897 + 0.5 * params.size
    assert np.abs(pos[:, 0, 1]).max() > radius[0]  # went around, not through
    assert np.linalg.norm(pos[-1, 0] - goal) < 0.1
    blind = dataclasses.replace(params, obstacle_weight=0.0, separation_weight=0.0)
    pos, _ = rollout(start, [[1.0, 0.0]], np.ones(1, bool), goal, centre, radius, blind, 60)
    assert (np.linalg.norm(pos[:, 0], axis=-1) < radius[0]).any()


def test_obstacle_behind_or_beside_the_path_is_ignored():
    params = only(obstacle_weight=1.0)
    margin = 0.5 + params.size
    behind = accel([[0.0, 0.0]], [[1.0, 0.0]], params,
                   obstacles=(np.array([[-1.5, 0.0]]), np.array([0.5])))
    beside = accel([[0.0, 0.0]], [[1.0, 0.0]], params,
                   obstacles=(np.array([[1.5, margin + 0.01]]), np.array([0.5])))
    ahead = accel([[0.0, 0.0]], [[1.0, 0.0]], params,
                  obstacles=(np.array([[1.5, 0.3]]), np.array([0.5])))
    assert np.all(behind == 0) and np.all(beside == 0)
    assert ahead[0, 1] < 0 and ahead[0, 0] == pytest.approx(0.0)  # turns away, sideways


def test_masked_obstacle_has_no_effect():
    pos, vel, mask, goal, obstacles, radii = random_swarms(3)
    obstacle_mask = np.zeros(radii.shape, bool)
    obstacle_mask[..., 0] = True
    with_mask = acceleration(pos, vel, mask, goal, obstacles, radii, DEFAULT, obstacle_mask)
    first_only = acceleration(pos, vel, mask, goal, obstacles[..., :1, :], radii[..., :1],
                              DEFAULT)
    np.testing.assert_array_equal(with_mask, first_only)


# --------------------------------------------------------------------------- limits, shapes

@settings(max_examples=40, deadline=None, database=None)
@given(seed=st.integers(0, 2**32 - 1), scale=st.floats(0.01, 20.0))
def test_acceleration_and_speed_are_clipped(seed, scale):
    pos, vel, mask, goal, obstacles, radii = random_swarms(seed, batch=(4,))
    pos, vel = pos * scale, vel * scale * 5
    a = acceleration(pos, vel, mask, goal, obstacles, radii, DEFAULT)
    assert np.all(np.isfinite(a))
    assert np.linalg.norm(a, axis=-1).max() <= DEFAULT.max_acceleration * (1 + 1e-12)
    _, v = step(pos, vel, mask, goal, obstacles, radii, DEFAULT)
    assert np.linalg.norm(v, axis=-1).max() <= DEFAULT.max_speed * (1 + 1e-12)


def test_coincident_agents_and_obstacle_centre_stay_finite():
    pos = np.zeros((3, 2))
    a = acceleration(pos, np.zeros((3, 2)), np.ones(3, bool), np.zeros(2), np.zeros((1, 2)),
                     np.ones(1), DEFAULT)
    assert np.all(np.isfinite(a))


def test_permutation_equivariance_over_boids():
    pos, vel, mask, goal, obstacles, radii = random_swarms(7, batch=(32,), n=7)
    perm = np.random.default_rng(1).permutation(7)
    a = acceleration(pos, vel, mask, goal, obstacles, radii, DEFAULT)
    a_perm = acceleration(pos[:, perm], vel[:, perm], mask[:, perm], goal, obstacles, radii,
                          DEFAULT)
    np.testing.assert_allclose(a_perm, a[:, perm], rtol=1e-12, atol=1e-12)


def test_padded_agents_are_ignored_and_stay_zero():
    pos, vel, mask, goal, obstacles, radii = random_swarms(11, padded=False)
    extra = np.random.default_rng(2).uniform(-1, 1, pos[:, :3].shape)
    pos_pad = np.concatenate([pos, extra], 1)
    vel_pad = np.concatenate([vel, extra], 1)
    mask_pad = np.concatenate([mask, np.zeros(mask[:, :3].shape, bool)], 1)
    p, v = step(pos, vel, mask, goal, obstacles, radii, DEFAULT)
    p_pad, v_pad = step(pos_pad, vel_pad, mask_pad, goal, obstacles, radii, DEFAULT)
    np.testing.assert_array_equal(p_pad[:, :6], p)
    np.testing.assert_array_equal(v_pad[:, :6], v)
    assert np.all(p_pad[:, 6:] == 0) and np.all(v_pad[:, 6:] == 0)


def test_arbitrary_batch_dims_match_single_swarms():
    pos, vel, mask, goal, obstacles, radii = random_swarms(5, batch=(2, 3))
    a = acceleration(pos, vel, mask, goal, obstacles, radii, DEFAULT)
    assert a.shape == pos.shape
    for i in range(2):
        for j in range(3):
            single = acceleration(pos[i, j], vel[i, j], mask[i, j], goal[i, j], obstacles[i, j],
                                  radii[i, j], DEFAULT)
            np.testing.assert_allclose(a[i, j], single, rtol=1e-13, atol=1e-13)


def test_3d_flat_swarm_matches_2d():
    pos, vel, mask, goal, obstacles, radii = random_swarms(9)
    p2, v2 = step(pos, vel, mask, goal, obstacles, radii, DEFAULT)

    def lift(x, z=0.5):
        return np.concatenate([x, np.full(x.shape[:-1] + (1,), z)], -1)

    p3, v3 = step(lift(pos), lift(vel, 0.0), mask, lift(goal), lift(obstacles), radii, DEFAULT)
    np.testing.assert_allclose(p3[..., :2], p2, atol=1e-12)
    np.testing.assert_allclose(v3[..., :2], v2, atol=1e-12)
    assert np.all(v3[..., 2] == 0)


def test_3d_swarm_reaches_goal():
    pos = np.array([[-2.0, y, 0.5 + 0.1 * y] for y in (-0.5, 0.0, 0.5, 1.0)])
    p, _ = rollout(pos, np.zeros_like(pos), np.ones(4, bool), [2.0, 1.0, 1.0],
                   np.array([[0.0, 0.5, 0.75]]), np.array([0.4]), DEFAULT, 60)
    assert np.linalg.norm(p[-1] - [2.0, 1.0, 1.0], axis=-1).mean() < 0.5


# --------------------------------------------------------------------------- policy

@pytest.mark.parametrize('dim', [2, 3])
def test_policy_equals_swarm_step_bit_for_bit(dim):
    pos, vel, mask, goal, obstacles, radii = random_swarms(13, batch=(64,), n=6, dim=dim)
    _, v_next = step(pos, vel, mask, goal, obstacles, radii, DEFAULT)
    states = np.concatenate([pos, vel], -1)
    policy = BoidsPolicy(DEFAULT)
    for i in range(pos.shape[1]):
        cmd = policy.command(states[:, i], np.delete(states, i, axis=1),
                             np.delete(mask, i, axis=1), goal, obstacles, radii)
        assert cmd.shape == (64, dim)
        np.testing.assert_array_equal(cmd[mask[:, i]], v_next[mask[:, i], i])


def test_policy_is_invariant_to_the_order_of_others():
    pos, vel, mask, goal, obstacles, radii = random_swarms(17, batch=(8,), n=6)
    states = np.concatenate([pos, vel], -1)
    policy = BoidsPolicy(DEFAULT)
    perm = np.array([4, 2, 0, 3, 1])
    others, others_mask = states[:, 1:], mask[:, 1:]
    cmd = policy.command(states[:, 0], others, others_mask, goal, obstacles, radii)
    cmd_perm = policy.command(states[:, 0], others[:, perm], others_mask[:, perm], goal,
                              obstacles, radii)
    np.testing.assert_allclose(cmd_perm, cmd, rtol=1e-12, atol=1e-12)


# --------------------------------------------------------------------------- deployment

@pytest.mark.parametrize('n', [5, 8])
def test_deployment_scenario_reaches_goal_and_hovers(n):
    """Thesis deployment: start x=-1, goal (3, 3), obstacle (1.5, 1.5) r 0.5, 12 s at 5 Hz."""
    ys = [1.5, 1.0, 0.5, 0.0, -0.5, 2.0, -2.5, 3.0][:n]
    pos = np.array([[-1.0, y] for y in ys])
    goal, centre, radius = np.array([3.0, 3.0]), np.array([[1.5, 1.5]]), np.array([0.5])
    p, v = rollout(pos, np.zeros_like(pos), np.ones(n, bool), goal, centre, radius, DEFAULT, 61)
    pair = np.linalg.norm(p[:, :, None] - p[:, None], axis=-1) + 9 * np.eye(n)
    assert pair.min() > 0.1294 * 1.5
    assert (np.linalg.norm(p - centre[0], axis=-1) - radius[0]).min() > 0.0897 * 2
    to_goal = np.linalg.norm(p - goal, axis=-1).mean(-1)
    assert to_goal[35] < 0.5  # there within the 7 s of a demonstration
    assert to_goal[35:].max() - to_goal[35:].min() < 0.1  # and stays: no drifting apart
    assert np.linalg.norm(v[-1], axis=-1).max() < 0.05  # hovering at the end of 12 s
