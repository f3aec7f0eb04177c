"""Every swarm_msgs interface survives serialization and a publish/subscribe round trip."""

import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from swarm_testing import spin_until

from swarm_msgs.msg import MotorCommand, SwarmEvent, SwarmMetrics, SwarmState, World
from swarm_msgs.srv import ResetEpisode
from swarm_sim.core.arrays import WorldArrays
from swarm_sim.ros.codec import fill_swarm_state, fill_world, read_swarm_state, read_world


def _swarm_state():
    rng = np.random.default_rng(0)
    return fill_swarm_state(
        SwarmState(), step=42, time_s=1.05, ids=[0, 1, 2], position=rng.normal(size=(3, 3)),
        velocity=rng.normal(size=(3, 3)), flags=[1, 3, 5], orientation=rng.normal(size=(3, 4)))


def _world():
    world = WorldArrays(
        goal=np.array([3.0, 3.0, 0.5]), goal_tolerance=0.75, altitude=0.5,
        obstacle_centres=np.array([[1.5, 1.5, 0.5], [0.0, 2.0, 0.0]]),
        obstacle_radii=np.array([0.5, 0.3]), obstacle_heights=np.array([0.0, 1.0]),
        obstacle_shapes=np.array([World.SHAPE_SPHERE, World.SHAPE_CYLINDER]),
        arena_min=np.array([-3.0, -3.0, 0.0]), arena_max=np.array([5.0, 5.0, 2.0]))
    return fill_world(World(), 0.0, world)


def _motor_command():
    msg = MotorCommand(step=7, drone_id=3)
    msg.rpm = np.array([14468.0, 14470.5, 14466.0, 14469.25])
    return msg


def _event():
    return SwarmEvent(step=9, kind=SwarmEvent.COLLISION_DRONE_OBSTACLE, drone_id=2, other_id=0,
                      detail='drone 2 touched obstacle 0')


def _metrics():
    return SwarmMetrics(step=11, ids=[0, 1], reward=[0.5, -10.0], cumulative_reward=[3.0, -7.0],
                        episode_reward=-2.0, goal_distance=[0.2, 4.1], drones_at_goal=1,
                        collisions=1, min_pair_distance=0.11, min_obstacle_clearance=-0.01)


SAMPLES = {
    'SwarmState': (SwarmState, _swarm_state),
    'World': (World, _world),
    'MotorCommand': (MotorCommand, _motor_command),
    'SwarmEvent': (SwarmEvent, _event),
    'SwarmMetrics': (SwarmMetrics, _metrics),
    'ResetEpisode.Request': (ResetEpisode.Request,
                             lambda: ResetEpisode.Request(seed=5, scenario='x.yaml', n_drones=3)),
    'ResetEpisode.Response': (ResetEpisode.Response,
                              lambda: ResetEpisode.Response(success=True, message='ok', step=0)),
}


@pytest.mark.parametrize('name', sorted(SAMPLES))
def test_serialization_round_trip(name):
    msg_type, make = SAMPLES[name]
    msg = make()
    assert deserialize_message(serialize_message(msg), msg_type) == msg


def test_decoders_read_back_what_was_filled():
    state = read_swarm_state(deserialize_message(serialize_message(_swarm_state()), SwarmState))
    assert state.step == 42 and math.isclose(state.time, 1.05)
    assert state.ids.tolist() == [0, 1, 2] and state.flags.tolist() == [1, 3, 5]
    rng = np.random.default_rng(0)
    np.testing.assert_array_equal(state.position, rng.normal(size=(3, 3)))
    world = read_world(_world())
    np.testing.assert_array_equal(world.obstacle_radii, [0.5, 0.3])
    assert world.obstacle_shapes.tolist() == [World.SHAPE_SPHERE, World.SHAPE_CYLINDER]


def test_every_message_type_crosses_dds(ros_context, executor):
    import rclpy

    from swarm_sim.ros.qos import COMMAND

    node = rclpy.create_node('roundtrip', context=ros_context)
    executor.add_node(node)
    received = {}
    publishers = {}
    for name, (msg_type, make) in SAMPLES.items():
        if '.' in name:
            continue
        topic = f'/roundtrip/{name.lower()}'
        node.create_subscription(msg_type, topic,
                                 lambda msg, key=name: received.setdefault(key, msg), COMMAND)
        publishers[name] = (node.create_publisher(msg_type, topic, COMMAND), make())

    def publish_and_check():
        for pub, msg in publishers.values():
            pub.publish(msg)
        return len(received) == len(publishers)

    assert spin_until(executor, publish_and_check, timeout_s=10.0), sorted(received)
    for name, (_, msg) in publishers.items():
        assert received[name] == msg, name
    node.destroy_node()
