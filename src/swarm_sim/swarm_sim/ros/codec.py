"""Conversions between swarm messages and NumPy arrays, without per-element Python loops.

Flat ``float64[]`` message fields are ``array.array('d')`` in rclpy; they are filled from and
read into NumPy through the buffer protocol. Decoders validate what they read (lengths that match
the id count, finite numbers) and raise :class:`MessageError` with a one-line reason, so a node
can reject and count a bad message instead of crashing.
"""

from array import array
import math
import struct

import numpy as np

from swarm_msgs.msg import World
from swarm_sim.core.arrays import (
    MessageError,
    MotorCommandValues,
    OdometryArrays,
    SwarmStateArrays,
    WorldArrays,
)
from swarm_sim.core.command import FlightPlans


def to_float64_array(values):
    """Return ``values`` flattened into an ``array('d')`` for a ``float64[]`` field."""
    out = array('d')
    out.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return out


def to_int32_array(values):
    """Return ``values`` flattened into an ``array('i')`` for an ``int32[]`` field."""
    out = array('i')
    out.frombytes(np.ascontiguousarray(values, dtype=np.int32).tobytes())
    return out


def _floats(field, name, rows, width):
    values = np.frombuffer(field, dtype=np.float64) if len(field) else np.zeros(0)
    if values.size != rows * width:
        raise MessageError(f'{name} has {values.size} values, expected {rows} x {width}')
    if not np.all(np.isfinite(values)):
        raise MessageError(f'{name} contains non-finite values')
    return values.reshape(rows, width)


def stamp_to_seconds(stamp):
    """Return a ``builtin_interfaces/Time`` as float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def seconds_to_stamp(msg_stamp, seconds):
    """Write float ``seconds`` into a ``builtin_interfaces/Time`` (exact for whole nanoseconds)."""
    nanoseconds = int(round(seconds * 1e9))
    msg_stamp.sec, msg_stamp.nanosec = divmod(nanoseconds, 1_000_000_000)
    return msg_stamp


def fill_swarm_state(msg, step, time_s, ids, position, velocity, flags, orientation=None):
    """Fill a ``SwarmState`` message from arrays (see :class:`SwarmStateArrays`).

    ``world_version`` is left to the simulator, the one writer that knows it.
    """
    seconds_to_stamp(msg.header.stamp, time_s)
    msg.header.frame_id = 'world'
    msg.step = int(step)
    msg.ids = to_int32_array(ids)
    msg.positions = to_float64_array(position)
    msg.velocities = to_float64_array(velocity)
    msg.orientations = to_float64_array(orientation if orientation is not None else [])
    msg.flags = np.ascontiguousarray(flags, dtype=np.uint8).tobytes()
    return msg


def read_swarm_state(msg):
    """Decode a ``SwarmState`` message into :class:`SwarmStateArrays`; raise MessageError.

    ``msg`` may also be the message's serialized bytes (a subscription with ``raw=True``):
    see :func:`read_swarm_state_cdr`.
    """
    if isinstance(msg, bytes):
        return read_swarm_state_cdr(msg)
    ids = np.frombuffer(msg.ids, dtype=np.int32) if len(msg.ids) else np.zeros(0, np.int32)
    n = ids.size
    if len(np.unique(ids)) != n:
        raise MessageError('ids contains duplicates')
    flags = np.frombuffer(bytes(msg.flags), dtype=np.uint8) if len(msg.flags) else \
        np.zeros(0, np.uint8)
    if flags.size != n:
        raise MessageError(f'flags has {flags.size} values, expected {n}')
    return SwarmStateArrays(
        step=int(msg.step), time=stamp_to_seconds(msg.header.stamp), ids=ids,
        position=_floats(msg.positions, 'positions', n, 3),
        velocity=_floats(msg.velocities, 'velocities', n, 3), flags=flags,
        world_version=int(msg.world_version))


def read_swarm_state_cdr(data):
    """Decode a serialized ``SwarmState`` (bytes) as :func:`read_swarm_state` does.

    The layout after the header (stamp, frame_id): 8-aligned uint64 step, then each sequence as
    a 4-aligned uint32 count followed by its elements (doubles 8-aligned when there are any).
    """
    sec, nanosec = cdr_stamp(data)
    try:
        offset = _aligned(_after_string(data, 12), 8)
        step = _STEP.unpack_from(data, offset)[0]
        offset += 8
        arrays = []
        for dtype, size in ((np.int32, 4), (np.float64, 8), (np.float64, 8), (np.float64, 8),
                            (np.uint8, 1)):   # ids, positions, velocities, orientations, flags
            offset = _aligned(offset, 4)
            count = _LENGTH.unpack_from(data, offset)[0]
            offset += 4
            if count:
                offset = _aligned(offset, size)
            arrays.append(np.frombuffer(data, dtype, count, offset).copy())
            offset += count * size
        world_version = _LENGTH.unpack_from(data, _aligned(offset, 4))[0]   # uint32
    except (struct.error, ValueError):
        raise MessageError(f'swarm state is truncated ({len(data)} bytes)') from None
    ids, positions, velocities, _, flags = arrays
    n = ids.size
    if len(np.unique(ids)) != n:
        raise MessageError('ids contains duplicates')
    if flags.size != n:
        raise MessageError(f'flags has {flags.size} values, expected {n}')
    return SwarmStateArrays(
        step=step, time=sec + nanosec * 1e-9, ids=ids,
        position=_floats(positions, 'positions', n, 3),
        velocity=_floats(velocities, 'velocities', n, 3), flags=flags,
        world_version=world_version)


def fill_world(msg, time_s, world):
    """Fill a ``World`` message from :class:`WorldArrays`."""
    seconds_to_stamp(msg.header.stamp, time_s)
    msg.header.frame_id = 'world'
    msg.goal.x, msg.goal.y, msg.goal.z = (float(v) for v in world.goal)
    msg.goal_tolerance = float(world.goal_tolerance)
    msg.altitude = float(world.altitude)
    msg.obstacle_centres = to_float64_array(world.obstacle_centres)
    msg.obstacle_radii = to_float64_array(world.obstacle_radii)
    msg.obstacle_heights = to_float64_array(world.obstacle_heights)
    msg.obstacle_shapes = np.ascontiguousarray(world.obstacle_shapes, np.uint8).tobytes()
    msg.arena_min.x, msg.arena_min.y, msg.arena_min.z = (float(v) for v in world.arena_min)
    msg.arena_max.x, msg.arena_max.y, msg.arena_max.z = (float(v) for v in world.arena_max)
    msg.version = int(world.version)
    plans = world.plans
    if plans is not None:
        msg.plan_kinds = np.ascontiguousarray(plans.kind, np.uint8).tobytes()
        msg.plan_t0, msg.plan_t1, msg.plan_z0, msg.plan_z1 = (
            to_float64_array(a) for a in (plans.t0, plans.t1, plans.z0, plans.z1))
    return msg


def read_world(msg):
    """Decode a ``World`` message into :class:`WorldArrays`; raise MessageError."""
    m = len(msg.obstacle_radii)
    shapes = np.frombuffer(bytes(msg.obstacle_shapes), dtype=np.uint8) if m else \
        np.zeros(0, np.uint8)
    if shapes.size != m:
        raise MessageError(f'obstacle_shapes has {shapes.size} values, expected {m}')
    goal = np.array([msg.goal.x, msg.goal.y, msg.goal.z])
    scalars = np.array([msg.goal_tolerance, msg.altitude])
    if not (np.all(np.isfinite(goal)) and np.all(np.isfinite(scalars))):
        raise MessageError('goal, goal_tolerance or altitude is not finite')
    return WorldArrays(
        goal=goal, goal_tolerance=float(msg.goal_tolerance), altitude=float(msg.altitude),
        obstacle_centres=_floats(msg.obstacle_centres, 'obstacle_centres', m, 3),
        obstacle_radii=_floats(msg.obstacle_radii, 'obstacle_radii', m, 1)[:, 0],
        obstacle_heights=_floats(msg.obstacle_heights, 'obstacle_heights', m, 1)[:, 0],
        obstacle_shapes=shapes,
        arena_min=np.array([msg.arena_min.x, msg.arena_min.y, msg.arena_min.z]),
        arena_max=np.array([msg.arena_max.x, msg.arena_max.y, msg.arena_max.z]),
        version=int(msg.version), plans=read_flight_plans(msg))


def read_flight_plans(msg):
    """Decode a ``World``'s per-drone flight plans (FlightPlans), or None when it has none."""
    n = len(msg.plan_kinds)
    if n == 0:
        return None
    kinds = np.frombuffer(bytes(msg.plan_kinds), dtype=np.uint8).copy()
    rows = [_floats(getattr(msg, f'plan_{k}'), f'plan_{k}', n, 1)[:, 0]
            for k in ('t0', 't1', 'z0', 'z1')]
    if not set(kinds.tolist()) <= {World.PLAN_GROUND, World.PLAN_TAKEOFF, World.PLAN_LANDING}:
        raise MessageError(f'plan_kinds holds an unknown kind: {sorted(set(kinds.tolist()))}')
    return FlightPlans(kinds, *rows)


def stamp_to_ns(stamp):
    """Return a ``builtin_interfaces/Time`` as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def read_odometry(msg):
    """Decode an ``Odometry`` message into :class:`OdometryArrays`; raise MessageError.

    Rejects non-finite numbers and an orientation that is far from a unit quaternion (its norm
    outside 0.5..1.5). The quaternion is passed on as it came, not normalised, so the ROS graph
    computes exactly what the in-process runner does. ``msg`` may also be the message's
    serialized bytes (a subscription with ``raw=True``): see :func:`read_odometry_cdr`.
    """
    if isinstance(msg, bytes):
        return read_odometry_cdr(msg)
    p, q, v = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist.linear
    return _odometry(stamp_to_ns(msg.header.stamp),
                     (p.x, p.y, p.z, q.x, q.y, q.z, q.w, v.x, v.y, v.z))


def _odometry(stamp_ns, values):
    """Check and wrap 10 plain floats: position, quaternion xyzw, velocity.

    Plain floats until the end: this runs for every odom of every PID and controller.
    """
    if not all(map(math.isfinite, values)):
        raise MessageError('odometry contains non-finite values')
    norm = math.hypot(*values[3:7])
    if not 0.5 < norm < 1.5:
        raise MessageError(f'orientation is not a unit quaternion (norm {norm:.3g})')
    return OdometryArrays(stamp_ns, np.array(values[:3]), np.array(values[3:7]),
                          np.array(values[7:]))


# nav_msgs/Odometry in CDR, as the middleware carries it (ROS 2 serialization: little-endian
# plain CDR, a 4-byte encapsulation header, alignment counted from the end of that header):
#   stamp (int32 sec, uint32 nanosec), frame_id and child_frame_id (uint32 length with the
#   terminating NUL, the bytes, NUL; each length 4-aligned), then 8-aligned: pose position (3
#   doubles), orientation (4), pose covariance (36), twist linear (3), angular (3), twist
#   covariance (36).
_CDR_LE = b'\x00\x01\x00\x00'
_STAMP = struct.Struct('<iI')
_LENGTH = struct.Struct('<I')
_STEP = struct.Struct('<Q')
_POSE = struct.Struct('<7d')
_TWIST = struct.Struct('<6d')
_COVARIANCE_BYTES = 36 * 8


def _cdr_string(text):
    """CDR of string ``text`` at a 4-aligned offset: length, bytes, NUL, padding to 4."""
    data = text.encode() + b'\x00'
    return _LENGTH.pack(len(data)) + data + b'\x00' * (-len(data) % 4)


def _aligned(offset, size):
    """``offset`` moved up to a multiple of ``size`` counted from the end of the 4-byte header."""
    return offset + (-(offset - 4) % size)


def _after_string(data, offset):
    """Offset just past the CDR string that starts at ``offset`` (4-aligned)."""
    return offset + 4 + _LENGTH.unpack_from(data, offset)[0]


class OdometryWriter:
    """Serializes one drone's ``nav_msgs/Odometry`` straight from numbers (zero covariances).

    ``Publisher.publish`` takes the bytes as they are: no Python message object is built or
    converted per message. The bytes equal ``rclpy.serialization.serialize_message`` of the
    same message (checked by the tests).
    """

    def __init__(self, frame_id, child_frame_id):
        strings = _cdr_string(frame_id) + _cdr_string(child_frame_id)
        strings += b'\x00' * (_aligned(12 + len(strings), 8) - 12 - len(strings))   # pose: 8
        zeros = bytes(_COVARIANCE_BYTES)
        self._struct = struct.Struct(f'<4siI{len(strings)}s7d{_COVARIANCE_BYTES}s6d'
                                     f'{_COVARIANCE_BYTES}s')
        self._fixed = (strings, zeros)

    def pack(self, stamp_ns, position, quaternion, velocity, angular_velocity):
        """Return the serialized message; positions etc. are sequences of plain floats."""
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        strings, zeros = self._fixed
        return self._struct.pack(_CDR_LE, sec, nanosec, strings, *position, *quaternion, zeros,
                                 *velocity, *angular_velocity, zeros)


def cdr_stamp(data):
    """(sec, nanosec) of the header of a serialized message that starts with one; MessageError."""
    if data[:4] != _CDR_LE:
        raise MessageError(f'not little-endian CDR (header {data[:4].hex()})')
    try:
        return _STAMP.unpack_from(data, 4)
    except struct.error:
        raise MessageError(f'truncated message ({len(data)} bytes)') from None


def cdr_stamp_ns(data):
    """Sim time [ns] in the header of a serialized message that starts with one; MessageError."""
    sec, nanosec = cdr_stamp(data)
    return sec * 1_000_000_000 + nanosec


# swarm_msgs/MotorCommand in CDR: stamp, frame_id, then 8-aligned uint64 step, int32 drone_id,
# 8-aligned float64[4] rpm, uint8 source.
_COMMAND_TAIL = struct.Struct('<Qi4x4dB')


class MotorCommandWriter:
    """Serializes ``swarm_msgs/MotorCommand`` straight from numbers, as OdometryWriter does."""

    def __init__(self, frame_id=''):
        strings = _cdr_string(frame_id)
        strings += b'\x00' * (_aligned(12 + len(strings), 8) - 12 - len(strings))   # step: 8
        self._struct = struct.Struct(f'<4siI{len(strings)}s{_COMMAND_TAIL.format[1:]}')
        self._strings = strings

    def pack(self, stamp_ns, step, drone_id, rpm, source=0):
        """Return the serialized message; ``rpm`` is 4 plain floats, ``source`` a SOURCE_*."""
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        return self._struct.pack(_CDR_LE, sec, nanosec, self._strings, step, drone_id, *rpm,
                                 source)


def read_motor_command_cdr(data):
    """Decode a serialized ``MotorCommand`` into :class:`MotorCommandValues`; MessageError."""
    stamp_ns = cdr_stamp_ns(data)
    try:
        offset = _aligned(_after_string(data, 12), 8)
        step, drone_id, *rpm, source = _COMMAND_TAIL.unpack_from(data, offset)
    except struct.error:
        raise MessageError(f'motor command is truncated ({len(data)} bytes)') from None
    return MotorCommandValues(stamp_ns, step, drone_id, tuple(rpm), source)


def read_odometry_cdr(data):
    """Decode a serialized ``nav_msgs/Odometry`` (bytes) as :func:`read_odometry` does."""
    sec, nanosec = cdr_stamp(data)
    try:
        offset = _aligned(_after_string(data, 12), 4)             # past frame_id
        offset = _aligned(_after_string(data, offset), 8)         # past child_frame_id
        pose = _POSE.unpack_from(data, offset)
        twist = _TWIST.unpack_from(data, offset + _POSE.size + _COVARIANCE_BYTES)
    except struct.error as error:
        raise MessageError(f'odometry is truncated ({len(data)} bytes: {error})') from None
    return _odometry(sec * 1_000_000_000 + nanosec, pose + twist[:3])


def read_velocity_setpoint(msg, max_speed):
    """Return (stamp_ns, (2,) [m/s]) of a ``TwistStamped`` setpoint; raise MessageError.

    Rejects non-finite components and a horizontal speed above ``max_speed`` [m/s].
    """
    x, y = msg.twist.linear.x, msg.twist.linear.y
    if not (math.isfinite(x) and math.isfinite(y)):
        raise MessageError('non-finite velocity setpoint')
    speed = math.hypot(x, y)
    if speed > max_speed:
        raise MessageError(f'setpoint speed {speed:.3g} m/s is above {max_speed:g} m/s')
    return stamp_to_ns(msg.header.stamp), np.array([x, y])


def fill_marker_array(shapes, stamp_ns, frame_id='world'):
    """Return a ``visualization_msgs/MarkerArray`` of :class:`swarm_sim.core.scene.Shape` s.

    Every marker is stamped ``stamp_ns`` (sim time) in ``frame_id``, action ADD, without a
    lifetime: each frame replaces the markers of the same namespace and id.
    """
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray

    types = {'sphere': Marker.SPHERE, 'cylinder': Marker.CYLINDER,
             'arrow': Marker.ARROW, 'line_strip': Marker.LINE_STRIP,
             'line_list': Marker.LINE_LIST, 'sphere_list': Marker.SPHERE_LIST,
             'text': Marker.TEXT_VIEW_FACING}
    out = MarkerArray()
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    for shape in shapes:
        m = Marker()
        m.header.stamp.sec, m.header.stamp.nanosec = sec, nanosec
        m.header.frame_id = frame_id
        m.ns, m.id, m.type, m.action = shape.namespace, int(shape.id), \
            types[shape.kind], Marker.ADD
        m.pose.position.x, m.pose.position.y, m.pose.position.z = \
            (float(v) for v in shape.position)
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = (float(v) for v in shape.scale)
        m.color.r, m.color.g, m.color.b, m.color.a = (float(v) for v in shape.color)
        if shape.points is not None:
            m.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in shape.points]
        if shape.colors is not None:
            m.colors = [ColorRGBA(r=float(r), g=float(g), b=float(b), a=float(a))
                        for r, g, b, a in shape.colors]
        m.text = shape.text
        out.markers.append(m)
    return out
