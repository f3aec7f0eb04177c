"""Physics facts of the PyBullet swarm core (no ROS)."""

import math

import numpy as np
import pybullet as p
import pytest

from swarm_sim.core.cf2x import CF2X, quaternion_to_matrix, quaternion_to_rpy
from swarm_sim.core.physics import (
    ContactEvent,
    DRONE_DRONE,
    DRONE_GROUND,
    DRONE_OBSTACLE,
    GROUND,
    SwarmPhysics,
)
from swarm_sim.core.pid import VelocityPid
from swarm_sim.core.scenario import Obstacle, PhysicsOptions, Scenario


CF = CF2X()
HZ = 240


def one_drone(z=1.0, **kw):
    return SwarmPhysics([[0.0, 0.0, z]], **kw)


def test_derived_constants_match_design():
    assert CF.hover_rpm == pytest.approx(14468, abs=1)
    assert CF.max_rpm == pytest.approx(21703, abs=1)
    assert CF.max_thrust / CF.weight == pytest.approx(2.25)
    assert CF.arm == pytest.approx(math.hypot(0.028, 0.028), abs=2e-4)


def test_hover_rpm_holds_altitude_for_5_s():
    with one_drone(1.0) as sim:
        sim.step(np.full((1, 4), CF.hover_rpm), n_steps=5 * HZ)
        s = sim.state()
        assert s.time == pytest.approx(5.0)
        assert abs(s.position[0, 2] - 1.0) < 0.01
        assert np.abs(s.position[0, :2]).max() < 1e-6


def test_free_fall_with_rotors_off_matches_g():
    n = 72  # 0.3 s
    with one_drone(1.0) as sim:
        sim.step(np.zeros((1, 4)), n_steps=n)
        s = sim.state()
        g_measured = -s.velocity[0, 2] / s.time
        assert g_measured == pytest.approx(CF.g, rel=1e-6)
        drop = 1.0 - s.position[0, 2]
        # Semi-implicit Euler: the drop after n steps is g dt^2 n (n + 1) / 2.
        assert drop == pytest.approx(CF.g * n * (n + 1) / 2 / HZ ** 2, rel=1e-6)
        assert drop == pytest.approx(0.5 * CF.g * s.time ** 2, rel=0.02)


def test_max_rpm_gives_thrust_to_weight_2_25():
    with one_drone(1.0) as sim:
        sim.step(np.full((1, 4), CF.max_rpm), n_steps=48)
        s = sim.state()
        accel = s.velocity[0, 2] / s.time
        assert (accel + CF.g) / CF.g == pytest.approx(2.25, rel=1e-6)


def test_rpm_above_max_is_clipped_and_nan_rejected():
    with one_drone() as sim:
        sim.set_rpm(np.full((1, 4), 1e6))
        assert np.all(sim.rpm == pytest.approx(CF.max_rpm))
        with pytest.raises(ValueError, match='NaN'):
            sim.step(np.full((1, 4), np.nan))
        with pytest.raises(ValueError, match='shape'):
            sim.step(np.zeros((2, 4)))


ORIENTATIONS = [(0.0, 0.0, 0.0), (0.3, -0.7, 1.1), (math.pi / 2, 0.0, 0.0), (0.0, 2.5, -2.0)]


@pytest.mark.parametrize('rpy', ORIENTATIONS)
def test_body_frame_wrench_for_rotated_drones(rpy):
    """Net force and torque act in the body frame whatever the attitude (PyBullet LINK_FRAME).

    A rotor-speed pattern gives a known body wrench; one step later the world-frame linear and
    angular velocities must be R (T e_z / m - R^T g) dt and R J^-1 tau dt.
    """
    q = p.getQuaternionFromEuler(rpy)
    rot = quaternion_to_matrix(np.array(q))
    rpm = np.array([[14000.0, 15000.0, 16500.0, 13000.0]])
    w2 = rpm[0] ** 2
    thrust, *tau = CF.wrench_matrix @ w2
    dt = 1.0 / HZ
    with one_drone(2.0) as sim:
        sim.reset(orientations=[q])
        sim.step(rpm)
        s = sim.state()
    expected_v = (rot @ np.array([0.0, 0.0, thrust]) / CF.mass - [0.0, 0.0, CF.g]) * dt
    expected_w = rot @ (np.asarray(tau) / np.asarray(CF.inertia)) * dt
    np.testing.assert_allclose(s.velocity[0], expected_v, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(s.angular_velocity[0], expected_w, rtol=1e-3, atol=1e-9)


def test_rotor_layout_signs():
    """Faster front rotors pitch nose up, left rotors roll right side down, 1 and 3 yaw left."""
    base = np.full(4, CF.hover_rpm)
    cases = {
        'pitch': (base + [500, 0, 0, 500], 1, -1.0),  # rotors 0, 3 at +x -> tau_y < 0
        'roll': (base + [0, 0, 500, 500], 0, 1.0),  # rotors 2, 3 at +y -> tau_x > 0
        'yaw': (base + [0, 500, 0, 500], 2, 1.0),  # spin +1 rotors -> tau_z > 0
    }
    for name, (rpm, axis, sign) in cases.items():
        with one_drone(1.0) as sim:
            sim.step(rpm[None], n_steps=3)
            w = sim.state().angular_velocity[0]
        assert np.sign(w[axis]) == sign, name
        assert abs(w[axis]) > 10 * np.abs(np.delete(w, axis)).max(), name


def test_state_shapes_time_and_rpy_convention():
    start = [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]]
    with SwarmPhysics(start, physics_hz=120) as sim:
        qs = [p.getQuaternionFromEuler(e) for e in ((0.1, 0.2, 0.3), (-0.4, 0.1, 3.0),
                                                    (0.0, -1.2, -2.0))]
        s = sim.reset(orientations=qs)
        for name, shape in (('position', (3, 3)), ('quaternion', (3, 4)), ('rpy', (3, 3)),
                            ('velocity', (3, 3)), ('angular_velocity', (3, 3))):
            assert getattr(s, name).shape == shape
            assert not getattr(s, name).flags.writeable
        expected = np.array([p.getEulerFromQuaternion(q) for q in s.quaternion])
        np.testing.assert_allclose(s.rpy, expected, atol=1e-9)
        np.testing.assert_allclose(quaternion_to_rpy(s.quaternion), expected, atol=1e-9)
        sim.step(n_steps=30)
        s = sim.state()
        assert s.step_count == 30 and sim.step_count == 30
        assert s.time == pytest.approx(0.25) and sim.time == pytest.approx(0.25)
        assert sim.state() is s  # cached until the next step


def test_unchanged_rpm_is_kept_and_partial_update():
    with SwarmPhysics([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]]) as sim:
        sim.set_rpm(np.full((1, 4), 0.0), drones=[1])
        sim.step(n_steps=24)
        s = sim.state()
        assert abs(s.position[0, 2] - 1.0) < 1e-9  # drone 0 still at the hover rpm
        assert s.velocity[1, 2] == pytest.approx(-CF.g * 0.1)


def test_instances_are_independent():
    with one_drone(1.0) as a, one_drone(1.0) as b:
        assert a.client_id != b.client_id
        a.step(np.zeros((1, 4)), n_steps=24)
        b.step(n_steps=24)
        assert a.state().position[0, 2] < 0.99
        assert b.state().position[0, 2] == pytest.approx(1.0)


def test_close_is_idempotent_and_context_manager_closes():
    sim = one_drone()
    with sim:
        pass
    assert sim.client_id is None
    sim.close()


def test_landing_gives_one_ground_event_while_resting():
    with one_drone(0.3) as sim:
        events = sim.step(np.zeros((1, 4)), n_steps=HZ)  # falls ~0.1 s, then rests
        events += sim.step(n_steps=HZ)
        assert [(e.kind, e.a, e.b) for e in events] == [(DRONE_GROUND, 0, GROUND)]
        assert isinstance(events[0], ContactEvent) and 0 < events[0].step < HZ
        assert sim.active_contacts() == tuple(events)  # still touching: no second event
        assert sim.state().position[0, 2] == pytest.approx(CF.collision_length / 2, abs=2e-3)


def test_contacts_present_at_reset_are_not_events():
    with one_drone(CF.collision_length / 2) as sim:
        assert len(sim.active_contacts()) == 1
        assert sim.step(np.zeros((1, 4)), n_steps=60) == []


def fly(sim, pid, velocity, steps, altitude=0.5):
    events = []
    for _ in range(steps):
        rpm = pid.compute(sim.state(), velocity, altitude)
        events += sim.step(rpm, n_steps=6)
    return events


def test_two_drones_flown_into_each_other():
    """One event per contact: the pair touches for many steps but is reported once."""
    with SwarmPhysics([[-0.4, 0.0, 0.5], [0.4, 0.0, 0.5], [0.0, 2.0, 0.5]]) as sim:
        pid = VelocityPid(3)
        towards = np.array([[0.5, 0.0], [-0.5, 0.0], [0.0, 0.0]])
        events, steps_touching = [], 0
        for k in range(80):  # 2 s: they meet after ~0.8 s, lock together and fall
            velocity = towards if k < 40 else np.zeros((3, 2))
            rpm = pid.compute(sim.state(), velocity, 0.5)
            for _ in range(6):
                events += sim.step(rpm)
                steps_touching += any(c.kind == DRONE_DRONE for c in sim.active_contacts())
        pairs = [(e.a, e.b) for e in events if e.kind == DRONE_DRONE]
        assert pairs == [(0, 1)]
        assert steps_touching > 20
        first = events[0]
        assert first.kind == DRONE_DRONE and 0.5 * HZ < first.step < 1.0 * HZ
        assert {(e.kind, e.b) for e in events[1:]} <= {(DRONE_GROUND, GROUND)}
        assert all(e.a in (0, 1) for e in events)  # drone 2 is untouched


def test_drone_flown_into_an_obstacle_names_it():
    obstacles = [Obstacle('cylinder', (0.0, 3.0, 0.5), 0.2, 1.0),
                 Obstacle('sphere', (0.6, 0.0, 0.5), 0.25)]
    with SwarmPhysics([[0.0, 0.0, 0.5]], obstacles) as sim:
        pid = VelocityPid(1)
        events = fly(sim, pid, np.array([[0.5, 0.0]]), 48)
        events += fly(sim, pid, np.zeros((1, 2)), 40)
        assert [(e.kind, e.a, e.b) for e in events] == [(DRONE_OBSTACLE, 0, 1)]


def test_from_scenario_builds_the_world():
    scenario = Scenario(n_drones=3, obstacles=(Obstacle('sphere', (1.5, 1.5, 0.5), 0.5),),
                        physics_hz=480, pid_hz=40)
    with SwarmPhysics.from_scenario(scenario) as sim:
        assert sim.n_drones == 3 and sim.physics_hz == 480 and sim.dt == pytest.approx(1 / 480)
        np.testing.assert_allclose(sim.state().position, scenario.start_positions_3d)
        assert len(sim.obstacles) == 1


def test_ground_effect_lifts_near_the_ground_only():
    def climb(z, on):
        with one_drone(z, options=PhysicsOptions(ground_effect=on)) as sim:
            sim.step(n_steps=24)
            return sim.state().velocity[0, 2]
    assert climb(0.05, True) > 0.05
    assert climb(0.05, False) == pytest.approx(0.0, abs=1e-9)
    assert abs(climb(2.0, True)) < 1e-3


def test_drag_slows_a_moving_drone():
    def speed(on):
        with one_drone(1.0, options=PhysicsOptions(drag=on)) as sim:
            sim.reset(velocities=[[2.0, 0.0, 0.0]])
            sim.step(n_steps=HZ)
            return sim.state().velocity[0, 0]
    assert speed(False) == pytest.approx(2.0)
    assert 1.0 < speed(True) < 1.99


def test_downwash_pushes_the_lower_drone_down():
    start = [[0.0, 0.0, 1.0], [0.0, 0.0, 1.5], [3.0, 0.0, 1.0]]
    with SwarmPhysics(start, options=PhysicsOptions(downwash=True)) as sim:
        sim.step(n_steps=24)
        v = sim.state().velocity[:, 2]
    assert v[0] < -0.01
    assert abs(v[1]) < 1e-9 and abs(v[2]) < 1e-9

