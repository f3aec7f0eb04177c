"""Property-based tests (hypothesis) of every message-to-array decoder and input gate.

For any content a decoder either returns arrays that are finite and shaped as the ids say, or
raises MessageError: never another exception, never a half-valid result. Well-formed messages
round-trip exactly.
"""

import math

from geometry_msgs.msg import TwistStamped
from hypothesis import example, given
from hypothesis import strategies as st
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from swarm_msgs.msg import MotorCommand, SwarmState, World
from swarm_sim.core.arrays import check_ids, MessageError, WorldArrays
from swarm_sim.core.guards import IdGuard, StampGate
from swarm_sim.ros.codec import (
    fill_swarm_state,
    fill_world,
    MotorCommandWriter,
    OdometryWriter,
    read_motor_command_cdr,
    read_odometry,
    read_odometry_cdr,
    read_swarm_state,
    read_swarm_state_cdr,
    read_velocity_setpoint,
    read_world,
    to_float64_array,
    to_int32_array,
)


any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
lengths = st.integers(min_value=0, max_value=12)
frame_ids = st.text(st.characters(min_codepoint=32, max_codepoint=126), max_size=20)


def float_list(size):
    return st.lists(any_float, min_size=size, max_size=size)


@st.composite
def swarm_state_messages(draw):
    """Any SwarmState: ids, positions, velocities and flags of independent lengths."""
    ids = draw(st.lists(st.integers(-5, 20), max_size=8))
    msg = SwarmState()
    msg.step = draw(st.integers(0, 2**31 - 1))
    msg.ids = to_int32_array(ids)
    msg.positions = to_float64_array(draw(float_list(draw(lengths) * 3 // 2)))
    msg.velocities = to_float64_array(draw(float_list(draw(lengths) * 3 // 2)))
    msg.flags = bytes(draw(st.lists(st.integers(0, 255), max_size=8)))
    return msg


@given(swarm_state_messages())
def test_swarm_state_decoder_returns_consistent_arrays_or_raises(msg):
    try:
        state = read_swarm_state(msg)
    except MessageError:
        return
    n = state.ids.size
    assert len(set(state.ids.tolist())) == n
    assert state.position.shape == (n, 3) and state.velocity.shape == (n, 3)
    assert state.flags.shape == (n,)
    assert np.all(np.isfinite(state.position)) and np.all(np.isfinite(state.velocity))


@given(st.integers(0, 10).flatmap(lambda n: st.tuples(
    st.just(n), st.lists(finite, min_size=6 * n, max_size=6 * n),
    st.integers(0, 10**6))))
def test_swarm_state_round_trips_exactly(args):
    n, values, step = args
    position = np.array(values[:3 * n]).reshape(n, 3)
    velocity = np.array(values[3 * n:]).reshape(n, 3)
    ids = np.arange(n)
    msg = fill_swarm_state(SwarmState(), step, step / 40, ids, position, velocity,
                           np.ones(n, np.uint8))
    state = read_swarm_state(msg)
    assert state.step == step and state.ids.tolist() == ids.tolist()
    np.testing.assert_array_equal(state.position, position)
    np.testing.assert_array_equal(state.velocity, velocity)
    check_ids(state, n)



@given(swarm_state_messages(), frame_ids, float_list(8), st.integers(-2**31, 2**31 - 1),
       st.integers(0, 2**32 - 1))
def test_serialized_swarm_state_decodes_as_the_message_does(msg, frame_id, orientations, sec,
                                                            nanosec):
    msg.header.frame_id, msg.header.stamp.sec, msg.header.stamp.nanosec = frame_id, sec, nanosec
    msg.orientations = to_float64_array(orientations[:len(frame_id) % 9])
    outcomes = []
    for decode, given_msg in ((read_swarm_state, msg),
                              (read_swarm_state_cdr, serialize_message(msg))):
        try:
            state = decode(given_msg)
        except MessageError as error:
            outcomes.append(str(error))
            continue
        outcomes.append((state.step, state.time, state.ids.tolist(), state.position.tolist(),
                         state.velocity.tolist(), state.flags.tolist()))
    assert outcomes[0] == outcomes[1]


@given(st.binary(max_size=300))
def test_serialized_swarm_state_decoder_raises_message_error_on_garbage(data):
    good = serialize_message(fill_swarm_state(SwarmState(), 3, 0.5, [0, 1], np.ones((2, 3)),
                                              np.ones((2, 3)), [1, 1], np.ones((2, 4))))
    for garbage in (data, good[:len(data) % len(good)], b'\x00\x01\x00\x00' + data):
        try:
            state = read_swarm_state_cdr(garbage)
        except MessageError:
            continue
        assert state.position.shape == (state.ids.size, 3)


@st.composite
def world_messages(draw):
    msg = World()
    msg.goal.x, msg.goal.y, msg.goal.z = draw(float_list(3))
    msg.goal_tolerance, msg.altitude = draw(float_list(2))
    msg.obstacle_centres = to_float64_array(draw(float_list(draw(lengths))))
    msg.obstacle_radii = to_float64_array(draw(float_list(draw(st.integers(0, 4)))))
    msg.obstacle_heights = to_float64_array(draw(float_list(draw(st.integers(0, 4)))))
    msg.obstacle_shapes = bytes(draw(st.lists(st.integers(0, 3), max_size=4)))
    return msg


@given(world_messages())
def test_world_decoder_returns_consistent_arrays_or_raises(msg):
    try:
        world = read_world(msg)
    except MessageError:
        return
    m = world.obstacle_radii.size
    assert world.obstacle_centres.shape == (m, 3)
    assert world.obstacle_heights.shape == (m,) and world.obstacle_shapes.shape == (m,)
    assert np.all(np.isfinite(world.goal)) and math.isfinite(world.altitude)
    assert np.all(np.isfinite(world.obstacle_centres)) and np.all(np.isfinite(
        world.obstacle_radii))


@given(st.integers(0, 5).flatmap(lambda m: st.lists(finite, min_size=5 * m + 5,
                                                     max_size=5 * m + 5)))
def test_world_round_trips_exactly(values):
    m = (len(values) - 5) // 5
    world = WorldArrays(
        goal=np.array(values[:3]), goal_tolerance=abs(values[3]), altitude=abs(values[4]),
        obstacle_centres=np.array(values[5:5 + 3 * m]).reshape(m, 3),
        obstacle_radii=np.abs(values[5 + 3 * m:5 + 4 * m]),
        obstacle_heights=np.abs(values[5 + 4 * m:]), obstacle_shapes=np.zeros(m, np.uint8),
        arena_min=np.zeros(3), arena_max=np.ones(3))
    back = read_world(fill_world(World(), 0.0, world))
    for name in ('goal', 'obstacle_centres', 'obstacle_radii', 'obstacle_heights'):
        np.testing.assert_array_equal(getattr(back, name), getattr(world, name))


@given(float_list(10), st.integers(0, 2**31 - 1), st.integers(0, 999_999_999))
def test_odometry_decoder_returns_finite_near_unit_quaternions_or_raises(values, sec, nanosec):
    msg = Odometry()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    p, q, v = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist.linear
    p.x, p.y, p.z, q.x, q.y, q.z, q.w, v.x, v.y, v.z = values
    try:
        odom = read_odometry(msg)
    except MessageError:
        return
    assert odom.stamp_ns == sec * 1_000_000_000 + nanosec
    assert np.all(np.isfinite(odom.position)) and np.all(np.isfinite(odom.velocity))
    assert 0.5 < np.linalg.norm(odom.quaternion) < 1.5



@given(frame_ids, frame_ids, st.lists(finite, min_size=13, max_size=13),
       st.integers(0, 2**31 - 1), st.integers(0, 999_999_999))
def test_odometry_writer_bytes_are_the_message_any_ros_reader_decodes(frame_id, child, values,
                                                                     sec, nanosec):
    data = OdometryWriter(frame_id, child).pack(sec * 1_000_000_000 + nanosec, values[:3],
                                                values[3:7], values[7:10], values[10:])
    msg = deserialize_message(data, Odometry)
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    v, w = msg.twist.twist.linear, msg.twist.twist.angular
    assert (msg.header.frame_id, msg.child_frame_id) == (frame_id, child)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (sec, nanosec)
    assert [p.x, p.y, p.z, q.x, q.y, q.z, q.w, v.x, v.y, v.z, w.x, w.y, w.z] == values
    assert not any(msg.pose.covariance) and not any(msg.twist.covariance)
    assert len(serialize_message(msg)) == len(data)


@given(frame_ids, frame_ids, float_list(10), st.integers(0, 2**31 - 1))
def test_serialized_odometry_decodes_as_the_message_does(frame_id, child, values, sec):
    msg = Odometry()
    msg.header.frame_id, msg.child_frame_id, msg.header.stamp.sec = frame_id, child, sec
    p, q, v = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist.linear
    p.x, p.y, p.z, q.x, q.y, q.z, q.w, v.x, v.y, v.z = values
    outcomes = []
    for decode, given_msg in ((read_odometry, msg), (read_odometry_cdr, serialize_message(msg)),
                              (read_odometry, serialize_message(msg))):
        try:
            odom = decode(given_msg)
        except MessageError as error:
            outcomes.append(str(error))
            continue
        outcomes.append((odom.stamp_ns, *odom.position, *odom.quaternion, *odom.velocity))
    assert outcomes[0] == outcomes[1] == outcomes[2]


@given(st.binary(max_size=800))
def test_serialized_odometry_decoder_raises_message_error_on_garbage(data):
    good = serialize_message(Odometry())
    for garbage in (data, good[:len(data) % len(good)], b'\x00\x00' + good[2:]):
        try:
            odom = read_odometry_cdr(garbage)
        except MessageError:
            continue
        assert np.all(np.isfinite(odom.position)) and 0.5 < np.linalg.norm(odom.quaternion)



@given(frame_ids, st.integers(0, 2**63), st.integers(-2**31, 2**31 - 1), float_list(4),
       st.integers(0, 2**31 - 1), st.integers(0, 999_999_999))
def test_motor_command_bytes_round_trip_through_rclpy(frame_id, step, drone_id, rpm, sec,
                                                      nanosec):
    stamp_ns = sec * 1_000_000_000 + nanosec
    data = MotorCommandWriter(frame_id).pack(stamp_ns, step, drone_id, rpm)
    msg = deserialize_message(data, MotorCommand)
    assert (msg.header.frame_id, msg.header.stamp.sec, msg.header.stamp.nanosec) == \
        (frame_id, sec, nanosec)
    assert (msg.step, msg.drone_id) == (step, drone_id)
    np.testing.assert_array_equal(msg.rpm, rpm)   # NaN where NaN was sent
    back = read_motor_command_cdr(serialize_message(msg))
    assert (back.stamp_ns, back.step, back.drone_id) == (stamp_ns, step, drone_id)
    np.testing.assert_array_equal(back.rpm, rpm)


@given(st.binary(max_size=100))
def test_motor_command_decoder_raises_message_error_on_garbage(data):
    good = serialize_message(MotorCommand())
    for garbage in (data, good[:len(data) % len(good)], b'\x00\x00' + good[2:]):
        try:
            read_motor_command_cdr(garbage)
        except MessageError:
            pass


@given(any_float, any_float)
def test_velocity_setpoint_decoder_bounds_the_speed_or_raises(x, y):
    msg = TwistStamped()
    msg.twist.linear.x, msg.twist.linear.y = x, y
    try:
        _, v = read_velocity_setpoint(msg, max_speed=20.0)
    except MessageError:
        assert not (math.isfinite(x) and math.isfinite(y)) or math.hypot(x, y) > 20.0
        return
    assert np.all(np.isfinite(v)) and np.hypot(*v) <= 20.0


PERIOD = 25_000_000   # [ns] one PID step at 40 Hz


@given(st.integers(1, 200), st.integers(0, 199), st.integers(-10**12, 10**15))
# Found by hypothesis (fe0bdee): a garbage stamp 1.125 s ahead, after 6 good ones of 45, is
# taken as the newest; the old property (follow the good stream again after 1.1 s of it) was
# false. Kept as an explicit example of the rewritten property.
@example(n=45, where=6, garbage=1_125_000_001)
def test_one_garbage_stamp_costs_at_most_a_second_of_good_ones(n, where, garbage):
    """A stream of in-order stamps with one garbage stamp anywhere in it."""
    gate = StampGate(max_jump_ns=1_000_000_000)
    stream = [k * PERIOD for k in range(1, n + 1)]
    stream.insert(min(where, n), garbage)
    results = [(t, gate.check(t)) for t in stream]
    good_rejected = [t for t, r in results if t != garbage and r != StampGate.ACCEPT]
    assert len(good_rejected) <= 1_000_000_000 // PERIOD + 1
    # A garbage stamp up to a second ahead of the newest is taken as the newest: the good
    # stream is followed again once it is more than a second past where the garbage came.
    if n * PERIOD > min(where, n) * PERIOD + 1_000_000_000 and stream[-1] != garbage:
        assert results[-1][1] == StampGate.ACCEPT   # the gate follows the good stream again


@given(st.lists(st.integers(0, 10**12), max_size=50))
def test_stamp_gate_newest_only_goes_back_to_a_new_episode(stamps):
    gate = StampGate(max_jump_ns=1_000_000_000)
    newest = None
    for t in stamps:
        result = gate.check(t)
        if newest is not None and gate.newest < newest:   # back: a reset, or the stream
            assert result in (StampGate.NEW_EPISODE, StampGate.ACCEPT)   # moved (a second)
        if result in (StampGate.STALE, StampGate.JUMP, StampGate.DUPLICATE):
            assert gate.newest == newest
        newest = gate.newest


def test_stamp_gate_classifies_each_case():
    gate = StampGate(max_jump_ns=1_000)
    assert gate.check(100) == StampGate.ACCEPT
    assert gate.check(100) == StampGate.DUPLICATE
    assert gate.check(50) == StampGate.STALE
    assert gate.check(-1) == StampGate.STALE
    assert gate.check(10**9) == StampGate.JUMP        # far future, alone: rejected
    assert gate.check(10**9) == StampGate.JUMP        # repeated: still alone
    assert gate.check(10**9 + 10) == StampGate.ACCEPT   # followed: the stream moved on
    assert gate.check(0) == StampGate.NEW_EPISODE and gate.newest == 0
    gate = StampGate(max_jump_ns=1_000)
    assert gate.check(10**9) == StampGate.ACCEPT   # garbage first: nothing to compare with
    results = [gate.check(t) for t in range(100, 1_300, 100)]   # the real stream, behind
    assert results[:10] == [StampGate.STALE] * 10 and results[10] == StampGate.ACCEPT


def test_id_guard_holds_the_swarm_until_a_new_episode():
    guard = IdGuard()
    guard.check(np.arange(5))
    guard.check(np.arange(5))
    for bad in (np.arange(4), np.array([0, 1, 2, 3, 99]), np.array([4, 3, 2, 1, 0])):
        with pytest.raises(MessageError, match="are not the swarm's"):
            guard.check(bad)
    guard.check(np.arange(3), new_episode=True)
    guard.check(np.arange(3))
