"""Step responses and invariants of the vectorised DSL-style velocity PID (no ROS)."""

import dataclasses

import numpy as np
import pybullet as p
import pytest

from swarm_sim.core.cf2x import CF2X
from swarm_sim.core.physics import SwarmPhysics
from swarm_sim.core.pid import DronePid, DSL_GAINS, mixer_matrix, PidGains, VelocityPid


CF = CF2X()
ALT = 0.5


def step_response(direction, speed=0.5, seconds=3.0, gains=None):
    """Fly one drone from hover into a velocity step; sample every physics step."""
    d = np.asarray(direction, dtype=float)
    d /= np.linalg.norm(d)
    with SwarmPhysics([[0.0, 0.0, ALT]]) as sim:
        pid = VelocityPid(1) if gains is None else VelocityPid(1, gains=gains)
        target = speed * d[None, :]
        along, alt_err, lateral = [], [], []
        for k in range(int(seconds * 240)):
            if k % 6 == 0:
                sim.set_rpm(pid.compute(sim.state(), target, ALT))
            sim.step()
            s = sim.state()
            along.append(s.velocity[0, :2] @ d)
            lateral.append(abs(s.velocity[0, 0] * d[1] - s.velocity[0, 1] * d[0]))
            alt_err.append(abs(s.position[0, 2] - ALT))
    along = np.array(along)
    t90 = (np.argmax(along >= 0.9 * speed) + 1) / 240
    overshoot = (along.max() - speed) / speed
    return t90, overshoot, max(alt_err), max(lateral), along


@pytest.mark.parametrize('direction', [(1, 0), (0, 1), (1, 1)], ids=['x', 'y', 'diagonal'])
def test_velocity_step_from_hover(direction):
    t90, overshoot, alt_err, lateral, along = step_response(direction)
    assert t90 <= 0.4
    assert overshoot <= 0.20
    assert alt_err < 0.005
    assert lateral < 0.01  # no cross-coupling into the other axis
    assert np.abs(along[-240:] - 0.5).max() < 0.005  # settled, no limit cycle


def test_dsl_gains_reproduce_the_gym_reference_figures():
    """DSL's verbatim gains on our CF2X give the figures measured with gym-pybullet-drones.

    Reference (DSLPIDControl, 240 Hz physics, 40 Hz control): t90 0.33 s, 19.5 % overshoot,
    1.3 mm altitude error.  The settled ripple is DSL's 40 Hz attitude limit cycle.
    """
    t90, overshoot, alt_err, _, along = step_response((1, 0), gains=DSL_GAINS)
    assert t90 == pytest.approx(0.33, abs=0.02)
    assert overshoot == pytest.approx(0.195, abs=0.02)
    assert alt_err == pytest.approx(0.0013, abs=0.0005)
    assert np.abs(along[-240:] - 0.5).max() > 0.01


def test_hover_in_place_holds_position_for_10_s():
    """Zero velocity set-point from hover, with a small attitude kick at the start."""
    home = np.array([0.3, -0.2, ALT])
    with SwarmPhysics([home]) as sim:
        sim.reset(orientations=[p.getQuaternionFromEuler([0.02, -0.02, 0.3])])
        pid = VelocityPid(1)
        worst = 0.0
        for _ in range(400):
            sim.step(pid.compute(sim.state(), np.zeros((1, 2)), ALT), n_steps=6)
            worst = max(worst, np.linalg.norm(sim.state().position[0] - home))
        assert worst < 0.02
        assert np.abs(sim.state().velocity[0]).max() < 1e-3


def test_recovers_from_a_tilted_start_and_holds_yaw():
    with SwarmPhysics([[0.0, 0.0, 1.0]]) as sim:
        sim.reset(orientations=[p.getQuaternionFromEuler([0.4, -0.3, 0.7])])
        pid = VelocityPid(1)
        for _ in range(80):
            sim.step(pid.compute(sim.state(), np.zeros((1, 2)), 1.0), n_steps=6)
        s = sim.state()
        assert np.abs(s.rpy[0, :2]).max() < 1e-3
        assert s.rpy[0, 2] == pytest.approx(0.7, abs=1e-3)  # yaw held at its reset value
        assert s.position[0, 2] == pytest.approx(1.0, abs=0.01)


def test_target_yaw_is_tracked():
    with SwarmPhysics([[0.0, 0.0, 1.0]]) as sim:
        pid = VelocityPid(1)
        for _ in range(160):
            sim.step(pid.compute(sim.state(), np.zeros((1, 2)), 1.0, target_yaw=0.5), 6)
        assert sim.state().rpy[0, 2] == pytest.approx(0.5, abs=0.01)


def test_hover_state_gives_hover_rpm():
    pid = VelocityPid(2)
    state = type('S', (), {})()
    state.position = np.array([[0.0, 0.0, ALT], [1.0, 1.0, ALT]])
    state.quaternion = np.tile([0.0, 0.0, 0.0, 1.0], (2, 1))
    state.velocity = np.zeros((2, 3))
    rpm = pid.compute(state, np.zeros((2, 2)), ALT)
    np.testing.assert_allclose(rpm, CF.hover_rpm, rtol=1e-9)
    assert pid.hover_rpm == pytest.approx(14468, abs=1)


def random_states(n, rng, spread=1.0):
    q = rng.normal(size=(n, 4)) * 0.1 * spread + [0.0, 0.0, 0.0, 1.0]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    state = type('S', (), {})()
    state.position = rng.normal(size=(n, 3)) * spread + [0.0, 0.0, 1.0]
    state.quaternion = q
    state.velocity = rng.normal(size=(n, 3)) * 0.5 * spread
    return state


def take(state, i):
    one = type('S', (), {})()
    for name in ('position', 'quaternion', 'velocity'):
        setattr(one, name, getattr(state, name)[i:i + 1])
    return one


def test_vectorised_equals_one_pid_per_drone():
    rng = np.random.default_rng(1)
    n = 7
    swarm = VelocityPid(n)
    singles = [VelocityPid(1) for _ in range(n)]
    targets = rng.normal(size=(n, 2))
    altitude = rng.uniform(0.3, 1.5, size=n)
    yaw = rng.uniform(-3, 3, size=n)
    for _ in range(5):
        state = random_states(n, rng)
        together = swarm.compute(state, targets, altitude, yaw)
        apart = np.vstack([pid.compute(take(state, i), targets[i:i + 1], altitude[i], yaw[i])
                           for i, pid in enumerate(singles)])
        np.testing.assert_allclose(together, apart, rtol=1e-12)



def test_one_drone_pid_in_floats_flies_as_the_vectorised_one():
    """DronePid (PID nodes, in-process runner) == VelocityPid to rounding, through a flight
    of random velocity steps, a tilted start included; and reset forgets the same things."""
    rng = np.random.default_rng(2)
    starts = [[0.0, 0.0, ALT], [20.0, 0.0, ALT], [0.0, 20.0, ALT]]   # never meet
    with SwarmPhysics(starts) as sim:
        swarm, singles = VelocityPid(3), [DronePid() for _ in starts]
        for k in range(480):
            if k == 240:
                swarm.reset()
                for pid in singles:
                    pid.reset()
            state = sim.state()
            if k % 40 == 0:   # a new step every second
                targets = rng.uniform(-1.0, 1.0, size=(3, 2))
            together = swarm.compute(state, targets, ALT)
            apart = np.array([pid.compute(state.position[i], state.quaternion[i],
                                          state.velocity[i], targets[i], ALT)
                              for i, pid in enumerate(singles)])
            np.testing.assert_allclose(apart, together, rtol=1e-12)
            sim.step(apart, 6)
        speeds = np.linalg.norm(sim.state().velocity[:, :2] - targets, axis=1)
    assert np.all(speeds < 0.1)   # it did fly: the drones track their last targets


def test_reset_mask_clears_only_the_selected_drones():
    rng = np.random.default_rng(2)
    pid, fresh = VelocityPid(3), VelocityPid(3)
    states = [random_states(3, rng, spread=0.05) for _ in range(4)]
    target = np.full((3, 2), 0.1)
    for s in states[:3]:
        pid.compute(s, target, 1.0)
    pid.reset(mask=np.array([False, True, False]))
    out = pid.compute(states[3], target, 1.0)
    reference = fresh.compute(states[3], target, 1.0)
    np.testing.assert_allclose(out[1], reference[1], rtol=1e-12)
    assert np.abs(out[[0, 2]] - reference[[0, 2]]).min() > 1.0  # the others kept their memory


def test_output_stays_in_the_motor_range():
    rng = np.random.default_rng(3)
    pid = VelocityPid(50)
    gains = pid.gains
    for _ in range(5):
        rpm = pid.compute(random_states(50, rng), rng.normal(size=(50, 3)) * 50.0,
                          rng.uniform(-10, 10, size=50))
        assert rpm.shape == (50, 4)
        assert np.all(rpm >= gains.rpm_min - 1e-9) and np.all(rpm <= gains.rpm_max + 1e-9)
        assert gains.rpm_max <= CF.max_rpm


def test_mixer_is_dsl_cf2x_matrix():
    dsl = [[-0.5, -0.5, -1], [-0.5, 0.5, 1], [0.5, 0.5, -1], [0.5, -0.5, 1]]
    np.testing.assert_array_equal(mixer_matrix(CF), dsl)


def test_gains_are_frozen_and_validated():
    gains = PidGains()
    assert gains.p_force == (0.4, 0.4, 1.25) and gains.d_force == (0.2, 0.2, 0.5)
    assert DSL_GAINS.p_torque == (70000.0, 70000.0, 60000.0)
    assert DSL_GAINS.d_torque == (20000.0, 20000.0, 12000.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        gains.p_force = (1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match='p_force'):
        PidGains(p_force=(1.0, 2.0))
    with pytest.raises(ValueError, match='d_torque'):
        PidGains(d_torque=(1.0, -2.0, 3.0))


def test_bad_shapes_raise():
    pid = VelocityPid(2)
    state = random_states(2, np.random.default_rng(4))
    with pytest.raises(ValueError, match='target_velocity'):
        pid.compute(state, np.zeros((3, 2)), 1.0)
    with pytest.raises(ValueError, match='target_altitude'):
        pid.compute(state, np.zeros((2, 2)), np.ones(3))
